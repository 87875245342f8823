"""Foam-pad benchmark: per part of ../shared/cad, the foam catalogue's evaluation time (plane and
curved samples), samples x rotations per second, and grasps found; then a 120 mm cube for scale.

    python bench/bench_sponge.py [--parts DIR] [--only NAME_SUBSTRING] [--density G_PER_CM3]
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from cadgrasp import PlanOptions, load_part, plan_part
from cadgrasp.tools import builtin_catalogue

ROOT = Path(__file__).resolve().parents[1]


def bench_part(path: Path, pads, density: float | None = None) -> dict:
    t0 = time.perf_counter()
    try:
        part = load_part(path, allow_assembly=True, density=density)
    except Exception as error:  # noqa: BLE001 - a bench reports and moves on
        return {"name": path.name, "error": str(error)}
    load = time.perf_counter() - t0
    result = plan_part(part, pads, options=PlanOptions())
    evaluate = result.timings["evaluate"]
    pairs = sum(len(result.samples) * len(p.rotations_deg()) for p in pads)
    return {"name": path.name, "samples": len(result.samples), "curved": int((~result.samples.planar).sum()),
            "load": load, "evaluate": evaluate, "cluster": result.timings["cluster_rank"],
            "pairs_per_s": pairs / max(evaluate, 1e-9), "grasps": [len(g) for g in result.grasp_sets]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--parts", default=str(ROOT.parent / "shared" / "cad"))
    parser.add_argument("--only", default="")
    parser.add_argument("--density", type=float, help="g/cm^3 (default steel, which most pads cannot lift; "
                                                      "pass e.g. 0.05 to time the geometry on every part)")
    args = parser.parse_args()
    pads = [t for t in builtin_catalogue() if t.family == "sponge"]
    print("pads:", ", ".join(f"{p.name} ({p.width_mm:g}x{p.height_mm:g}, {len(p.rotations_deg())} rotations)"
                             for p in pads))
    files = sorted(p for p in Path(args.parts).iterdir() if p.suffix.lower() in (".stp", ".step"))
    print(f"{'part':36s} {'samples':>7s} {'curved':>6s} {'eval s':>7s} {'clust s':>7s} "
          f"{'pairs/s':>9s}  grasps per pad")
    totals = []
    for path in files:
        if args.only not in path.name:
            continue
        row = bench_part(path, pads, args.density)
        if "error" in row:
            print(f"{row['name']:36s} skipped: {row['error'][:60]}")
            continue
        totals.append(row)
        print(f"{row['name']:36s} {row['samples']:7d} {row['curved']:6d} {row['evaluate']:7.2f} "
              f"{row['cluster']:7.2f} {row['pairs_per_s']:9.0f}  {row['grasps']}")
    if totals:
        evals = np.array([r["evaluate"] for r in totals])
        print(f"{len(totals)} parts: evaluation median {np.median(evals):.2f} s, max {evals.max():.2f} s, "
              f"total {evals.sum():.1f} s")


if __name__ == "__main__":
    main()
