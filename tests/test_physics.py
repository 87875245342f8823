"""Force, torque and margin formulas, in every unit the tool files use (N, N*m, kg, kPa * mm^2)."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from cadgrasp.core import physics
from cadgrasp.cad import shapes
from cadgrasp.part.model import load_part
from cadgrasp.families.sponge import planner as sponge
from cadgrasp.families.suction import planner as suction
from cadgrasp.families import loads
from cadgrasp.families.planning import PlanContext, PlanOptions
from cadgrasp.geometry.raycast import RayCaster
from cadgrasp.part.sampling import SurfaceSamples
from cadgrasp.tools import parse_tool


def test_required_force_is_m_g_plus_a_times_s():
    # 1 kg at a = 5 m/s^2, S = 2: 1 * (9.80665 + 5) * 2 = 29.6133 N
    assert physics.required_force_n(1000.0) == pytest.approx(29.6133, abs=1e-4)
    assert physics.required_force_n(2500.0, acceleration=0.0, safety_factor=1.0) == pytest.approx(24.516625)
    assert physics.lift_load_n(500.0, 10.0) == pytest.approx(0.5 * 19.80665)


def test_peel_torque_in_newton_metres_and_gram_force_mm():
    # 1 kg on a 100 mm lever: 9.80665 N * 0.1 m = 0.980665 N*m = 100,000 gf*mm
    torque = physics.peel_torque_nm(1000.0, np.array([100.0]))
    assert torque[0] == pytest.approx(0.980665)
    assert physics.nm_to_gmm(torque)[0] == pytest.approx(100_000.0)
    assert physics.nm_to_gmm(1.0) == pytest.approx(101_971.62, abs=0.01)


def test_vacuum_force_kpa_times_square_mm():
    # 48 kPa on a 25 mm cup (490.87 mm^2): 48e3 Pa * 4.9087e-4 m^2 = 23.56 N
    assert physics.vacuum_force_n(48.0, np.pi * 12.5 ** 2) == pytest.approx(23.562, abs=1e-3)
    assert physics.vacuum_force_n(1.0, 1.0) == pytest.approx(1e-3)  # 1 kPa * 1 mm^2 = 1 mN


def test_lever_is_the_distance_from_the_grasp_axis():
    lever = physics.lever_mm(np.array([[0.0, 0, 0], [30.0, 40, 0]]), np.array([[0.0, 0, 1], [0, 0, 1]]),
                             np.array([0.0, 0, -50]))
    assert lever == pytest.approx([0.0, 50.0])


def _fake_ctx(mass_g: float, com=(0.0, 0.0, 0.0), **options):
    part = SimpleNamespace(mass=mass_g, mass_kg=mass_g / 1000.0, centre_of_mass=np.asarray(com, dtype=float))
    return SimpleNamespace(part=part, caster=SimpleNamespace(bounding_radius=100.0),
                           options=PlanOptions(**options))


def test_load_checks_pass_and_fail_at_the_limits():
    ctx = _fake_ctx(1000.0)
    points, axes = np.array([[0.0, 0, 0], [100.0, 0, 0]]), np.array([[0.0, 0, 1], [0, 0, 1]])
    required = physics.required_force_n(1000.0)
    c = loads.load_checks(ctx, points, axes, required, 0.5, 1.0)
    assert c["force_safety_factor"] == pytest.approx([2.0, 2.0]) and c["force_ok"].all()
    assert list(c["torque_ok"]) == [True, False]  # 1 kg (g + 5) at 100 mm = 1.48 N*m > 0.5 N*m
    assert c["torque_ratio"][1] == pytest.approx(1.480665 / 0.5)
    assert c["payload_ok"]  # 1.0 kg <= 1.0 kg
    c = loads.load_checks(ctx, points, axes, required * 0.999, None, 0.999)
    assert not c["force_ok"].any() and not c["payload_ok"] and c["torque_ok"].all()
    c = loads.load_checks(ctx, points, axes, None, None, None)  # not rated: passes, SF unknown
    assert c["force_ok"].all() and np.isnan(c["force_safety_factor"]).all()


def test_foam_force_from_vacuum_is_over_the_covered_area():
    pad = parse_tool({"name": "v", "type": "sponge", "width_mm": 100, "height_mm": 50, "penetration_mm": 5,
                      "min_coverage": 0.5, "vacuum_kpa": 60})
    # 60 kPa * 0.8 * 5000 mm^2 = 240 N
    assert sponge._hold_force(pad, np.array([0.8]))[0] == pytest.approx(240.0)
    rated = pad.model_copy(update={"rated_force_n": 55.0})
    assert sponge._hold_force(rated, np.array([0.8])) == 55.0
    # The coverage the force needs: 10 kg at S = 2 needs 296.1 N, i.e. 296.1 / 300 of the pad.
    ctx = _fake_ctx(10_000.0)
    assert sponge._force_coverage(ctx, pad) == pytest.approx(physics.required_force_n(10_000.0) / 300.0)


def test_template_units_reach_the_native_fields_and_the_export():
    cup = parse_tool({"name": "c", "type": "suction", "specification": {
        "end_effector": {"type": "circular", "dimensions": {"diameter": 25}},
        "max_load": {"max_payload": 2.4, "max_force": 23.5, "max_torque": 0.235},
        "max_distances": {"max_height_diff": 0.5}}})
    assert (cup.rated_force_n, cup.rated_torque_nm, cup.max_payload_kg) == (23.5, 0.235, 2.4)
    assert cup.thesis_specifications()["max_torque"] == pytest.approx(0.235 * 101_971.62, rel=1e-6)


@pytest.fixture(scope="module")
def plate(tmp_path_factory):
    path = tmp_path_factory.mktemp("edge") / "plate.step"
    part = load_part(shapes.write_step(shapes.box(200, 100, 10), str(path)), density=1.0)
    return part, RayCaster(part.mesh)


def _samples(points):
    n = len(points)
    return SurfaceSamples(np.asarray(points, float), np.tile([0.0, 0, 1], (n, 1)), np.zeros(n, np.int64),
                          np.ones(n, bool), 3.0)


@pytest.mark.parametrize("inside", [2.0, 3.5])
def test_suction_margin_on_a_plate_edge(plate, inside):
    """A 20 mm cup whose centre is ``inside`` mm inside the erosion limit (10 mm from the edge) can slide
    about ``inside`` mm before its disk leaves the plate: to within the 1 mm height-map resolution."""
    part, caster = plate
    cup = parse_tool({"name": "c", "type": "suction", "diameter_mm": 20, "penetration_mm": 0.5})
    points = [[10.0 + inside, 50.0, 10.0], [50.0, 10.0 + inside, 10.0], [100.0, 50.0, 10.0]]
    ctx = PlanContext(part, _samples(points), caster, PlanOptions())
    grasps = suction.plan(ctx, [cup])[0]
    assert len(grasps) == 3
    margin = grasps.score_parts["margin_mm"]
    assert np.all(np.abs(margin[:2] - inside) <= ctx.options.resolution_mm), margin
    assert margin[2] == ctx.options.margin_cap_mm


def test_suction_cup_beyond_the_erosion_limit_is_rejected(plate):
    part, caster = plate
    cup = parse_tool({"name": "c", "type": "suction", "diameter_mm": 20, "penetration_mm": 0.5})
    ctx = PlanContext(part, _samples([[8.0, 50.0, 10.0]]), caster, PlanOptions())
    assert len(suction.plan(ctx, [cup])[0]) == 0
