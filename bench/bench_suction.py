"""Suction benchmark: samples/s of the suction evaluation, whole-process time per part for every file
of ../shared/cad with the built-in cups, and the speed-up over a brute-force reference (the thesis's
Algorithm 2: for each sample, every triangle tested against every height-map cell) with a check that
both give the same height maps.

    python bench/bench_suction.py [--parts DIR] [--reference-samples 40]
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from cadgrasp import PlanOptions, load_part, plan_part
from cadgrasp.core.frames import tangent_frames
from cadgrasp.geometry.heightmap import disk_offsets, local_heights
from cadgrasp.geometry.raycast import RayCaster
from cadgrasp.part.sampling import sample_surface
from cadgrasp.families.suction.spec import SuctionCup
from cadgrasp.tools import builtin_catalogue

ROOT = Path(__file__).resolve().parents[1]


def brute_force_heights(triangles: np.ndarray, point, normal, x_axis, offsets) -> np.ndarray:
    """Topmost height over each cell: every triangle, point-in-triangle in the sample's frame."""
    y_axis = np.cross(normal, x_axis)
    local = np.stack([(triangles - point) @ x_axis, (triangles - point) @ y_axis, (triangles - point) @ normal], -1)
    a, b, c = local[:, 0], local[:, 1], local[:, 2]
    best = np.full(len(offsets), -np.inf)
    for k, (x, y) in enumerate(offsets):  # the per-cell loop is the reference's whole point
        v0, v1 = b[:, :2] - a[:, :2], c[:, :2] - a[:, :2]
        v2 = np.array([x, y]) - a[:, :2]
        den = v0[:, 0] * v1[:, 1] - v1[:, 0] * v0[:, 1]
        ok = np.abs(den) > 1e-12
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (v2[:, 0] * v1[:, 1] - v1[:, 0] * v2[:, 1]) / den
            t = (v0[:, 0] * v2[:, 1] - v2[:, 0] * v0[:, 1]) / den
            inside = ok & (s >= -1e-9) & (t >= -1e-9) & (s + t <= 1 + 1e-9)
        if inside.any():
            z = a[inside, 2] + s[inside] * (b[inside, 2] - a[inside, 2]) + t[inside] * (c[inside, 2] - a[inside, 2])
            best[k] = z.max()
    return best


def reference_check(part, samples, radius: float, h: float, count: int):
    caster = RayCaster(part.mesh)
    # A tiny off-lattice shift keeps cells off walls that lie exactly on the integer mm lattice: a ray
    # grazing a vertical face is a tie that the two methods may break differently.
    offsets = disk_offsets(radius, h) + np.array([1.3e-3, 0.7e-3])
    rng = np.random.default_rng(0)
    pick = rng.choice(len(samples), size=min(count, len(samples)), replace=False)
    pts, nrm = samples.points[pick], samples.normals[pick]
    x_axes, _ = tangent_frames(nrm)
    t0 = time.perf_counter()
    fast = local_heights(caster, pts, nrm, offsets)
    t_fast = time.perf_counter() - t0
    t0 = time.perf_counter()
    slow = np.stack([brute_force_heights(part.mesh.triangles, p, n, x, offsets) for p, n, x in zip(pts, nrm, x_axes)])
    t_slow = time.perf_counter() - t0
    both = np.isfinite(fast) & np.isfinite(slow)
    agree = np.mean((np.isfinite(fast) == np.isfinite(slow))) if fast.size else 1.0
    err = float(np.abs(fast[both] - slow[both]).max()) if both.any() else 0.0
    return len(pick), t_slow / len(pick), t_fast / len(pick), agree, err


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--parts", default=str(ROOT.parent / "shared" / "cad"))
    parser.add_argument("--reference-samples", type=int, default=30)
    args = parser.parse_args()
    cups = [t for t in builtin_catalogue() if isinstance(t, SuctionCup)]
    files = sorted(p for p in Path(args.parts).iterdir() if p.suffix.lower() in (".step", ".stp"))
    print(f"{'part':34s} {'tris':>7s} {'samples':>8s} {'load s':>7s} {'plan s':>7s} {'eval s':>7s} "
          f"{'samples/s':>10s} {'grasps':>7s}")
    totals = []
    for path in files:
        t0 = time.perf_counter()
        unit = "mm" if "inch_quirk" in path.name else None
        part = load_part(path, allow_assembly=True, unit=unit, material="abs")
        t_load = time.perf_counter() - t0
        t0 = time.perf_counter()
        result = plan_part(part, cups, options=PlanOptions())
        t_plan = time.perf_counter() - t0
        ev = result.timings["evaluate"]
        totals.append(t_plan)
        print(f"{path.name:34s} {len(part.mesh.faces):7d} {len(result.samples):8d} {t_load:7.2f} {t_plan:7.2f} "
              f"{ev:7.2f} {len(result.samples) / max(ev, 1e-9):10.0f} {sum(map(len, result.grasp_sets)):7d}")
    print(f"plan time after reading, 4 cups: median {np.median(totals):.2f} s, max {max(totals):.2f} s")

    print("\nbrute-force reference (thesis Algorithm 2) vs Embree height maps, 50 mm cup disk at 1 mm:")
    for name in ("caxif_as1_lbracket.stp", "soarm_mounting_plate.step", "caxif_as1_plate.stp"):
        path = Path(args.parts) / name
        if not path.exists():
            continue
        part = load_part(path)
        samples = sample_surface(part)
        n, slow, fast, agree, err = reference_check(part, samples, 25.0, 1.0, args.reference_samples)
        print(f"{name:34s} tris {len(part.mesh.faces):6d}  reference {1 / slow:8.1f} samples/s  "
              f"embree {1 / fast:9.1f} samples/s  speed-up {slow / fast:7.0f}x  "
              f"hit/miss agree {agree * 100:.2f}%  max height diff {err:.2e} mm  (n={n})")


if __name__ == "__main__":
    main()
