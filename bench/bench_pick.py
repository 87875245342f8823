"""How fast ``cadgrasp pick`` chooses: one pick among 1,000 planned grasps in a bin with 10
neighbouring parts, after the scene and the grasp file are read; and how long a scene with a
100,000-triangle fixture takes to read (as STEP, and as the same mesh in an STL file).

    python bench/bench_pick.py [--runs 30] [--keep FOLDER]

Targets (issue 23): a pick at most 20 ms median on this machine once the scene is loaded; the
fixture scene loaded in at most 1 s. Times are wall clock and this process's CPU time (the machine
is shared: the CPU time is what the pick costs). Every input is built with cadgrasp's own builders
(``cad/shapes.py``) and planner: the example mounting plate planned without clustering, cut to its
1,000 best grasps (the best of every tool in turn), lying in resting pose 1 at several places and
turns in the bin.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PART = ROOT / "examples" / "mounting_plate.step"
N_GRASPS = 1000
IDENTITY = {"position": [0, 0, 0], "quaternion": [0, 0, 0, 1]}


def _clock(work):
    wall, cpu = time.perf_counter(), time.process_time()
    value = work()
    return value, time.perf_counter() - wall, time.process_time() - cpu


def planned_grasps(folder: Path) -> Path:
    """The example part planned without clustering, cut to ``N_GRASPS`` grasps (the best of each
    tool in turn), its poses' reachable lists cut to match."""
    full = folder / "plate_all_grasps.json"
    subprocess.run([sys.executable, "-m", "cadgrasp", "plan", str(PART), "--material", "aluminium", "--no-cluster",
                    "-o", str(full), "--quiet"], check=True)
    document = json.loads(full.read_text())
    sets = document["point_sets"]
    ranked = {k: sorted(e["points"], key=lambda p: e["points"][p]["rank"]) for k, e in sets.items()}
    keep, depth = {k: [] for k in sets}, 0
    while sum(map(len, keep.values())) < N_GRASPS and any(depth < len(v) for v in ranked.values()):
        for key, points in ranked.items():
            if depth < len(points) and sum(map(len, keep.values())) < N_GRASPS:
                keep[key].append(points[depth])
        depth += 1
    for key, entry in sets.items():
        entry["points"] = {p: entry["points"][p] for p in keep[key]}
        entry["n_points"] = len(keep[key])
    for pose in document.get("poses", []):
        pose["reachable"] = {k: [p for p in v if p in set(keep[k])] for k, v in pose["reachable"].items()}
    cut = folder / "plate_grasps.json"
    cut.write_text(json.dumps(document))
    return cut


def neighbours(folder: Path) -> list:
    """Ten parts lying around the bin's middle, clear of the plate however it turns there: boxes,
    rolls and brackets built with cad/shapes.py, on an ellipse that some of them come within 10 mm of the plate."""
    from cadgrasp.cad import shapes

    kinds = {"box": shapes.centred_box(60, 40, 30), "roll": shapes.cylinder(20, 30, (0, 0, -15)),
             "bracket": shapes.prism([(-30, -20), (30, -20), (30, -10), (-20, -10), (-20, 20), (-30, 20)], 30, -15)}
    files = {name: shapes.write_step(shape, str(folder / f"{name}.step")) for name, shape in kinds.items()}
    out = []
    for k in range(10):
        angle = 2 * math.pi * (k + 0.5) / 10
        name = list(kinds)[k % 3]
        half = math.radians(37 * k) / 2
        out.append({"name": f"{name} {k}", "file": os.path.basename(files[name]),
                    "pose": {"position": [235 * math.cos(angle), 165 * math.sin(angle), 25],
                             "quaternion": [0, 0, math.sin(half), math.cos(half)]}})
    return out


def bin_scene(folder: Path) -> Path:
    scene = {"base": {"position": [0, -700, 0], "quaternion": [0, 0, 0, 1]},
             "obstacles": [{"type": "bin", "inner_mm": [700, 500], "wall_mm": 10, "floor_mm": 10, "height_mm": 120,
                            "pose": IDENTITY}],
             "parts": neighbours(folder)}
    path = folder / "bin_scene.json"
    path.write_text(json.dumps(scene))
    return path


def fixture_scene(folder: Path, pins: tuple = (12, 9)) -> tuple[Path, Path, int]:
    """A 480 x 320 mm base plate with a grid of rounded pins, as STEP and as STL: (STEP scene,
    STL scene, triangles)."""
    import trimesh

    from cadgrasp.cad import shapes
    from cadgrasp.part.model import load_part

    nx, ny = pins
    plate = shapes.box(480, 320, 15, -240, -160, 0)
    parts = [plate]
    for i in range(nx):
        for j in range(ny):
            x, y = -230 + 460 * (i + 0.5) / nx, -150 + 300 * (j + 0.5) / ny
            parts += [shapes.cylinder(4, 20, (x, y, 15)), shapes.sphere(4, (x, y, 35))]
    step = shapes.write_step(shapes.fuse_all(parts), str(folder / "fixture.step"))
    mesh = load_part(step).mesh
    stl = folder / "fixture.stl"
    trimesh.Trimesh(mesh.vertices, mesh.faces).export(stl)
    paths = []
    for name in ("fixture.step", "fixture.stl"):
        scene = {"base": IDENTITY, "obstacles": [{"type": "mesh", "file": name, "pose": IDENTITY}]}
        path = folder / f"scene_{name.replace('.', '_')}.json"
        path.write_text(json.dumps(scene))
        paths.append(path)
    return paths[0], paths[1], len(mesh.faces)


def time_picks(grasp_file: Path, scene_file: Path, runs: int, max_tilt_deg: float = 60.0) -> dict:
    from cadgrasp.cell import api, picking

    scene, scene_wall, scene_cpu = _clock(lambda: api.load_scene(scene_file))
    grasps, grasps_wall, grasps_cpu = _clock(lambda: api.load_grasps(grasp_file, str(PART)))
    considered = sum(len(t.grasps) for t in grasps.tools)
    rng = np.random.default_rng(0)
    walls, cpus, picked = [], [], []
    for run in range(runs + 1):
        x, y = rng.uniform(-25, 25, 2)
        pose = api.part_pose_matrix("1", grasps, f"{x:.3f},{y:.3f},10,{rng.uniform(0, 360):.2f}")
        options = picking.PickOptions(max_tilt_deg=max_tilt_deg)
        answer, wall, cpu = _clock(lambda: picking.pick(grasps, scene, pose, options))
        if run:  # the first pick imports what the others reuse
            walls.append(wall)
            cpus.append(cpu)
            picked.append(len(answer.picks))
    return {"scene_wall": scene_wall, "scene_cpu": scene_cpu, "grasps_wall": grasps_wall, "grasps_cpu": grasps_cpu,
            "considered": considered, "pick_wall": float(np.median(walls)), "pick_cpu": float(np.median(cpus)),
            "pick_wall_p90": float(np.percentile(walls, 90)), "picks": int(np.median(picked)),
            "meshes": len(scene.meshes), "last": answer}


def time_fixture_load(scene_file: Path, repeats: int = 3):
    """(wall s, CPU s, the scene): the fastest of ``repeats`` reads (the first also imports)."""
    from cadgrasp.cell.scene import read_scene

    walls, cpus = [], []
    for _ in range(repeats):
        scene, wall, cpu = _clock(lambda: read_scene(scene_file))
        walls.append(wall)
        cpus.append(cpu)
    return min(walls), min(cpus), scene


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=30)
    parser.add_argument("--keep", help="folder to build the inputs in (kept); default: a temporary one")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(args.keep or scratch)
        folder.mkdir(parents=True, exist_ok=True)
        grasp_file, scene_file = planned_grasps(folder), bin_scene(folder)
        for tilt in (60.0, 90.0):
            result = time_picks(grasp_file, scene_file, args.runs, tilt)
            print(f"pick among {result['considered']} planned grasps, bin + {result['meshes']} neighbouring parts, "
                  f"--max-tilt {tilt:g} ({args.runs} part poses; median {result['picks']} picks each):")
            print(f"  scene read {result['scene_wall']:.2f} s wall ({result['scene_cpu']:.2f} s CPU); grasp file and "
                  f"part read {result['grasps_wall']:.2f} s wall ({result['grasps_cpu']:.2f} s CPU)")
            print(f"  pick median {result['pick_wall'] * 1e3:.1f} ms wall, {result['pick_cpu'] * 1e3:.1f} ms CPU "
                  f"(90th percentile {result['pick_wall_p90'] * 1e3:.1f} ms wall); target <= 20 ms")
            print(f"  last pick: {result['last'].summary()}")
        step_scene, stl_scene, triangles = fixture_scene(folder)
        for label, path in (("STL, as given", stl_scene), ("STEP, tessellated for an obstacle", step_scene)):
            wall, cpu, scene = time_fixture_load(path)
            mesh = scene.meshes[0]
            print(f"scene with a {triangles:,}-triangle fixture ({label}: {len(mesh.triangles):,} triangles, "
                  f"{len(mesh.tree.points):,} samples, cover {mesh.tree.cover_mm:.1f} mm): read in {wall:.2f} s wall "
                  f"({cpu:.2f} s CPU); target <= 1 s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
