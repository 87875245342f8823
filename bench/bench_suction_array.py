"""Suction-array benchmark: planning a frame of 4 and of 8 cups against planning its single cup, on
the same part and samples, per part of ../shared/cad (the issue's targets: 4 cups at most 3x, 8 at
most 5x, medians over the parts).

    python bench/bench_suction_array.py [--parts DIR] [--only NAME_SUBSTRING] [--cup NAME] [--repeat N]
                                        [--catalogue] [--density G_PER_CM3]

Each part is read and sampled once; then the single cup, a 2 x 2 and a 2 x 4 frame of it are each
planned alone (the family's evaluation, clustering and exact re-test: ``plan_part`` without
resting poses), the best of ``--repeat`` runs in CPU seconds of this process (the machine is
shared; CPU time moves less than wall time). The frames' pitch is set by each part, so that they fit
on it: along each of the part's two largest extents, the larger of 1.5 cup diameters and 30 % of
the extent (a frame of catalogue size finds nothing on a part smaller than itself and costs next to
nothing there, which would flatter the ratio). A valve per cup and ``min_sealed`` 2, a 10 mm
stroke, and parts of 0.05 g/cm^3 (``--density``): no tool is refused outright by its force, so the
single cup and the frames are both planned through every sample. ``--catalogue`` times the
catalogue's own frames against their cups instead (Frame 2x2 S-50 against S-50, Frame 2x4 S-25
against S-25), what a default ``plan`` does.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from cadgrasp import PlanOptions, load_part, plan_part
from cadgrasp.part.sampling import sample_surface
from cadgrasp.tools import builtin_catalogue, parse_tool

ROOT = Path(__file__).resolve().parents[1]
LIGHT = 0.05
#: The catalogue's frames (tools/catalogue/suction_arrays.json) and the cups they carry.
CATALOGUE = (("Piab piGRIP S-50", "Frame 2x2 S-50"), ("Piab piGRIP S-25", "Frame 2x4 S-25"))


def frames(cup, part) -> list:
    """The 2 x 2 and 2 x 4 frames of ``cup`` sized to ``part``."""
    fields = {k: v for k, v in cup.model_dump().items() if k not in ("name", "type")}
    extent = np.sort(part.extent)[::-1]
    pitch = [max(1.5 * cup.diameter_mm, 0.3 * extent[0]), max(1.5 * cup.diameter_mm, 0.3 * extent[1])]
    out = []
    for rows, cols in ((2, 2), (2, 4)):
        spread = [max(1.2 * cup.diameter_mm, pitch[0] / 2), pitch[1]] if cols > 2 else pitch
        out.append(parse_tool({"name": f"{rows}x{cols}", "type": "suction_array", "cup": fields,
                               "layout": {"rows": rows, "cols": cols, "pitch_mm": spread}, "stroke_mm": 10,
                               "circuit": "valve_per_cup", "min_sealed": 2}))
    return out


def cpu_seconds(part, tool, samples, repeat: int) -> tuple[float, int]:
    """The least CPU time (s) of ``repeat`` plans of ``tool`` alone, and its grasps."""
    best, grasps = np.inf, 0
    for _ in range(repeat):
        part.samples_ahead = {samples.spacing: samples}
        t0 = time.process_time()
        result = plan_part(part, [tool], spacing=samples.spacing, options=PlanOptions(poses="none"))
        best = min(best, time.process_time() - t0)
        grasps = len(result.grasp_sets[0])
    return best, grasps


def measure(path: Path, cup, repeat: int, density: float, catalogue: bool) -> dict:
    """One part's row: samples, the cups' and the two frames' CPU seconds and grasps."""
    part = load_part(path, allow_assembly=True, density=density)
    samples = sample_surface(part)
    if catalogue:
        tools = {t.name: t for t in builtin_catalogue()}
        pairs = [(tools[c], tools[f]) for c, f in CATALOGUE]
    else:
        pairs = [(cup, f) for f in frames(cup, part)]
    row = {"samples": len(samples), "grasps": [], "cup": [], "frame": []}
    singles = {}
    for single, frame in pairs:
        if single.name not in singles:
            singles[single.name] = cpu_seconds(part, single, samples, repeat)
        seconds, found = cpu_seconds(part, frame, samples, repeat)
        row["cup"].append(singles[single.name][0])
        row["frame"].append(seconds)
        row["grasps"] += [singles[single.name][1], found]
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--parts", default=str(ROOT.parent / "shared" / "cad"))
    parser.add_argument("--only", default="")
    parser.add_argument("--cup", default="Piab piGRIP S-15", help="the catalogue cup the frames carry")
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--catalogue", action="store_true", help="the catalogue's frames against their cups")
    parser.add_argument("--density", type=float, default=LIGHT, help="g/cm^3")
    parser.add_argument("--one", help=argparse.SUPPRESS)  # measure one part in this process
    args = parser.parse_args()
    cup = next(t for t in builtin_catalogue() if t.name == args.cup)
    if args.one:
        print(json.dumps(measure(Path(args.one), cup, args.repeat, args.density, args.catalogue)))
        return
    files = sorted(p for p in Path(args.parts).iterdir() if p.suffix.lower() in (".stp", ".step"))
    what = ", ".join(f"{f} / {c}" for c, f in CATALOGUE) if args.catalogue else \
        f"{cup.name} (diameter {cup.diameter_mm:g} mm) and 2 x 2, 2 x 4 frames of it sized to each part"
    print(f"{what}; {args.density:g} g/cm^3; CPU s, best of {args.repeat}", flush=True)
    print(f"{'part':36s} {'samples':>7s} {'cup s':>7s} {'4 cups':>7s} {'cup s':>7s} {'8 cups':>7s} "
          f"{'x4':>5s} {'x8':>5s}  grasps (cup, frame)", flush=True)
    ratios = []
    for path in files:
        if args.only not in path.name:
            continue
        # Each part in a process of its own: a STEP file that crashes the reader ends only its row.
        done = subprocess.run([sys.executable, __file__, "--one", str(path), "--cup", args.cup, "--repeat",
                               str(args.repeat), "--density", str(args.density)]
                              + (["--catalogue"] if args.catalogue else []), capture_output=True, text=True)
        if done.returncode != 0:
            last = (done.stderr.strip().splitlines() or [f"exit {done.returncode}"])[-1]
            print(f"{path.name:36s} skipped: {last[:60]}", flush=True)
            continue
        row = json.loads(done.stdout.strip().splitlines()[-1])
        ratio = [f / max(c, 1e-3) for f, c in zip(row["frame"], row["cup"])]
        ratios.append(ratio)
        print(f"{path.name:36s} {row['samples']:7d} {row['cup'][0]:7.2f} {row['frame'][0]:7.2f} "
              f"{row['cup'][1]:7.2f} {row['frame'][1]:7.2f} {ratio[0]:5.2f} {ratio[1]:5.2f}  {row['grasps']}",
              flush=True)
    if ratios:
        median = np.median(np.array(ratios), axis=0)
        print(f"median over {len(ratios)} parts: 4 cups {median[0]:.2f}x the single cup (target <= 3), "
              f"8 cups {median[1]:.2f}x (target <= 5)")


if __name__ == "__main__":
    main()
