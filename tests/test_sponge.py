"""Foam pads on parts with known answers: coverage (thesis Algorithm 4), rotations, obstruction, margins."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cadgrasp.cad import shapes
from cadgrasp.part.model import load_part
from cadgrasp.planning.pipeline import plan, plan_part
from cadgrasp.families.sponge import lattice
from cadgrasp.families.sponge import planner as sponge
from cadgrasp.families.sponge.curved import curved_step
from cadgrasp.families.planning import PlanContext, PlanOptions
from cadgrasp.geometry.raycast import RayCaster
from cadgrasp.part.sampling import SurfaceSamples, sample_surface
from cadgrasp.planning.selection import select_tools
from cadgrasp.tools import parse_tool

SHARED_TEMPLATE = Path(__file__).resolve().parents[1].parent / "shared" / "tool-template-example.json"
#: A copy of the shared template as the thesis writes it, so the test runs on a fresh clone too.
SHIPPED_TEMPLATE = Path(__file__).resolve().parent / "data" / "tool-template-example.json"


def pad(w=110.0, h=110.0, dp=20.0, pc=0.5, **extra):
    return parse_tool({"name": f"pad {w}x{h} {pc}", "type": "sponge", "width_mm": w, "height_mm": h,
                       "penetration_mm": dp, "min_coverage": pc, **extra})


def context(path, samples=None, **options):
    part = load_part(path, density=0.1)
    samples = sample_surface(part) if samples is None else samples
    return PlanContext(part=part, samples=samples, caster=RayCaster(part.mesh), options=PlanOptions(**options))


def clip_area(square_a: float, centre, half_w: float, half_h: float, angle_deg: float) -> float:
    """Exact area (mm^2) of a rotated w x h rectangle inside the axis-aligned square |x|, |y| <= a
    (Sutherland-Hodgman clipping), written here so the test does not share the planner's method."""
    t = np.radians(angle_deg)
    axes = np.array([[np.cos(t), np.sin(t)], [-np.sin(t), np.cos(t)]])
    corners = [np.asarray(centre) + sx * half_w * axes[0] + sy * half_h * axes[1]
               for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    poly = corners
    for axis, sign in ((0, 1), (0, -1), (1, 1), (1, -1)):
        inside = lambda p: sign * p[axis] <= square_a  # noqa: E731
        out = []
        for i, p in enumerate(poly):
            q = poly[i - 1]
            if inside(p):
                if not inside(q):
                    out.append(q + (p - q) * (sign * square_a - q[axis]) / (p[axis] - q[axis]))
                out.append(p)
            elif inside(q):
                out.append(q + (p - q) * (sign * square_a - q[axis]) / (p[axis] - q[axis]))
        poly = out
        if not poly:
            return 0.0
    xy = np.array(poly)
    return 0.5 * abs(np.dot(xy[:, 0], np.roll(xy[:, 1], 1)) - np.dot(xy[:, 1], np.roll(xy[:, 0], 1)))


@pytest.fixture(scope="module")
def cube(tmp_path_factory):
    path = tmp_path_factory.mktemp("cube") / "cube.step"
    return shapes.write_step(shapes.centred_box(120, 120, 120), str(path))


def test_rotations_cover_the_symmetry_period():
    assert np.allclose(pad(110, 110).rotations_deg(), np.arange(0, 90, 15))
    assert np.allclose(pad(100, 20).rotations_deg(), np.arange(0, 180, 15))
    assert len(pad(100, 20, rotation_step_deg=30).rotations_deg()) == 6


def test_window_max_matches_brute_force():
    rng = np.random.default_rng(3)
    grid = rng.normal(size=(23, 17))
    grid[rng.random(grid.shape) < 0.2] = -np.inf
    for nw, nh in ((5, 4), (6, 7), (1, 1), (23, 17)):
        view = np.lib.stride_tricks.sliding_window_view(grid, (nw, nh))
        assert np.array_equal(lattice.window_max(grid, nw, nh), view.max(axis=(2, 3)))


def test_cube_110_pad_coverage_is_the_pad_face_overlap(cube):
    """120 mm cube, 110 x 110 pad, 50 %: coverage at every rotation equals the share of the pad inside
    the face (nothing else of the cube is within 20 mm below it), to the 1 mm lattice's accuracy."""
    ctx = context(cube)
    tool = pad()
    evaluation = sponge.evaluate(ctx, tool)
    angles, peak, coverage = evaluation.angles, evaluation.peak, evaluation.coverage
    top = np.flatnonzero(ctx.samples.normals[:, 2] > 0.999)
    assert len(top) > 500
    expected = np.array([[clip_area(60.0, ctx.samples.points[k, :2], 55, 55, a) / 110 ** 2 for a in angles]
                         for k in top])
    assert np.abs(coverage[top] - expected).max() < 0.02
    # The brief's closed form at rotation 0: overlap (115 - |x|)(115 - |y|) for |x|, |y| >= 5 mm.
    x, y = np.abs(ctx.samples.points[top, 0]), np.abs(ctx.samples.points[top, 1])
    closed = (np.minimum(115 - x, 110) * np.minimum(115 - y, 110)) / 110 ** 2
    assert np.abs(coverage[top, 0] - closed).max() < 0.02
    assert np.all(peak[top] <= 1e-3)

    result = plan_part(ctx.part, [tool], options=PlanOptions(cluster=False))
    grasps = result.grasp_sets[0]
    on_top = grasps.approach[:, 2] > 0.999
    kept = {tuple(np.round(p, 6)) for p in grasps.positions[on_top]}
    best = expected.max(axis=1)
    for k, b in zip(top, best):
        key = tuple(np.round(ctx.samples.points[k], 6))
        if b >= 0.52:
            assert key in kept
        elif b <= 0.48:
            assert key not in kept
    # Thesis fig. 4.9: the centre stays, the corners drop out.
    assert np.linalg.norm(grasps.positions[on_top][:, :2], axis=1).min() < 3
    corner = np.abs(grasps.positions[on_top][:, :2]).min(axis=1)
    assert corner.max() < 45  # no kept point has both |x| and |y| beyond 45 mm
    assert np.all(grasps.extras["coverage"] >= 0.5 - 1e-9)
    assert set(np.unique(grasps.extras["rotation_deg"])) <= set(angles)


def _holey_plate():
    plate = shapes.box(200, 150, 10)
    for x, y in ((50, 40), (150, 40), (50, 110), (150, 110), (100, 75)):
        plate = shapes.cut(plate, shapes.cylinder(12, 30, base=(x, y, -10)))
    return plate


def test_plate_with_holes_higher_coverage_gives_a_subset(write_part):
    path = write_part(_holey_plate(), "holes")
    loose, strict = pad(80, 80, 5, 0.5), pad(80, 80, 5, 0.7)
    result = plan(path, [loose, strict], options=PlanOptions(cluster=False), density=0.1)
    a, b = result.grasp_sets
    at_50 = {tuple(np.round(p, 6)) for p in a.positions}
    at_70 = {tuple(np.round(p, 6)) for p in b.positions}
    assert at_70 < at_50  # a strict subset
    assert len(at_70) < 0.9 * len(at_50)
    assert np.all(b.extras["coverage"] >= 0.7 - 1e-9)
    # A pad centred on the middle hole's axis covers 1 - pi 12^2 / 80^2 = 0.929 of itself.
    points = np.array([[100.0, 75.0, 10.0]])
    ctx = context(path, SurfaceSamples(points, np.array([[0.0, 0, 1]]), np.zeros(1, np.int64), np.ones(1, bool), 3))
    coverage = sponge.evaluate(ctx, loose).coverage
    exact = 1 - np.pi * 12 ** 2 / 80 ** 2
    slack = lattice.coverage_slack(loose, ctx.options.resolution_mm)
    assert np.all(coverage[0] <= exact + 1e-3)  # never overstated...
    assert np.all(coverage[0] >= exact - slack - 0.012)  # ...and understated by at most the slack


def test_part_too_small_for_the_pad(write_part):
    path = write_part(shapes.centred_box(40, 30, 20), "small")
    result = plan(path, [pad()], density=0.1)
    assert len(result.grasp_sets[0]) == 0
    assert result.grasp_sets[0].rejected["low_coverage"] == result.grasp_sets[0].n_samples
    selection = select_tools(result)
    assert selection["recommended"] is None
    assert "too small" in selection["tools"][0]["reason"]
    assert selection["summary"].startswith("No tool in the set can hold this part")


def test_nothing_may_stand_above_the_pad(write_part):
    """A 30 mm boss on a plate: a 60 x 60 pad (d_p 10) on the plate may not overlap the boss."""
    path = write_part(shapes.fuse(shapes.box(200, 200, 10), shapes.box(20, 20, 30, 90, 90, 10)), "boss")
    tool = pad(60, 60, 10, 0.5)
    result = plan(path, [tool], options=PlanOptions(cluster=False), density=0.1)
    grasps = result.grasp_sets[0]
    assert grasps.rejected["obstructed"] > 0
    low = (grasps.approach[:, 2] > 0.999) & (np.abs(grasps.positions[:, 2] - 10) < 1e-6)
    assert low.sum() > 100
    # Footprint corners at the exported rotation: none may fall within the boss's square (+1 mm).
    from cadgrasp.core.frames import rotate_about
    angle = np.radians(grasps.extras["rotation_deg"][low])
    x = rotate_about(np.tile([1.0, 0, 0], (low.sum(), 1)), grasps.approach[low], angle)[:, :2]
    y = np.column_stack([-x[:, 1], x[:, 0]])
    centre = grasps.positions[low, :2]
    fine = np.linspace(-1, 1, 13)
    for su in fine:
        for sv in fine:
            p = centre + 29 * su * x + 29 * sv * y
            inside = (p[:, 0] > 90) & (p[:, 0] < 110) & (p[:, 1] > 90) & (p[:, 1] < 110)
            assert not inside.any()


@pytest.mark.parametrize("strip_along_y", [False, True])
def test_quaternion_carries_the_pad_rotation(write_part, strip_along_y):
    """A 100 x 20 pad at 90 % on a 200 x 24 strip fits only with its width along the strip."""
    strip = shapes.centred_box(24, 200, 10) if strip_along_y else shapes.centred_box(200, 24, 10)
    path = write_part(strip, "strip")
    tool = pad(100, 20, 5, 0.9)
    result = plan(path, [tool], options=PlanOptions(cluster=False), density=0.1)
    grasps = result.grasp_sets[0]
    top = grasps.approach[:, 2] > 0.999
    assert top.sum() > 10
    assert np.allclose(grasps.extras["rotation_deg"][top], 90.0 if strip_along_y else 0.0)
    from scipy.spatial.transform import Rotation
    tool_x = Rotation.from_quat(grasps.quaternions[top]).apply([1.0, 0, 0])
    along = [0, 1, 0] if strip_along_y else [1, 0, 0]
    assert np.allclose(np.abs(tool_x @ np.array(along, dtype=float)), 1.0, atol=1e-6)


def test_foam_margin_on_a_plate_edge(write_part):
    """A 30 x 30 pad at 50 % reaches its limit when centred on the edge; 2 mm inside it may slide 2 mm."""
    path = write_part(shapes.box(200, 100, 10), "edge")
    inside = 2.0
    points = np.array([[inside, 50.0, 10.0], [inside + 0.3, 50.0, 10.0], [20.0, 50.0, 10.0]])
    samples = SurfaceSamples(points, np.tile([0.0, 0, 1], (3, 1)), np.zeros(3, np.int64), np.ones(3, bool), 3.0)
    ctx = context(path, samples)
    evaluation = sponge.evaluate(ctx, pad(30, 30, 5, 0.5))
    coverage, margin = evaluation.coverage, evaluation.margin
    # One lattice row of a 30-cell pad is 1/30 of its area: the lattice's accuracy here.
    assert abs(coverage[0, 0] - (15 + inside) / 30) <= 1 / 30 + 1e-9
    assert abs(margin[0, 0] - inside) <= ctx.options.resolution_mm
    assert margin[2, 0] == ctx.options.margin_cap_mm  # well inside: the full cap


def test_curved_face_coverage_matches_the_sag(write_part):
    """Cylinder R 40 mm: a 60 x 60 pad (d_p 10, so the planner counts d = 0.9 x (10 - 0.15 x 15) =
    6.975 mm) touches where the sag R - sqrt(R^2 - x^2) <= d, i.e. |x| <= sqrt(R^2 - (R - d)^2) =
    22.6 mm across the axis: coverage 22.6 / 30 = 0.75 with the pad's width across the axis."""
    path = write_part(shapes.cylinder(40, 200, axis=(1.0, 0.0, 0.0)), "cyl")
    ctx = context(path)
    curved = ~ctx.samples.planar & (np.abs(ctx.samples.points[:, 0] - 100) < 40)
    sub = ctx.samples.take(np.flatnonzero(curved))
    ctx = PlanContext(ctx.part, sub, ctx.caster, ctx.options)
    assert pad(60, 60, 10, 0.5).planned_depth_mm == pytest.approx(6.975)
    evaluation = sponge.evaluate(ctx, pad(60, 60, 10, 0.5))
    angles, peak, coverage, margin = evaluation.angles, evaluation.peak, evaluation.coverage, evaluation.margin
    expected = np.sqrt(40 ** 2 - (40 - 6.975) ** 2) / 30
    # The tangent frame's x axis on this cylinder is its axis (+X), so rotation 0 lies the pad along it.
    slack = lattice.coverage_slack(pad(60, 60, 10, 0.5), curved_step(pad(60, 60, 10, 0.5), 1.0))
    assert np.all(coverage[:, 0] <= expected + 0.005)
    assert np.all(coverage[:, 0] >= expected - slack - 0.04)
    assert np.all(np.abs(peak[:, 0]) < 0.05)


@pytest.mark.parametrize("template", [SHIPPED_TEMPLATE, SHARED_TEMPLATE], ids=["shipped", "shared"])
def test_template_foam_pad_reads_the_thesis_fields(template):
    if not template.exists():
        pytest.skip(f"{template} absent")
    data = json.loads(template.read_text())
    entry = next(e for e in data if e["type"] == "sponge")
    tool = parse_tool(entry)
    assert (tool.width_mm, tool.height_mm, tool.thickness_mm) == (110, 110, 30)
    assert tool.penetration_mm == 20 and tool.min_coverage == 0.5
    assert tool.rated_force_n == 54.9 and tool.rated_torque_nm is None and tool.max_payload_kg == 5.6
    assert tool.thesis_specifications()["min_coverage"] == 0.5


def test_template_min_coverage_read_from_either_place_and_refused_twice():
    entry = next(e for e in json.loads(SHIPPED_TEMPLATE.read_text()) if e["type"] == "sponge")
    inner = json.loads(json.dumps(entry))
    inner["specification"]["min_coverage"] = 0.6
    inner.pop("min_coverage", None)
    assert parse_tool(inner).min_coverage == 0.6
    outer = json.loads(json.dumps(inner))
    outer["min_coverage"] = outer["specification"].pop("min_coverage")
    assert parse_tool(outer).min_coverage == 0.6
    same = json.loads(json.dumps(inner))
    same["min_coverage"] = 0.6
    assert parse_tool(same).min_coverage == 0.6
    clash = json.loads(json.dumps(inner))
    clash["min_coverage"] = 0.5
    with pytest.raises(ValueError, match=r"\$\.min_coverage: given twice with different values \(0\.5 here, 0\.6"):
        parse_tool(clash)
    missing = json.loads(json.dumps(inner))
    del missing["specification"]["min_coverage"]
    with pytest.raises(ValueError, match=r"\$\.specification\.min_coverage: required for a foam pad"):
        parse_tool(missing)


def test_coverage_never_overstated_at_the_threshold(write_part):
    """100 x 60 face under a 110 x 110 pad at the centre: exact coverage 6000 / 12100 = 0.496 < 0.5."""
    from cadgrasp.families.sponge.spec import FoamPad

    part = load_part(write_part(shapes.centred_box(100, 60, 20)), density=0.1)
    pad = FoamPad(name="f", width_mm=110, height_mm=110, penetration_mm=20, min_coverage=0.5)
    result = plan_part(part, [pad], spacing=2.0, options=PlanOptions(cluster=False))
    g = result.grasp_sets[0]
    on_top = g.approach[:, 2] > 0.99
    assert np.all(g.extras["coverage"] >= 0.5)
    centre = np.linalg.norm(g.positions[:, :2], axis=1) < 1e-6
    assert not (centre & on_top).any()
    looser = pad.model_copy(update={"min_coverage": 0.48})
    g = plan_part(part, [looser], spacing=2.0, options=PlanOptions(cluster=False)).grasp_sets[0]
    assert (np.linalg.norm(g.positions[:, :2], axis=1)[g.approach[:, 2] > 0.99] < 1e-6).any()
    exact = 6000 / 12100
    top_centre = (np.linalg.norm(g.positions[:, :2], axis=1) < 1e-6) & (g.approach[:, 2] > 0.99)
    assert g.extras["coverage"][top_centre][0] <= exact + 1e-9


@pytest.mark.slow
def test_thin_wall_on_a_curved_face_is_never_under_a_pad(write_part):
    """A 0.8 mm fin 25 mm tall on a gentle cylinder (R 200): curved faces are searched on a coarse
    lattice that can step over the fin, so the pipeline re-tests survivors at full resolution.
    Independent check: no exported pad footprint contains the fin."""
    from scipy.spatial.transform import Rotation

    from cadgrasp.families.sponge.spec import FoamPad

    drum = shapes.cylinder(200, 300, base=(-150, 0, -200), axis=(1.0, 0.0, 0.0))
    fin = shapes.box(300, 0.8, 40, -150, 19.6, -15)
    part = load_part(write_part(shapes.fuse(drum, fin), "drum"), density=0.05)
    pad_tool = FoamPad(name="f", width_mm=110, height_mm=110, penetration_mm=20, min_coverage=0.5)
    grasps = plan_part(part, [pad_tool], spacing=5.0).grasp_sets[0]
    assert len(grasps) > 0
    for position, quaternion in zip(grasps.positions, grasps.quaternions):
        rotation = Rotation.from_quat(quaternion).as_matrix()
        corners = np.array([[sx * 55, sy * 55, 0] for sx in (-1, 1) for sy in (-1, 1)]) @ rotation.T + position
        # The fin is the plane y = 20 (+-0.4) above the drum: the footprint must not straddle it
        # wherever the pad is near the top of the drum.
        if position[2] > -20:
            assert np.all(corners[:, 1] < 19.6) or np.all(corners[:, 1] > 20.4), (position, corners)


def test_footprint_coverage_with_rays_cut_short_reads_as_cast_through(cube, monkeypatch):
    """The exact re-test's rays end under the deepest depth that counts; footprints over the cube's
    top, across its edge and corner, and floating 3 and 40 mm above it (their tops read below the
    floor, so they are cast again whole; 40 mm lies below the cut) give the shares and tops of
    rays cast through the whole part."""
    ctx = context(cube)
    tool = pad(60.0, 40.0)
    points = np.array([[0.0, 0.0, 60.0], [50.0, 0.0, 60.0], [55.0, 55.0, 60.0], [0.0, 30.0, 63.0],
                       [58.0, -58.0, 100.0]])
    axes = np.tile([0.0, 0.0, 1.0], (len(points), 1))
    x_axes = np.tile([np.cos(0.3), np.sin(0.3), 0.0], (len(points), 1))
    depths = (tool.planned_depth_mm, tool.usable_depth_mm)
    cut = sponge.footprint_coverage(ctx, tool, points, axes, x_axes, depths, chunk=2)
    monkeypatch.setattr(sponge, "_TOP_FLOOR_MM", np.inf)   # no cut: every ray runs through the part
    whole = sponge.footprint_coverage(ctx, tool, points, axes, x_axes, depths, chunk=2)
    assert np.array_equal(cut[0], whole[0]) and np.array_equal(cut[1], whole[1])
    assert np.allclose(cut[1], [0.0, 0.0, 0.0, -3.0, -40.0], atol=1e-3)
    assert cut[0][0, 0] == 1.0 and 0.1 < cut[0][0, 1] < 0.9 and 0.0 < cut[0][0, 2] < cut[0][0, 1]
