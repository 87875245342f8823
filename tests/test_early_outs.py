"""Tools the part's mass or size rules out are decided before any sample is tested, with the
verdict the planner would give, and never where a grasp exists."""
from __future__ import annotations

import numpy as np
import pytest

from cadgrasp import PlanOptions, load_part, plan_part
from cadgrasp.cad import shapes
from cadgrasp.families import family
from cadgrasp.families.gripper.spec import ParallelGripper
from cadgrasp.families.planning import PlanContext
from cadgrasp.families.sponge.spec import FoamPad
from cadgrasp.families.suction.spec import SuctionCup
from cadgrasp.geometry.raycast import RayCaster
from cadgrasp.part.sampling import sample_surface
from cadgrasp.planning.selection import select_tools


def cup(diameter, **kw):
    return SuctionCup(name=kw.pop("name", f"cup {diameter}"), diameter_mm=diameter, penetration_mm=0.5, **kw)


def pad(side, **kw):
    return FoamPad(name=kw.pop("name", f"pad {side}"), width_mm=side, height_mm=side, penetration_mm=5.0,
                   min_coverage=0.5, **kw)


def gripper(**kw):
    return ParallelGripper(name=kw.pop("name", "gripper"), max_opening_mm=80, finger_width_mm=20,
                           finger_depth_mm=40, grip_force_n=kw.pop("grip_force_n", 100.0), **kw)


@pytest.fixture
def no_planning(monkeypatch):
    """Fails the test if any family's planner is asked for grasps."""
    for name in ("suction", "sponge", "gripper"):
        monkeypatch.setattr(type(family(name)), "plan", lambda self, ctx, tools: pytest.fail(f"{self.name} planned"))


def test_a_part_over_every_payload_and_force_plans_nothing(write_part, no_planning):
    part = load_part(write_part(shapes.centred_box(80, 60, 40)), density=7.85)  # 1.507 kg: needs 44.6 N
    tools = [cup(50, max_payload_kg=1.0, name="light cup"), cup(50, rated_force_n=40.0, name="weak cup"),
             cup(50, vacuum_kpa=20.0, name="weak vacuum"),  # 20 kPa over 1963 mm^2: 39 N
             pad(60, max_payload_kg=1.0), pad(60, vacuum_kpa=10.0, name="weak foam"),  # at most 36 N
             gripper(grip_force_n=40.0)]  # 2 mu F = 40 N of friction
    result = plan_part(part, tools, spacing=4.0)
    n = len(result.samples)
    assert [g.rejected for g in result.grasp_sets] == [
        {"payload": n}, {"force": n}, {"force": n}, {"payload": n}, {"force": n}, {"force": n}]
    reasons = {row["tool"]: row["reason"] for row in select_tools(result)["tools"]}
    assert reasons["light cup"] == "too heavy: part 1.51 kg > max payload 1 kg"
    assert reasons["weak cup"].startswith("force: holds 40 N, needs 44.6 N")
    assert reasons["weak vacuum"].startswith("force: the vacuum force falls short of 44.6 N")


def test_a_plan_with_every_tool_decided_builds_no_ray_scene(write_part, no_planning, monkeypatch):
    """The ray caster builds its Embree scene on the first ray, and its bounding sphere on first
    need: a plan that casts no ray builds neither (a fifth and a tenth of a second on a big part);
    the first ray then finds the box where it is, and the sphere is the box's."""
    from embreex import rtcore_scene

    import trimesh

    part = load_part(write_part(shapes.centred_box(80, 60, 40)), density=7.85)
    built = []
    scene, sphere = rtcore_scene.EmbreeScene, trimesh.Trimesh.bounding_sphere
    monkeypatch.setattr(rtcore_scene, "EmbreeScene", lambda: built.append("scene") or scene())
    monkeypatch.setattr(trimesh.Trimesh, "bounding_sphere",
                        property(lambda mesh: built.append("sphere") or sphere.fget(mesh)))
    result = plan_part(part, [cup(50, max_payload_kg=1.0), pad(60, max_payload_kg=1.0)], spacing=4.0)
    assert [g.rejected for g in result.grasp_sets] == [{"payload": len(result.samples)}] * 2
    assert built == []
    caster = RayCaster(part.mesh)
    distance, triangle = caster.first_hit(np.array([[0.0, 0.0, 100.0]]), np.array([0.0, 0.0, -1.0]))
    assert built == ["scene"] and distance[0] == pytest.approx(80.0) and triangle[0] >= 0
    assert np.allclose(caster.bounding_centre, 0.0, atol=1e-6) and built == ["scene", "sphere"]
    assert caster.bounding_radius == pytest.approx(np.sqrt(40 ** 2 + 30 ** 2 + 20 ** 2))


def test_a_tool_that_can_hold_is_planned(write_part):
    part = load_part(write_part(shapes.centred_box(80, 60, 40)), density=7.85)
    tools = [cup(50, rated_force_n=50.0), pad(60, vacuum_kpa=30.0), gripper(grip_force_n=50.0)]
    assert all(family(t.family).rejects_outright(t, part, PlanOptions()) is None for t in tools)
    assert all(len(g) for g in plan_part(part, tools, spacing=4.0).grasp_sets)


def _planned(part, tools, spacing=2.0):
    """The family planners' own answer, without the pipeline's early outs."""
    samples = sample_surface(part, spacing)
    ctx = PlanContext(part=part, samples=samples, caster=RayCaster(part.mesh), options=PlanOptions())
    return family(tools[0].family).plan(ctx, tools)


@pytest.mark.parametrize("size", [(20, 12, 9), (14, 14, 14), (40, 8, 6)])
def test_a_cup_wider_than_the_part_allows_is_decided_and_the_planner_agrees(write_part, size):
    part = load_part(write_part(shapes.centred_box(*size)), density=1.0)
    bound = float(np.hypot(*sorted(size)[:2]))  # every plane through the box holds a direction this short
    small, large = cup(np.floor(bound) - 4.0), cup(np.ceil(bound) + 0.5)
    options = PlanOptions()
    assert family("suction").rejects_outright(large, part, options) == "no_flat_area"
    assert family("suction").rejects_outright(small, part, options) is None
    assert len(_planned(part, [large])[0]) == 0
    (row,) = select_tools(plan_part(part, [large], spacing=2.0))["tools"]
    assert row["reason"].startswith(f"no flat area for a {large.diameter_mm:g} mm cup")


def test_a_box_face_just_wide_enough_is_not_decided(write_part):
    part = load_part(write_part(shapes.centred_box(60, 30, 4)), density=1.0)
    fitting = cup(24.0)  # fits on the 60 x 30 face with 3 mm of room either side
    assert family("suction").rejects_outright(fitting, part, PlanOptions()) is None
    assert len(_planned(part, [fitting])[0]) > 0


@pytest.mark.parametrize("size", [(10, 15, 14), (30, 30, 3)])
def test_a_pad_too_large_to_cover_is_decided_and_the_planner_agrees(write_part, size, no_planning):
    part = load_part(write_part(shapes.centred_box(*size)), density=1.0)
    big = pad(110)
    assert family("sponge").rejects_outright(big, part, PlanOptions()) == "low_coverage"
    (grasps,) = plan_part(part, [big], spacing=2.0).grasp_sets
    assert grasps.rejected == {"low_coverage": grasps.n_samples}


def test_the_coverage_bound_never_rules_out_a_pad_the_planner_accepts(write_part):
    # A 60 mm pad at 50 % coverage on a 40 x 40 face: 44 % of the pad is over the face, so it fails;
    # on 45 x 70 it passes. The bound must let both through to the planner.
    for size, holds in (((40, 40, 10), False), ((45, 70, 10), True)):
        part = load_part(write_part(shapes.centred_box(*size)), density=1.0)
        assert family("sponge").rejects_outright(pad(60), part, PlanOptions()) is None
        assert (len(_planned(part, [pad(60)], spacing=3.0)[0]) > 0) == holds
