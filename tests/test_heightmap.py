"""Plane lattices cast only near their points (``heightmap.near_cells``, ``plane_map(within_mm=...)``)."""
from __future__ import annotations

import numpy as np
import trimesh

from cadgrasp.geometry.heightmap import near_cells, plane_map
from cadgrasp.geometry.raycast import RayCaster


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
