"""``cadgrasp plan`` reading the part in a second process (cli/read_ahead.py): the same part,
samples and grasp file as reading it here, the reader's errors and crashes raised as the file's,
and no reader outliving its plan."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
EXAMPLE = TESTS.parent / "examples" / "mounting_plate.step"
CRASHES = sorted((TESTS / "data" / "crash_corpus").glob("*.step"))[0]
HANGS = TESTS / "data" / "reader_hang" / "mounting_plate_numbers_11000.step"

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux") or len(os.sched_getaffinity(0)) < 2,
                                reason="reading ahead runs on Linux with two cores")


def fresh(script: str) -> dict:
    """Run ``script`` in a new interpreter (a reader starts only in a process that has not read
    anything yet) and return the JSON it prints last."""
    result = subprocess.run([sys.executable, "-c", textwrap.dedent(script)], capture_output=True, text=True,
                            timeout=600, env={**os.environ, "PYTHONPATH": str(TESTS.parent / "src"),
                                              "OPENBLAS_NUM_THREADS": "1"})
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout.strip().splitlines()[-1])


def test_the_part_and_samples_read_ahead_equal_those_read_here():
    verdict = fresh(f"""
        import json, numpy as np
        from cadgrasp.cli import read_ahead
        ahead = read_ahead.start({str(EXAMPLE)!r}, None, density=2.7)
        from cadgrasp.part.model import load_part
        from cadgrasp.part.sampling import checked_spacing, sample_surface
        part = ahead.part()
        spacing = checked_spacing(part, None)
        a = ahead.samples(spacing)
        here = load_part({str(EXAMPLE)!r}, density=2.7)
        b = sample_surface(here)
        same_mesh = (np.array_equal(part.mesh.vertices, here.mesh.vertices)
                     and np.array_equal(part.mesh.faces, here.mesh.faces)
                     and np.array_equal(part.triangle_face, here.triangle_face))
        same_mass = (part.mass == here.mass and np.array_equal(part.inertia, here.inertia)
                     and np.array_equal(part.centre_of_mass, here.centre_of_mass))
        same_samples = all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("points", "normals", "face", "planar"))
        print(json.dumps(dict(brep=part.brep is None, same_mesh=same_mesh, same_mass=same_mass,
                              same_samples=same_samples, n=len(a), spacing=[a.spacing, b.spacing],
                              warnings=[part.warnings, here.warnings])))
    """)
    assert verdict["brep"] and verdict["same_mesh"] and verdict["same_mass"] and verdict["same_samples"], verdict
    assert verdict["n"] > 100 and verdict["spacing"][0] == verdict["spacing"][1]
    assert verdict["warnings"][0] == verdict["warnings"][1]


def test_the_grasp_file_planned_with_a_reader_is_the_one_planned_without():
    """The plan command's child with its reader (and families planned beside) against the
    pipeline alone, in one process each."""
    script = f"""
        import json
        from cadgrasp.cli import read_ahead
        from cadgrasp.cli.plan import plan_and_summarise
        from cadgrasp.families.planning import PlanOptions
        WITH_READER = %s
        if not WITH_READER:
            read_ahead.start = lambda *args, **kwargs: None
        document, summary = plan_and_summarise({str(EXAMPLE)!r}, None, "g.json", None, PlanOptions(),
                                               dict(density=2.7), True)
        document.pop("export_time"); document["meta"]["run"].pop("timings_s")
        print(json.dumps(dict(document=document, summary=summary.splitlines()[:-2])))
    """
    with_reader, without = fresh(script % "True"), fresh(script % "False")
    assert with_reader == without
    assert sum(s["n_points"] for s in with_reader["document"]["point_sets"].values()) > 0


def test_a_reader_crash_is_the_files_fault_and_a_refusal_comes_back_as_it_was():
    verdict = fresh(f"""
        import json, sys
        from cadgrasp.cli import read_ahead
        from cadgrasp.core.errors import InputError
        out = {{}}
        for name, path in (("crash", {str(CRASHES)!r}), ("missing", "/nonexistent/part.step")):
            ahead = read_ahead.start(path, None)
            try:
                ahead.part()
                out[name] = "loaded"
            except InputError as error:
                out[name] = str(error)
        print(json.dumps(out))
    """)
    assert verdict["crash"] == f"{CRASHES}: is a corrupt STEP file (the reader crashed on it)"
    assert verdict["missing"].startswith("/nonexistent/part.step: ") and "Traceback" not in verdict["missing"]


def test_no_reader_outlives_a_plan_stopped_by_its_time_limit(tmp_path):
    result = subprocess.run([sys.executable, "-m", "cadgrasp", "plan", str(HANGS), "-o", str(tmp_path / "g.json"),
                             "--time-limit", "8"], capture_output=True, text=True, timeout=600,
                            env={**os.environ, "PYTHONPATH": str(TESTS.parent / "src")})
    assert result.returncode == 2 and "took longer than --time-limit 8 s" in result.stderr

    def readers():
        found = []
        for pid in filter(str.isdigit, os.listdir("/proc")):
            try:
                cmdline = Path("/proc", pid, "cmdline").read_bytes().decode(errors="replace")
            except (FileNotFoundError, PermissionError, ProcessLookupError):
                continue
            if str(HANGS) in cmdline:
                found.append(pid)
        return found

    deadline = time.monotonic() + 10  # the kernel delivers the reader's death signal as its parent goes
    while readers() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert readers() == []
    assert os.listdir(tmp_path) == []


def test_it_does_not_start_where_opencascade_is_imported_or_threads_run():
    verdict = fresh("""
        import json, threading
        from cadgrasp.cli import read_ahead
        fresh = read_ahead.pays()
        stop = threading.Event()
        thread = threading.Thread(target=stop.wait); thread.start()
        threads = read_ahead.pays()
        stop.set(); thread.join()
        import OCP
        print(json.dumps(dict(fresh=fresh, threads=threads, ocp=read_ahead.pays(),
                              started=read_ahead.start("x.step", None) is not None)))
    """)
    assert verdict == {"fresh": True, "threads": False, "ocp": False, "started": False}


def test_the_part_arrives_before_its_samples_and_a_crash_while_sampling_is_the_files(tmp_path):
    """The reader sends the tessellated part first: ``part()`` returns while the reader is still
    held in its sampling (here until a file appears); a reader that dies while sampling makes
    ``samples`` raise the file's crash."""
    gate = tmp_path / "go"
    verdict = fresh(f"""
        import json, os, signal, sys, time
        from pathlib import Path
        from cadgrasp.cli import read_ahead
        from cadgrasp.part import sampling
        from cadgrasp.core.errors import InputError
        MAIN = os.getpid()
        real = sampling.face_samples
        def held(*args, **kwargs):
            if os.getpid() != MAIN:
                while not Path({str(gate)!r}).exists():
                    time.sleep(0.01)
                if Path({str(gate)!r}).read_text() == "crash":
                    os.kill(os.getpid(), signal.SIGKILL)
            return real(*args, **kwargs)
        sampling.face_samples = held  # in the reader's processes only
        out = {{}}
        for mode in ("go", "crash"):
            Path({str(gate)!r}).unlink(missing_ok=True)
            sys.modules.pop("OCP", None); sys.modules.pop("trimesh", None)  # a second reader, for the test
            ahead = read_ahead.start({str(EXAMPLE)!r}, None, density=2.7)
            part = ahead.part()  # the reader is still held
            out[mode + "_faces"] = int(part.triangle_face.max()) + 1
            Path({str(gate)!r} + ".new").write_text(mode)
            os.replace({str(gate)!r} + ".new", {str(gate)!r})  # whole, or not yet there
            try:
                out[mode] = len(ahead.samples(sampling.checked_spacing(part, None)))
            except InputError as error:
                out[mode] = str(error)
        print(json.dumps(out))
    """)
    assert verdict["go_faces"] == verdict["crash_faces"] > 10
    assert verdict["go"] > 100
    assert verdict["crash"] == f"{EXAMPLE}: is a corrupt STEP file (the reader crashed on it)"


def test_the_part_is_weighed_beside_its_tessellation_and_a_crash_there_is_the_files():
    """The reader's second process weighs the part while the reader tessellates it (the reader
    itself never weighs it); a second process that dies while weighing makes ``part`` raise the
    file's crash."""
    verdict = fresh(f"""
        import json, os, signal, sys
        from cadgrasp.cad.handle import BRepHandle
        from cadgrasp.cli import read_ahead
        from cadgrasp.core.errors import InputError
        MAIN = os.getpid()
        real = BRepHandle.mass_properties
        weighers = []
        def weigh(self):
            weighers.append(os.getppid())
            if CRASH:
                os.kill(os.getpid(), signal.SIGKILL)
            props = real(self)
            props.volume = float(os.getppid() != MAIN)  # 1 where the reader's second process weighed it
            return props
        BRepHandle.mass_properties = weigh
        out = {{}}
        for CRASH in (False, True):
            sys.modules.pop("OCP", None); sys.modules.pop("trimesh", None)  # a second reader, for the test
            ahead = read_ahead.start({str(EXAMPLE)!r}, None, density=2.7)
            try:
                out[str(CRASH)] = ahead.part().volume
            except InputError as error:
                out[str(CRASH)] = str(error)
            ahead.stop()
        print(json.dumps(dict(out, weighers=weighers)))
    """)
    assert verdict["False"] == 1.0
    assert verdict["True"] == f"{EXAMPLE}: is a corrupt STEP file (the reader crashed on it)"
    assert verdict["weighers"] == []  # this process weighed nothing itself
