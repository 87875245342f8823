"""Two-finger parallel grippers: antipodal contact pairs, free approach directions, pad overlap.

Output frame of every grasp (quaternion (x, y, z, w) rotates it into the part frame):

* origin: the midpoint between the two contacts (``position``);
* tool +X: the closing axis, unit vector from ``contact_a`` to ``contact_b``; ``contact_a`` is the
  surface sample the pair was found from, ``contact_b`` the exit point opposite it. The gripper is
  symmetric, so the grasp rotated half a turn about +Z (X -> -X) is the same grasp;
* tool +Z: the approach axis, pointing from the part toward the tool (the robot moves the tool
  along -Z onto the part); it is perpendicular to +X;
* tool +Y = Z x X, along the finger width.

Steps (all vectorised, rays through Embree):

1. Pairs. From each sample, a ray into the material along -n; every exit point (the mesh normal
   points along the ray) is a partner: the first gives the wall, further ones span cavities (a tube
   across its outside diameter). Entry points are never partners: a finger on them would have to
   push from inside a cavity the wrong way. A pair is antipodal when the partner's normal lies in
   the friction cone (angle <= atan(mu)) of the contact line (the sample's own normal lies on it)
   and the jaw width is within the stroke.
2. Approach. ``APPROACH_STEP_DEG`` apart around the closing axis, starting from the world +Z
   projected onto the plane normal to it (world +X when the closing axis is nearly vertical), so
   a grasp "from above" is always tried. The gripper is fingers plus palm (geometry in
   ``spec.py``), each swept from beyond the part's bounding sphere along -Z: a grid of rays
   over each cross-section must not meet the part above the fingertip (finger columns, which also
   cover the finger opened ``PRE_GRASP_CLEARANCE_MM`` wider than the jaw width before closing) or
   above the palm face (palm columns). A thin finger can therefore enter a bore from an open end,
   and a finger that does not fit is rejected wherever it would meet the bore wall.
3. Quality. Pad overlap: share of a grid over each pad rectangle (finger width x pad length, in
   the contact plane) where the surface lies within the tool's ``pad_tolerance_mm`` of that plane;
   the grasp's value is the smaller of the two pads. Force: friction capacity 2 mu F_grip against
   m (g + a), which must reach the safety factor S. Torque: m (g + a) times the lever of the centre of
   mass from the closing line, against ``rated_torque_nm`` or, for a tool without one, the pads'
   twisting friction mu F_grip (r_a + r_b) / S (r: the mean distance of the patch a pad touches from
   the patch's centroid, the grip spread evenly over it). Each pad must touch over ``min_pad_overlap``.
4. Score: 0.75 x the vacuum tools' score (torque ratio, margin, force) + 0.25 x pad overlap. The
   margin is the smaller of the approach clearance (how much further along -Z the gripper could
   go before fingertip or palm meets the part) and the spare stroke (max opening - jaw width) / 2,
   capped at ``margin_cap_mm``.

Near-duplicates are thinned by the pipeline (``cluster.thin_by_distance``, the thesis's f5).
"""
from __future__ import annotations

import numpy as np

from cadgrasp.core.frames import matrices_from_axes, matrices_from_quaternions, orthogonal_unit, quaternions_from_matrices
from cadgrasp.core.grasps import GraspSet
from cadgrasp.core.physics import friction_grip_n
from cadgrasp.families import loads
from cadgrasp.families.planning import PlanContext
from cadgrasp.families.gripper.spec import PRE_GRASP_CLEARANCE_MM, ParallelGripper

APPROACH_STEP_DEG = 30.0
#: Finger columns start this far (mm) outside the contact plane: more than the mesh's chord height,
#: so the contact's own surface does not count as a collision.
_PLANE_GAP_MM = 0.5
#: The pair ray starts this far (mm) inside the material, past the chord height of curved faces.
_INSET_MM = 0.2
_FINGER_STEP_MM = 3.0    # ray grid over a finger's cross-section, at least this fine
_PALM_STEP_MM = 4.0      # the palm is far behind the contact; a coarser grid suffices there
#: Fingertips and palm must stay this far (mm) above what their rays see: a sloped edge between two
#: rays can rise that much higher than at the rays (a 0.8 mm palm graze on caxif_as1_lbracket).
_SWEEP_SAFETY_MM = 1.0
#: Rays end this far (mm) beyond the farthest hit that matters (their bound is rounded to float32).
_RAY_SLACK_MM = 1.0
_PAD_GRID = 15           # pad overlap probes per side of the pad rectangle
_CHUNK = 4000            # candidate poses per batch (bounds memory)
_COARSE_STRIDE = 7       # every 7th finger ray first: most collisions show on a sparse grid
_DIRECTION_BINS = 6      # approach components rounded to 1/6: neighbourhoods about 10 degrees wide
_TRIES = 2               # poses tried per neighbourhood at most before it counts as blocked
_SCORE_OVERLAP_WEIGHT = 0.25


def _contact_pairs(ctx: PlanContext, max_width_mm: float) -> dict:
    """Every (sample, exit point) pair up to ``max_width_mm`` apart, with the exit's mesh normal."""
    pts, nrm = ctx.samples.points, ctx.samples.normals
    ray, dist, tri = ctx.caster.hits_within(pts - nrm * _INSET_MM, -nrm, max_width_mm + _INSET_MM)
    dist = dist + _INSET_MM
    hit_normal = ctx.part.mesh.face_normals[tri]
    along = -nrm[ray]
    exits = np.einsum("ij,ij->i", hit_normal, along) > 0
    keep = exits & (dist > _INSET_MM) & (dist <= max_width_mm)
    ray, dist, hit_normal = ray[keep], dist[keep], hit_normal[keep]
    return {"sample": ray, "width": dist, "a": pts[ray], "b": pts[ray] - nrm[ray] * dist[:, None],
            "axis": -nrm[ray], "cos_b": np.einsum("ij,ij->i", hit_normal, -nrm[ray])}


def _approach_basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors spanning the plane normal to each closing axis; the first is world +Z
    projected onto it (world +X for nearly vertical axes)."""
    ref = np.where((np.abs(axis[:, 2]) > 0.99)[:, None], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    e1 = orthogonal_unit(ref, axis)
    return e1, np.cross(axis, e1)


def _column_tops(ctx: PlanContext, origin, x_axis, y_axis, z_axis, xs, ys, lowest) -> np.ndarray:
    """Height (mm, along +Z from the contact plane) of the part's topmost surface in each column
    through the tool-local points (x, y) = (``xs`` (K, C) or (C,), ``ys`` (C,)); -inf where the column
    is empty or its top lies below ``lowest`` (K,) mm: the rays end there."""
    caster = ctx.caster
    k, c = len(origin), len(ys)
    # X and Y are normal to Z, so one start beyond the bounding sphere serves every column of a pose.
    start = caster.clearance_along(origin, z_axis)
    far = origin + start[:, None] * z_axis
    cells = far[:, None, :] + np.broadcast_to(xs, (k, c))[:, :, None] * x_axis[:, None, :]
    cells += ys[None, :, None] * y_axis[:, None, :]
    down = np.repeat((-z_axis).astype(np.float32), c, axis=0)
    distance, _ = caster.first_hit(cells.reshape(-1, 3), down, max_distance=np.repeat(start - lowest, c))
    return start[:, None] - distance.reshape(k, c)


def _grid(lo: float, hi: float, step: float) -> np.ndarray:
    return np.linspace(lo, hi, max(2, int(np.ceil((hi - lo) / step)) + 1))


def _finger_local(tool: ParallelGripper, width: np.ndarray, step: float):
    """Tool-local ray rows over both fingers' cross-sections: x (K, 2nx) of each row (the inner row of
    each finger first, -x finger then +x) and y (ny,), mm; column j lies at (x[:, j // ny], y[j % ny])."""
    clearance = np.clip((tool.max_opening_mm - width) / 2.0, 0.0, PRE_GRASP_CLEARANCE_MM)
    frac = _grid(0.0, 1.0, step / (tool.finger_thickness_mm + PRE_GRASP_CLEARANCE_MM))
    reach = tool.finger_thickness_mm + clearance - _PLANE_GAP_MM
    offset = width[:, None] / 2.0 + _PLANE_GAP_MM + frac[None, :] * reach[:, None]   # (K, nx)
    ys = _grid(-tool.finger_width_mm / 2.0, tool.finger_width_mm / 2.0, step)
    return np.concatenate([-offset, offset], axis=1), ys


def _palm_local(tool: ParallelGripper, step: float) -> np.ndarray:
    half = tool.max_opening_mm / 2.0 + tool.finger_thickness_mm
    xs = _grid(-half, half, step)
    ys = _grid(-tool.finger_width_mm / 2.0, tool.finger_width_mm / 2.0, step)
    xx, yy = np.meshgrid(xs, ys, indexing="ij")
    return np.column_stack([xx.ravel(), yy.ravel()])


def _pad_probes(tool: ParallelGripper) -> tuple[np.ndarray, np.ndarray]:
    """The pad's probe grid: (P,) coordinates along the finger width and along the approach, mm."""
    ys = np.linspace(-tool.finger_width_mm / 2.0, tool.finger_width_mm / 2.0, _PAD_GRID)
    zs = np.linspace(-tool.pad_mm / 2.0, tool.pad_mm / 2.0, _PAD_GRID)
    return tuple(g.ravel() for g in np.meshgrid(ys, zs, indexing="ij"))


def _patch_twist(touching: np.ndarray, yy: np.ndarray, zz: np.ndarray) -> np.ndarray:
    """(...,) twisting friction of the patch of a pad that touches (``touching`` (..., P) bool over
    the probes ``yy``, ``zz`` (P,) mm), as a share of the whole pad's: the grip spread evenly over the
    patch resists mu F times the patch's mean distance from its centroid, about which it turns.

    A compliant pad spreads the grip over the area it touches: in the simulation (rubber-like pads) a
    plate held by half of each pad turned between 0.5 and 0.7 of the whole pads' capacity, where the
    half patch's mean radius gives 0.72 (docs/history.md)."""
    w = touching.astype(np.float64)
    n = np.maximum(w.sum(axis=-1, keepdims=True), 1.0)
    cy, cz = (w * yy).sum(axis=-1, keepdims=True) / n, (w * zz).sum(axis=-1, keepdims=True) / n
    radius = (w * np.hypot(yy - cy, zz - cz)).sum(axis=-1) / n[..., 0]
    return radius / np.hypot(yy, zz).mean()


def _pad_overlap(ctx: PlanContext, tool: ParallelGripper, contact, inward, y_axis, z_axis):
    """Share of the pad rectangle at ``contact`` (finger pressing along ``inward``) that touches, and
    its patch's twisting friction as a share of the whole pad's (``_patch_twist``): two (n,) arrays."""
    tol = tool.pad_tolerance_mm
    yy, zz = _pad_probes(tool)
    probe = 2.0 * tol
    points = contact[:, None, :] + yy[None, :, None] * y_axis[:, None, :]
    points += zz[None, :, None] * z_axis[:, None, :]
    points -= probe * inward[:, None, :]
    direction = np.repeat(inward.astype(np.float32), len(yy), axis=0)
    # A hit farther than probe + tol cannot touch: the rays end just beyond.
    distance, _ = ctx.caster.first_hit(points.reshape(-1, 3), direction, max_distance=probe + tol + _RAY_SLACK_MM)
    touching = np.abs(distance.reshape(len(contact), -1) - probe) <= tol
    return touching.mean(axis=1), _patch_twist(touching, yy, zz)


def _finger_stages(n_columns: int, ny: int) -> list[np.ndarray]:
    """Masks over the finger columns (``_finger_local``'s order: row-major over x, ``ny`` columns a
    row), in the order they are cast: two columns of each finger's inner row (next to the contact),
    the rest of the inner rows, every ``_COARSE_STRIDE``-th of the other columns, then the rest.
    Most colliding poses meet the part right beside the contact (on nist_ctc_02 the two-column
    probe alone decides 94% of them), and a pose stops being cast once one column collides."""
    column = np.arange(n_columns)
    nx = n_columns // (2 * ny)
    inner = (column // ny) % nx == 0
    middle = inner & (column % ny == (ny - 1) // 2)
    quarters = inner & ~middle & np.isin(column % ny, np.rint(np.array([0.25, 0.75]) * (ny - 1)))
    coarse = ~inner & (column % _COARSE_STRIDE == 0)
    return [middle, quarters, inner & ~middle & ~quarters, coarse, ~inner & ~coarse]


def _collision_free(ctx: PlanContext, tool: ParallelGripper, mid, x_axis, y_axis, z_axis, width):
    """Mask of poses whose fingers and palm sweep in freely, and their approach clearance (mm; final
    only where free: a pose stops being cast at its first stage that collides).

    Coarse to fine: a few finger rays beside the contact reject most colliding poses cheaply, then
    the other finger columns and the palm grid (its centre column first) run on the rest only
    (``_finger_stages``). A free pose has every column cast whatever the order, so the verdict and
    clearance do not depend on it."""
    step_f = max(ctx.options.resolution_mm, _FINGER_STEP_MM)
    finger_x, finger_y = _finger_local(tool, width, step_f)
    palm = _palm_local(tool, max(ctx.options.resolution_mm, _PALM_STEP_MM))
    free = np.ones(len(mid), dtype=bool)
    clearance = np.full(len(mid), np.inf)
    floors = (-tool.tip_past_contact_mm, tool.palm_behind_contact_mm)
    # Columns whose top lies more than the margin cap below the fingertip or palm face change
    # neither the verdict nor the capped margin: their rays end there.
    lowest = [floor - _SWEEP_SAFETY_MM - ctx.options.margin_cap_mm - _RAY_SLACK_MM for floor in floors]
    ny = len(finger_y)
    column = np.arange(finger_x.shape[1] * ny)
    fingers = _finger_stages(len(column), ny)
    palm_coarse = np.arange(len(palm)) % _COARSE_STRIDE == 0
    # The part's own wall between the contacts meets the palm first straight above the midpoint
    # (on nist_ctc_01 that one column decides 95% of the palm collisions).
    palm_centre = np.arange(len(palm)) == np.argmin(np.abs(palm).sum(axis=1))
    finger_columns = lambda i, m: (finger_x[i][:, column[m] // ny], finger_y[column[m] % ny])   # noqa: E731
    palm_columns = lambda i, m: (palm[m, 0], palm[m, 1])              # noqa: E731
    # A body's highest top so far is kept, so no column is cast twice.
    stages = [(0, finger_columns, fingers[0]), (0, finger_columns, fingers[1]), (1, palm_columns, palm_centre),
              (0, finger_columns, fingers[2]), (0, finger_columns, fingers[3]),
              (1, palm_columns, palm_coarse & ~palm_centre), (0, finger_columns, fingers[4]),
              (1, palm_columns, ~palm_coarse & ~palm_centre)]
    highest = np.full((2, len(mid)), -np.inf)
    palm_clear = None
    for body, columns, which in stages:
        idx = np.flatnonzero(free)
        if body == 1 and len(idx):
            # Where the part cannot reach that high, no palm column changes the verdict or the capped margin.
            if palm_clear is None:
                palm_clear = np.zeros(len(mid), dtype=bool)
                palm_clear[idx] = _below(ctx, mid[idx], z_axis[idx], lowest[1])
            idx = idx[~palm_clear[idx]]
        if len(idx) == 0 or not which.any():
            continue
        xs, ys = columns(idx, which)
        tops = _column_tops(ctx, mid[idx], x_axis[idx], y_axis[idx], z_axis[idx], xs, ys,
                            np.full(len(idx), lowest[body]))
        highest[body, idx] = np.maximum(highest[body, idx], tops.max(axis=1))
        room = floors[body] - highest[body, idx] - _SWEEP_SAFETY_MM
        clearance[idx] = np.minimum(clearance[idx], room)
        free[idx] = room > 0
    return free, clearance


def _below(ctx: PlanContext, origin, z_axis, height: float) -> np.ndarray:
    """(K,) bool: no point of the part lies ``height`` mm or higher along each +Z above its origin
    (bounded by the part's box and its bounding sphere), so no column there can meet it."""
    lo, hi = ctx.part.mesh.bounds
    box = np.maximum(z_axis * lo, z_axis * hi).sum(axis=1)
    sphere = z_axis @ ctx.caster.bounding_centre + ctx.caster.bounding_radius
    return np.minimum(box, sphere) - np.einsum("ij,ij->i", origin, z_axis) < height


def _pose_groups(mid, z_axis, cell_mm: float) -> np.ndarray:
    """Group label per pose: same midpoint cell and approach direction within about 10 degrees.
    The pipeline keeps at most one grasp per such neighbourhood anyway."""
    key = np.column_stack([np.floor(mid / cell_mm), np.round(z_axis * _DIRECTION_BINS)]).astype(np.int64)
    if len(key) == 0:
        return np.zeros(0, dtype=np.int64)
    # The rows as one mixed-radix number (first column most significant) sort like the rows
    # themselves, and a 1-D sort is many times cheaper than sorting rows.
    key = key - key.min(axis=0)
    span = key.max(axis=0) + 1
    if float(np.prod(span.astype(float))) < 2.0 ** 62:
        weights = np.concatenate([np.cumprod(span[::-1])[::-1][1:], [1]])
        _, label = np.unique(key @ weights, return_inverse=True)
    else:
        _, label = np.unique(key, axis=0, return_inverse=True)
    return label.ravel()


def _part_check(ctx: PlanContext, tool: ParallelGripper) -> dict | None:
    """The checks that do not depend on the grasp (payload, friction capacity): the rejection
    counts when the part fails them, else None."""
    verdict = loads.unliftable(ctx.part, ctx.options, tool.max_payload_kg, _capacity_n(tool))
    return None if verdict is None else {verdict: len(ctx.samples)}


def _twist_capacity_nm(tool: ParallelGripper) -> float:
    """Moment (N*m) that pad friction can resist about the closing axis: each pad, pressed with
    F_grip spread evenly, resists mu F_grip times the mean distance of its area from its centre."""
    return friction_grip_n(tool.friction_coefficient, tool.grip_force_n) * tool.pad_mean_radius_mm() / 1000.0


def _torque_limit_nm(ctx: PlanContext, tool: ParallelGripper) -> float:
    """The rated torque when the tool has one, else the pads' twisting friction divided by the safety
    factor (the same margin the force check asks of friction): without a limit on the weight's
    moment about the closing axis a part turns out between the fingers."""
    if tool.rated_torque_nm is not None:
        return tool.rated_torque_nm
    return _twist_capacity_nm(tool) / ctx.options.safety_factor


def _capacity_n(tool: ParallelGripper) -> float:
    """Friction capacity of the two contacts against a pull along the pads, N."""
    return friction_grip_n(tool.friction_coefficient, tool.grip_force_n)


def _graspable_pairs(pairs: dict, tool: ParallelGripper) -> np.ndarray:
    """Indices of the contact pairs within the friction cone and the stroke."""
    cone = np.cos(np.arctan(tool.friction_coefficient))
    return np.flatnonzero((pairs["cos_b"] >= cone) & (pairs["width"] >= tool.min_opening_mm)
                          & (pairs["width"] <= tool.max_opening_mm))


def _approach_poses(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every pair x every approach angle, pair-major: the pair of each pose and its unit approach."""
    e1, e2 = _approach_basis(axis)
    angles = np.radians(np.arange(0.0, 360.0, APPROACH_STEP_DEG))
    pair_of = np.repeat(np.arange(len(axis)), len(angles))
    ang = np.tile(angles, len(axis))
    return pair_of, np.cos(ang)[:, None] * e1[pair_of] + np.sin(ang)[:, None] * e2[pair_of]


def _try_ranks(mid: np.ndarray, z_axis: np.ndarray, torque_nm: np.ndarray, cell_mm: float):
    """Neighbourhood of each pose and the order its poses are tried in: 0 for the lowest-torque pose
    of each neighbourhood, then 1, 2, ... in a seeded random order (so later tries spread over it)."""
    group = _pose_groups(mid, z_axis, cell_mm)
    best = np.lexsort((np.round(torque_nm, 12), group))
    jitter = np.random.default_rng(0).random(len(group))
    jitter[best[np.r_[True, group[best][1:] != group[best][:-1]]]] = -1.0
    order = np.lexsort((jitter, group))
    starts = np.r_[True, group[order][1:] != group[order][:-1]]
    position = np.arange(len(order))
    try_rank = np.empty(len(group), dtype=np.int64)
    try_rank[order] = position - np.maximum.accumulate(np.where(starts, position, 0))
    return group, try_rank


def _sweep_tries(ctx, tool, live, group, try_rank, pair_of, mid, axis, z_all, width):
    """Collision sweeps, try by try, of the poses ``live`` whose neighbourhood has no free pose yet:
    per pose (all of ``pair_of``) whether it is free, whether it was swept, and its clearance (mm)."""
    free = np.zeros(len(pair_of), dtype=bool)
    evaluated = np.zeros(len(pair_of), dtype=bool)
    clearance = np.zeros(len(pair_of))
    resolved = np.zeros(group.max() + 1 if len(group) else 0, dtype=bool)
    for attempt in range(_TRIES):
        mask = (try_rank == attempt) & ~resolved[group]
        todo = live[mask]
        for start in range(0, len(todo), _CHUNK):
            t = todo[start:start + _CHUNK]
            p = pair_of[t]
            y_t = np.cross(z_all[t], axis[p])
            free[t], clearance[t] = _collision_free(ctx, tool, mid[p], axis[p], y_t, z_all[t], width[p])
        evaluated[todo] = True
        resolved[group[mask][free[todo]]] = True
    return free, evaluated, clearance


def _pad_checks(ctx, tool, a, b, x_axis, z_axis, checks: dict):
    """Pad overlap of each free pose (the smaller pad), its twist share (the two pads' mean
    ``_patch_twist``) and the checks with the twist limit scaled by that share; returns (overlap,
    twist, checks, overlap_ok, good)."""
    y_axis = np.cross(z_axis, x_axis)
    overlap, twist = _pad_overlap(ctx, tool, a, x_axis, y_axis, z_axis) if len(a) else (np.zeros(0), np.zeros(0))
    # The second pad matters only where the first touches enough: elsewhere the pose fails anyway.
    both = np.flatnonzero(overlap >= tool.min_pad_overlap)
    if len(both):
        overlap_b, twist_b = _pad_overlap(ctx, tool, b[both], -x_axis[both], y_axis[both], z_axis[both])
        overlap[both] = np.minimum(overlap[both], overlap_b)
        twist[both] = 0.5 * (twist[both] + twist_b)
    if tool.rated_torque_nm is None and len(a):
        # Twisting friction acts over the patch each pad touches (the mean of the two pads' shares).
        limit = _torque_limit_nm(ctx, tool) * np.maximum(twist, 1e-9)
        checks["torque_ratio"] = checks["torque_nm"] / limit
        checks["torque_ok"] = checks["torque_nm"] <= limit
    overlap_ok = overlap >= tool.min_pad_overlap
    return overlap, twist, checks, overlap_ok, overlap_ok & checks["torque_ok"]


def _take(checks: dict, index) -> dict:
    return {k: (v[index] if isinstance(v, np.ndarray) else v) for k, v in checks.items()}


def _plan_tool(ctx: PlanContext, tool: ParallelGripper, pairs: dict) -> GraspSet:
    samples, opts = ctx.samples, ctx.options
    n = len(samples)
    sel = _graspable_pairs(pairs, tool)
    paired_samples = np.unique(pairs["sample"][sel])
    rejected = {"no_pair": int(n - len(paired_samples)), "collision": 0, "torque": 0}
    if len(sel) == 0:
        return GraspSet.empty(tool, rejected, n)
    a, b, axis, width = pairs["a"][sel], pairs["b"][sel], pairs["axis"][sel], pairs["width"][sel]
    sample = pairs["sample"][sel]
    mid = 0.5 * (a + b)
    pair_of, z_all = _approach_poses(axis)

    # Torque needs no rays: a pose that fails it is never cast, and within a neighbourhood the
    # lowest-torque pose is tried first; a neighbourhood whose first try collided gets up to _TRIES.
    checks_all = loads.load_checks(ctx, mid[pair_of], axis[pair_of], _capacity_n(tool), _torque_limit_nm(ctx, tool),
                                    tool.max_payload_kg)
    torque_ok = checks_all["torque_ok"]
    rejected["torque"] = int(len(paired_samples) - len(np.unique(sample[pair_of[torque_ok]])))
    live = np.flatnonzero(torque_ok)
    if len(live) == 0:
        return GraspSet.empty(tool, {**rejected, "pad_overlap": 0}, n)
    radius = max(opts.position_eps_mm or 1.5 * samples.spacing, tool.footprint_radius_mm())
    group, try_rank = _try_ranks(mid[pair_of[live]], z_all[live], checks_all["torque_nm"][live], radius / 2.0)
    free, evaluated, clearance = _sweep_tries(ctx, tool, live, group, try_rank, pair_of, mid, axis, z_all, width)
    keep = np.flatnonzero(free)
    rejected["collision"] = int(len(np.setdiff1d(sample[pair_of[evaluated]], sample[pair_of[keep]])))

    p = pair_of[keep]
    x_axis, z_axis, clearance = axis[p], z_all[keep], clearance[keep]
    overlap, twist, checks, overlap_ok, good = _pad_checks(ctx, tool, a[p], b[p], x_axis, z_axis,
                                                           _take(checks_all, keep))
    # A sample that lost all its poses here lost them to the twist limit if some pose had the overlap.
    lost = np.setdiff1d(sample[p], sample[p[good]])
    twisted = np.intersect1d(lost, sample[p[overlap_ok]])
    rejected["torque"] += int(len(twisted))
    rejected["pad_overlap"] = int(len(lost) - len(twisted))
    p, x_axis, z_axis, clearance = p[good], x_axis[good], z_axis[good], clearance[good]
    overlap, twist = overlap[good], twist[good]
    checks = _take(checks, good)
    spare = (tool.max_opening_mm - width[p]) / 2.0
    margin = np.minimum(np.minimum(clearance, spare), opts.margin_cap_mm)
    score = ((1.0 - _SCORE_OVERLAP_WEIGHT) * loads.score(ctx, checks, margin)
             + _SCORE_OVERLAP_WEIGHT * overlap)
    quaternions = quaternions_from_matrices(matrices_from_axes(x_axis, z_axis))
    return GraspSet(
        tool=tool, positions=mid[p], approach=z_axis, quaternions=quaternions,
        torque_nm=checks["torque_nm"], score=score, face=samples.face[sample[p]],
        score_parts={"torque_ratio": checks["torque_ratio"],
                     "force_safety_factor": checks["force_safety_factor"],
                     "margin_mm": margin, "overlap": overlap},
        extras={"jaw_width": width[p], "contact_a": a[p], "contact_b": b[p], "pad_overlap": overlap,
                "pad_twist": twist},
        rejected=rejected, n_samples=n)


def plan(ctx: PlanContext, tools: list[ParallelGripper]) -> list[GraspSet]:
    """Candidate grasps (before thinning) of every gripper in ``tools``."""
    n = len(ctx.samples)
    if n == 0:
        return [GraspSet.empty(t, {"no_samples": 0}) for t in tools]
    verdicts = [_part_check(ctx, t) for t in tools]
    able = [t for t, v in zip(tools, verdicts) if v is None]
    # Pairs are shared by all grippers; a part too heavy for every one of them needs no rays at all.
    pairs = _contact_pairs(ctx, max(t.max_opening_mm for t in able)) if able else None
    return [GraspSet.empty(t, v, n) if v is not None else _plan_tool(ctx, t, pairs)
            for t, v in zip(tools, verdicts)]


def perturbed_pass(ctx: PlanContext, grasps: GraspSet, positions: np.ndarray, axes: np.ndarray,
                   x_axes: np.ndarray) -> np.ndarray:
    """(K, M) bool: which of M perturbed placements (midpoints, approach axes and closing axes, each
    (K, M, 3), part frame; ``planning.robust``) of each of the K grasps still pass the planner's
    tests: the fingers, opened to the grasp's pre-grasp opening, close along the perturbed closing
    axis onto the first surfaces facing them; the jaw width is within the stroke, both contacts
    within the friction cone, both pads touch enough (``_perturbed_overlap``), fingers and palm
    sweep in freely and the load checks pass (the twist limit of the patches that touch, as in
    ``_pad_checks``)."""
    tool = grasps.tool
    k, m = positions.shape[:2]
    mid, z_axis, x_axis = positions.reshape(-1, 3), axes.reshape(-1, 3), x_axes.reshape(-1, 3)
    opening = np.repeat(tool.openings_mm(np.asarray(grasps.extras["jaw_width"], dtype=float))[0], m)
    a, b, width, ok = _closing_contacts(ctx, tool, mid, x_axis, opening)
    y_axis = np.cross(z_axis, x_axis)
    nominal = matrices_from_quaternions(grasps.quaternions)
    x0, y0, z0 = nominal[:, :, 0], nominal[:, :, 1], nominal[:, :, 2]
    frames = [v.reshape(k, m, 3) for v in (x_axis, y_axis, z_axis)]
    overlap_a, twist_a = _perturbed_overlap(ctx, tool, grasps.extras["contact_a"], (x0, y0, z0),
                                            a.reshape(k, m, 3), frames)
    overlap_b, twist_b = _perturbed_overlap(ctx, tool, grasps.extras["contact_b"], (-x0, y0, z0),
                                            b.reshape(k, m, 3), [-frames[0], frames[1], frames[2]])
    ok &= np.minimum(overlap_a, overlap_b).ravel() >= tool.min_pad_overlap
    twist = 0.5 * (twist_a + twist_b).ravel()
    limit = _torque_limit_nm(ctx, tool) * (np.maximum(twist, 1e-9) if tool.rated_torque_nm is None else 1.0)
    checks = loads.load_checks(ctx, 0.5 * (a + b), x_axis, _capacity_n(tool), limit, tool.max_payload_kg)
    ok &= checks["torque_ok"] & checks["force_ok"] & checks["payload_ok"]
    for start in range(0, len(mid), _CHUNK):
        rows = np.arange(start, min(start + _CHUNK, len(mid)))
        rows = rows[ok[rows]]
        if len(rows):
            ok[rows] = _collision_free(ctx, tool, 0.5 * (a[rows] + b[rows]), x_axis[rows], y_axis[rows],
                                       z_axis[rows], width[rows])[0]
    return ok.reshape(k, m)


def _perturbed_overlap(ctx: PlanContext, tool: ParallelGripper, nominal_contact, nominal_frame, contacts,
                       frames) -> tuple[np.ndarray, np.ndarray]:
    """(K, M) pad overlap and (K, M) patch twist share (``_pad_overlap``'s) of one finger's pad at M
    perturbed contacts (K, M, 3) with frames (inward, width, approach axes, (K, M, 3) each) of each of K grasps, read off one map
    per grasp instead of rays per placement: the depth of the surface below the grasp's own pad
    plane (nominal contact (K, 3), frame of three (K, 3) axes), on a grid at the pad probes' spacing
    over everything the perturbed pads cover. A probe touches where the surface lies within the
    pad tolerance of its perturbed pad plane."""
    tol = tool.pad_tolerance_mm
    yy, zz = _pad_probes(tool)
    inward0, y0, z0 = (np.asarray(v, dtype=float) for v in nominal_frame)
    inward, y, z = frames
    out, twist = np.zeros(contacts.shape[:2]), np.zeros(contacts.shape[:2])
    step = min(tool.finger_width_mm, tool.pad_mm) / (_PAD_GRID - 1)
    for start in range(0, len(contacts), 64):
        g = slice(start, start + 64)
        # A probe at (yy, zz) on a perturbed pad, in the grasp's own pad frame: each coordinate is
        # the pad centre's plus yy and zz times the perturbed axes' components (no (G, M, P, 3) array).
        centre = contacts[g] - np.asarray(nominal_contact, dtype=float)[g, None, :]          # (G, M, 3)
        coordinates = []
        for axis0 in (y0[g], z0[g], inward0[g]):
            along = np.einsum("gmi,gi->gm", centre, axis0)[..., None]
            coordinates.append(along + yy * np.einsum("gmi,gi->gm", y[g], axis0)[..., None]
                               + zz * np.einsum("gmi,gi->gm", z[g], axis0)[..., None])     # (G, M, P)
        u, v, depth = coordinates
        u_lo, v_lo = u.min(axis=(1, 2)), v.min(axis=(1, 2))
        nu = int(np.ceil((u.max(axis=(1, 2)) - u_lo).max() / step)) + 1
        nv = int(np.ceil((v.max(axis=(1, 2)) - v_lo).max() / step)) + 1
        back = 2.0 * tol + float(np.abs(depth).max())
        gu, gv = np.meshgrid(np.arange(nu) * step, np.arange(nv) * step, indexing="ij")
        nodes = (np.asarray(nominal_contact, dtype=float)[g, None, :] - back * inward0[g, None, :]
                 + (u_lo[:, None] + gu.ravel()[None])[..., None] * y0[g, None, :]
                 + (v_lo[:, None] + gv.ravel()[None])[..., None] * z0[g, None, :])          # (G, N, 3)
        direction = np.repeat(inward0[g].astype(np.float32), nu * nv, axis=0)
        distance, _ = ctx.caster.first_hit(nodes.reshape(-1, 3), direction,
                                           max_distance=2.0 * back + tol + _RAY_SLACK_MM)
        surface = (distance.reshape(-1, nu, nv) - back)                                     # (G, nu, nv)
        iu = np.clip(np.rint((u - u_lo[:, None, None]) / step).astype(np.int64), 0, nu - 1)
        iv = np.clip(np.rint((v - v_lo[:, None, None]) / step).astype(np.int64), 0, nv - 1)
        rows = np.arange(surface.shape[0])[:, None, None]
        touching = np.abs(surface[rows, iu, iv] - depth) <= tol
        out[g], twist[g] = touching.mean(axis=2), _patch_twist(touching, yy, zz)
    return out, twist


def _closing_contacts(ctx: PlanContext, tool: ParallelGripper, mid, x_axis, opening):
    """Where two fingers opened to ``opening`` (n,) mm about ``mid`` (n, 3) and closing along
    ``x_axis`` (n, 3) first touch the part: contacts a and b (n, 3), the jaw width (n,) mm, and
    whether both touch a surface facing them within the friction cone at a width in the stroke."""
    half = opening[:, None] / 2.0
    start_a, start_b = mid - half * x_axis, mid + half * x_axis
    reach = opening + _RAY_SLACK_MM
    da, ta = ctx.caster.first_hit(start_a, x_axis, max_distance=reach)
    db, tb = ctx.caster.first_hit(start_b, -x_axis, max_distance=reach)
    ok = (ta >= 0) & (tb >= 0)
    normals = ctx.part.mesh.face_normals
    cone = np.cos(np.arctan(tool.friction_coefficient))
    facing_a = np.where(ok, -np.einsum("ij,ij->i", normals[np.maximum(ta, 0)], x_axis), -1.0)
    facing_b = np.where(ok, np.einsum("ij,ij->i", normals[np.maximum(tb, 0)], x_axis), -1.0)
    da, db = np.where(ok, da, 0.0), np.where(ok, db, 0.0)
    width = opening - da - db
    ok &= (facing_a >= cone) & (facing_b >= cone) & (width >= tool.min_opening_mm) & (width > 0)
    return start_a + da[:, None] * x_axis, start_b - db[:, None] * x_axis, width, ok
