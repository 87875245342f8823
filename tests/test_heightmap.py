"""Plane lattices cast only near their points (``heightmap.near_cells``, ``plane_map(within_mm=...)``), and the
local heights cast in stages or with rays cut short (``heights_until_above``, ``cut_short_heights``)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from cadgrasp.geometry.heightmap import (
    SharedPlaneMaps, cut_short_heights, disk_offsets, heights_until_above, local_heights, near_cells, plane_map
)
from cadgrasp.geometry.raycast import RayCaster

TESTS = Path(__file__).resolve().parent
EXAMPLE = TESTS.parent / "examples" / "mounting_plate.step"
TEMPLATE = TESTS / "data" / "tool-template-example.json"


def test_near_cells_keeps_every_cell_within_the_radius_and_no_far_block():
    rng = np.random.default_rng(3)
    h, radius = 1.0, 12.5
    points = rng.uniform([0.0, 0.0], [60.0, 25.0], size=(9, 2))
    a = np.floor(points[:, 0].min() - 40.0) + np.arange(141) * h
    b = np.floor(points[:, 1].min() - 40.0) + np.arange(107) * h
    near = near_cells(points, a, b, h, radius)
    centres = np.stack(np.meshgrid(a, b, indexing="ij"), axis=-1)                        # (na, nb, 2)
    distance = np.linalg.norm(centres[:, :, None, :] - points[None, None], axis=-1).min(axis=2)
    assert near.shape == (len(a), len(b))
    assert near[distance <= radius].all()
    # Whole blocks of 8 cells are kept: nothing beyond the radius plus a block's diagonal.
    assert not near[distance > radius + 8 * h * np.sqrt(2.0)].any()
    assert (~near).sum() > 0.3 * near.size


def test_a_plane_map_cast_near_its_points_reads_the_full_map_there():
    # A 100 x 100 x 10 mm plate with a 20 mm cube on it: the lattice over two points of its top.
    plate = trimesh.creation.box([100.0, 100.0, 10.0])
    cube = trimesh.creation.box([20.0, 20.0, 20.0])
    cube.apply_translation([30.0, 30.0, 15.0])
    caster = RayCaster(trimesh.util.concatenate([plate, cube]))
    points = np.array([[-40.0, -40.0, 5.0], [-35.0, 10.0, 5.0]])
    normal = np.array([0.0, 0.0, 1.0])
    full = plane_map(caster, points, normal, 5.0, 60.0, 1.0)
    near = plane_map(caster, points, normal, 5.0, 60.0, 1.0, within_mm=25.0)
    assert near.heights.shape == full.heights.shape and (near.a0, near.b0) == (full.a0, full.b0)
    cells = np.argwhere(np.ones(full.heights.shape, dtype=bool))
    ab = full.cell_centres(cells)
    distance = np.linalg.norm(ab[:, None, :] - full.coords(points)[None], axis=-1).min(axis=1).reshape(full.heights.shape)
    inside = distance <= 25.0
    assert np.array_equal(near.heights[inside], full.heights[inside])
    assert np.isneginf(near.heights[distance > 25.0 + 8 * np.sqrt(2.0)]).all()
    # The full map sees the cube (10 mm above the plate's top) and the plate, beyond the radius too.
    assert np.isclose(full.heights.max(), 20.0, atol=1e-3)
    assert np.isfinite(full.heights[distance > 40.0]).any()


def _plate_with_cube() -> RayCaster:
    plate = trimesh.creation.box([100.0, 100.0, 10.0])
    cube = trimesh.creation.box([20.0, 20.0, 20.0])
    cube.apply_translation([30.0, 30.0, 15.0])
    return RayCaster(trimesh.util.concatenate([plate, cube]))


def test_a_shared_map_serves_a_request_it_holds_with_the_numbers_of_a_cast_of_its_own():
    caster = _plate_with_cube()
    points = np.array([[-40.0, -40.0, 5.0], [-35.0, 10.0, 5.0], [10.0, 0.0, 5.0]])
    normal = np.array([0.0, 0.0, 1.0])
    shared = SharedPlaneMaps()
    wide = shared.get(caster, points, normal, 5.0, 60.0, 1.0, below_mm=20.0, within_mm=60.0)
    # A narrower, shallower request of a caller to whom lower surfaces are alike: a block of it.
    block = shared.get(caster, points, normal, 5.0, 20.0, 1.0, below_mm=2.0, within_mm=22.0, lower_alike=True)
    own = plane_map(caster, points, normal, 5.0, 20.0, 1.0, below_mm=2.0, within_mm=22.0)
    assert np.shares_memory(block.heights, wide.heights)
    assert block.heights.shape == own.heights.shape and (block.a0, block.b0) == (own.a0, own.b0)
    cells = np.argwhere(np.ones(own.heights.shape, dtype=bool))
    distance = np.linalg.norm(own.cell_centres(cells)[:, None, :] - own.coords(points)[None], axis=-1).min(axis=1)
    inside = (distance <= 22.0).reshape(own.heights.shape)
    assert np.array_equal(block.heights[inside], own.heights[inside])
    assert np.isfinite(own.heights[inside]).any() and np.isneginf(own.heights[inside]).any()
    # Rays that end at another depth, for a caller to whom it matters, or a wider lattice: cast anew.
    for kwargs in ({"below_mm": 2.0, "within_mm": 22.0}, {"below_mm": 20.0, "within_mm": 80.0}):
        assert not np.shares_memory(shared.get(caster, points, normal, 5.0, 20.0, 1.0, **kwargs).heights, wide.heights)
    assert not np.shares_memory(shared.get(caster, points, normal, 5.0, 70.0, 1.0, below_mm=20.0,
                                           within_mm=60.0).heights, wide.heights)


def test_cups_planned_beside_foam_pads_read_their_maps_and_keep_their_grasps():
    from cadgrasp.families import family
    from cadgrasp.families.planning import PlanContext, PlanOptions
    from cadgrasp.part.model import load_part
    from cadgrasp.part.sampling import sample_surface
    from cadgrasp.tools import load_tools

    part = load_part(EXAMPLE, density=2.7)
    samples = sample_surface(part, None)
    tools = load_tools(TEMPLATE)
    cups = [t for t in tools if t.family == "suction"]
    pads = [t for t in tools if t.family == "sponge"]

    def context():
        return PlanContext(part=part, samples=samples, caster=RayCaster(part.mesh), options=PlanOptions())

    def counted(ctx) -> list:
        """Rays ``ctx``'s caster casts from now on, per call."""
        casts, cast = [], ctx.caster.first_hit
        ctx.caster.first_hit = lambda origins, *args, **kwargs: casts.append(len(origins)) or cast(origins, *args, **kwargs)
        return casts

    ctx = context()
    rays_alone = counted(ctx)
    alone = family("suction").plan(ctx, cups)
    ctx = context()
    family("sponge").plan(ctx, pads)
    rays_beside = counted(ctx)
    beside = family("suction").plan(ctx, cups)
    for a, b in zip(alone, beside):
        assert a.rejected == b.rejected
        for name in ("positions", "quaternions", "score"):
            assert np.array_equal(getattr(a, name), getattr(b, name))
        assert a.score_parts.keys() == b.score_parts.keys()
        assert all(np.array_equal(a.score_parts[k], b.score_parts[k]) for k in a.score_parts)
    # The plane samples' maps came from the pads' (most of the cups' rays on this plate): only the
    # curved samples' local maps were cast.
    assert samples.planar.mean() > 0.8
    assert 0 < sum(rays_beside) < 0.3 * sum(rays_alone)


def test_heights_until_above_stops_at_the_first_height_above_and_reads_the_rest_exactly():
    # A 100 x 100 x 10 mm plate (top at z = 5) with a 20 mm step (a 20 mm cube) at x, y in [20, 40].
    plate = trimesh.creation.box([100.0, 100.0, 10.0])
    cube = trimesh.creation.box([20.0, 20.0, 20.0])
    cube.apply_translation([30.0, 30.0, 15.0])
    caster = RayCaster(trimesh.util.concatenate([plate, cube]))
    points = np.array([[-30.0, -30.0, 5.0], [15.0, 30.0, 5.0], [0.0, 0.0, 5.0], [30.0, 30.0, 25.0]])
    normals = np.tile([0.0, 0.0, 1.0], (4, 1))
    offsets = disk_offsets(12.0, 2.0)
    full = local_heights(caster, points, normals, offsets, below_mm=3.0)
    heights, above = heights_until_above(caster, points, normals, offsets, 5.0, below_mm=3.0)
    # Only the sample 5 mm beside the step sees it (20 mm up); the cube's top sees nothing above.
    assert above.tolist() == [False, True, False, False]
    assert np.array_equal(heights[~above], full[~above])
    step = heights[1]
    cast = ~np.isnan(step)
    assert np.allclose(step[cast], full[1][cast]) and not cast.all()
    assert np.isclose(step[cast].max(), 20.0, atol=1e-3) and np.isclose(full[1].max(), 20.0, atol=1e-3)
    # The stages stop at the first stage holding a height above: everything after it is not cast.
    first = int(np.argmax(full[1] > 5.0))
    width = 1 << int(np.ceil(np.log2(first + 1)))
    assert cast.sum() == min(len(offsets), width)
    # The plate's top beyond the cube's reach reads 0; the cube's own top reads 0 where it lies,
    # and misses (-inf) where the rays pass it and end 3 mm down.
    assert np.allclose(full[0], 0.0, atol=1e-4)
    assert np.isneginf(full[3][np.hypot(offsets[:, 0], offsets[:, 1]) > 10.0 * np.sqrt(2.0)]).all()


def test_cut_short_heights_casts_again_whole_only_where_the_cut_may_hide_what_counts():
    # A 10 mm step: a block with its top at z = 5 over x < 0, the lower plate's top at z = -5 over x > 0.
    upper = trimesh.creation.box([50.0, 100.0, 20.0])
    upper.apply_translation([-25.0, 0.0, -5.0])
    lower = trimesh.creation.box([50.0, 100.0, 10.0])
    lower.apply_translation([25.0, 0.0, -10.0])
    caster = RayCaster(trimesh.util.concatenate([upper, lower]))
    # On the block's top far from the step; hovering 10 mm over the lower plate; astride the step.
    points = np.array([[-30.0, 0.0, 5.0], [30.0, 0.0, 5.0], [2.0, 0.0, 5.0]])
    normals = np.tile([0.0, 0.0, 1.0], (3, 1))
    offsets = disk_offsets(6.0, 1.0)
    whole = local_heights(caster, points, normals, offsets)
    cut = local_heights(caster, points, normals, offsets, below_mm=3.0)
    asked = []

    def top_too_low(heights):
        asked.append(heights.copy())
        return ~(heights.max(axis=1) >= -0.5)

    heights = cut_short_heights(caster, points, normals, offsets, 3.0, top_too_low)
    assert np.array_equal(asked[0], cut)
    # The hovering sample's cut rays all end before the plate (10 mm down): cast again whole.
    assert np.isneginf(cut[1]).all() and np.allclose(heights[1], -10.0, atol=1e-3)
    assert np.array_equal(heights[1], whole[1])
    # The others keep their cut rays: 0 on the block, -inf where the step drops away.
    assert np.array_equal(heights[[0, 2]], cut[[0, 2]])
    assert np.allclose(heights[0], 0.0, atol=1e-3)
    assert np.isneginf(heights[2][offsets[:, 0] > 2.5]).all() and np.allclose(whole[2][offsets[:, 0] > 2.5], -10.0, atol=1e-3)
    assert np.array_equal(cut_short_heights(caster, points, normals, offsets, None, top_too_low), whole)
