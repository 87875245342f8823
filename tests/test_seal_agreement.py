"""The planner's seal (height maps) and the simulation's own seal test (rays on the exact mesh, in
sim/vacuum.py) agree on every planned vacuum grasp: known answers on a step, and every part of
../shared/cad and examples/."""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

import cadgrasp
from cadgrasp.cad import shapes
from cadgrasp.core.frames import matrices_from_quaternions
from cadgrasp.families import family
from cadgrasp.families.planning import PlanOptions
from cadgrasp.families.sponge.spec import FoamPad
from cadgrasp.geometry.raycast import RayCaster
from cadgrasp.sim import vacuum
from cadgrasp.sim.world import SimOptions
from cadgrasp.tools import load_tools
from conftest import real_parts

ROOT = Path(__file__).resolve().parents[1]
#: Grasps per tool and part whose seal is simulated (the best ranked first).
PER_TOOL = 12


def _seals(part, grasps):
    """The simulation's seal test of each grasp of one GraspSet, as ``simulate`` places it."""
    caster = RayCaster(part.mesh)
    tool = family(grasps.tool.family).simulation(grasps.tool).tool
    x_axes = matrices_from_quaternions(grasps.quaternions)[:, :, 0]
    return [vacuum.evaluate_seal(caster, part.mesh, tool, grasps.positions[k], grasps.approach[k], x_axes[k],
                                 SimOptions()) for k in range(len(grasps))]


def _planned_coverage(grasps) -> np.ndarray:
    """The planner's coverage of each grasp: a foam pad's own; a cup seals its whole disk."""
    return np.asarray(grasps.extras.get("coverage", np.ones(len(grasps))), dtype=float)


def _stepped_plate(write_part, step_mm: float):
    """A 200 x 100 x 10 plate whose half x > 0 stands ``step_mm`` higher."""
    low = shapes.box(200, 100, 10, -100, -50, 0)
    high = shapes.box(100, 100, step_mm, 0, -50, 10)
    return cadgrasp.load_part(write_part(shapes.fuse(low, high), f"step_{step_mm:g}"), material="abs")


@pytest.mark.slow
@pytest.mark.parametrize("share, holds", [(1.0, False), (1.0 / 3.0, True)])
def test_foam_over_a_step_of_its_whole_compressible_depth_does_not_seal(write_part, share, holds):
    # A 60 x 60 pad centred on the step's edge: half its footprint on either level. Over a step of
    # its whole compressible depth the lower half is beyond what the foam seals over (its usable
    # depth is less), so only half the pad seals, under min_coverage 0.7; over a third of it, all.
    pad = FoamPad(name="pad", width_mm=60, height_mm=60, penetration_mm=12, thickness_mm=18, min_coverage=0.7,
                  rated_force_n=50, rotation_step_deg=90)
    assert pad.penetration_mm / 3 < pad.planned_depth_mm < pad.usable_depth_mm < pad.penetration_mm
    part = _stepped_plate(write_part, share * pad.penetration_mm)
    top = 10 + share * pad.penetration_mm
    result = cadgrasp.plan_part(part, [pad], spacing=2.0,
                                options=PlanOptions(poses="none", cluster=False, robustness_samples=0))
    grasps = result.grasp_sets[0]
    on_edge = np.flatnonzero((np.abs(grasps.positions[:, 0]) < 1.5) & (np.abs(grasps.positions[:, 1]) < 10)
                             & (grasps.approach[:, 2] > 0.999))
    assert bool(len(on_edge)) is holds
    # The simulation's own test, at the edge of the upper level.
    (seal,) = _seals(part, _one_grasp(pad, [0.5, 0.0, top]))
    assert seal.sealed is holds, seal
    assert seal.coverage == pytest.approx(1.0 if holds else 0.5 - 0.5 / 60, abs=0.02)
    if holds:
        assert _planned_coverage(grasps)[on_edge] == pytest.approx(1.0, abs=0.02)


def _one_grasp(pad, point):
    from cadgrasp.core.grasps import GraspSet

    return GraspSet(tool=pad, positions=np.array([point], float), approach=np.array([[0.0, 0, 1]]),
                    quaternions=np.array([[0.0, 0, 0, 1]]), torque_nm=np.zeros(1), score=np.ones(1),
                    face=np.zeros(1, dtype=np.int64))


def test_foam_tcp_is_pressed_to_the_usable_depth():
    pad = load_tools(None)
    foam = next(t for t in pad if t.name == "Kenos KCS Foam-110")
    # 20 mm compressible, 30 mm thick: it seals over 20 - 0.15 x 30 = 15.5 mm and is pressed that far.
    assert foam.usable_depth_mm == pytest.approx(15.5) and foam.tcp_press_mm() == pytest.approx(15.5)
    assert FoamPad(name="p", width_mm=50, height_mm=50, penetration_mm=10, min_coverage=0.5,
                   usable_share=0.6).usable_depth_mm == pytest.approx(6.0)


def _manifest_units() -> dict:
    """Part file name -> the unit the repository's simulation manifest reads it in (a file whose
    declared unit is wrong)."""
    with open(ROOT / "docs" / "simulation_manifest.csv", encoding="utf-8", newline="") as handle:
        return {Path(row["path"]).name: row["unit"] for row in csv.DictReader(handle) if row.get("unit")}


@pytest.mark.slow
@pytest.mark.parametrize("path", real_parts() + [ROOT / "examples" / "mounting_plate.step"],
                         ids=lambda p: p.name)
def test_every_planned_vacuum_grasp_passes_the_simulations_seal_test(path):
    if path.parent != ROOT / "examples" and not path.exists():
        pytest.skip("../shared/cad is absent")
    tools = [t for t in load_tools(None) if t.family in ("suction", "sponge")]
    part = cadgrasp.load_part(path, material="abs", allow_assembly=True, unit=_manifest_units().get(path.name))
    result = cadgrasp.plan_part(part, tools, options=PlanOptions(poses="none", robustness_samples=0))
    for grasps in result.grasp_sets:
        grasps = grasps.take(np.arange(min(PER_TOOL, len(grasps))))
        for k, (seal, planned) in enumerate(zip(_seals(part, grasps), _planned_coverage(grasps))):
            where = f"{grasps.tool.name} #{k} at {np.round(grasps.positions[k], 2)}"
            assert seal.sealed, f"{where}: {seal.reason}"
            assert abs(seal.coverage - planned) <= 0.02, f"{where}: simulated {seal.coverage:.3f}, planned {planned:.3f}"
