"""Reading the part in a second process (read_ahead): same part and samples as reading it here, the
reader's errors and crashes raised where load_part raises them, and no reader outliving its planner."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
EXAMPLE = TESTS.parent / "examples" / "mounting_plate.step"
CRASHES = sorted((TESTS / "data" / "crash_corpus").glob("*.step"))[0]
HANGS = TESTS / "data" / "reader_hang" / "mounting_plate_numbers_11000.step"

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux") or len(os.sched_getaffinity(0)) < 2,
                                reason="reading ahead runs on Linux with two cores")


def fresh(script: str) -> dict:
    """Run ``script`` in a new interpreter (read_ahead starts only in a process that has not read
    anything yet) and return the JSON it prints last."""
    result = subprocess.run([sys.executable, "-c", textwrap.dedent(script)], capture_output=True, text=True,
                            timeout=600, env={**os.environ, "PYTHONPATH": str(TESTS.parent / "src")})
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout.strip().splitlines()[-1])


def test_the_part_and_samples_read_ahead_equal_those_read_here():
    verdict = fresh(f"""
        import json, numpy as np
        from cadgrasp.runtime import read_ahead
        started = read_ahead.start({str(EXAMPLE)!r}, None, density=2.7)
        from cadgrasp.part.model import load_part
        from cadgrasp.part.sampling import sample_surface
        ahead = load_part({str(EXAMPLE)!r}, density=2.7)
        had_samples = bool(ahead.samples_ahead)
        a = sample_surface(ahead)
        here = load_part({str(EXAMPLE)!r}, density=2.7)
        b = sample_surface(here)
        same_mesh = (np.array_equal(ahead.mesh.vertices, here.mesh.vertices)
                     and np.array_equal(ahead.mesh.faces, here.mesh.faces)
                     and np.array_equal(ahead.triangle_face, here.triangle_face))
        same_mass = (ahead.mass == here.mass and np.array_equal(ahead.inertia, here.inertia)
                     and np.array_equal(ahead.centre_of_mass, here.centre_of_mass))
        same_samples = all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("points", "normals", "face", "planar"))
        print(json.dumps(dict(started=started, had_samples=had_samples, ahead_brep=ahead.brep is None,
                              same_mesh=same_mesh, same_mass=same_mass, same_samples=same_samples,
                              n=len(a), spacing=[a.spacing, b.spacing], warnings=[ahead.warnings, here.warnings])))
    """)
    assert verdict["started"] and verdict["had_samples"] and verdict["ahead_brep"]
    assert verdict["same_mesh"] and verdict["same_mass"] and verdict["same_samples"], verdict
    assert verdict["n"] > 100 and verdict["spacing"][0] == verdict["spacing"][1]
    assert verdict["warnings"][0] == verdict["warnings"][1]


def test_a_reader_of_other_arguments_is_stopped_and_not_used():
    verdict = fresh(f"""
        import json, os
        from cadgrasp.runtime import read_ahead
        read_ahead.start({str(EXAMPLE)!r}, None, density=2.7)
        pid = read_ahead._pending[1].pid
        from cadgrasp.part.model import load_part
        part = load_part({str(EXAMPLE)!r}, density=7.85)
        try:
            os.kill(pid, 0)
            alive = True
        except ProcessLookupError:
            alive = False
        print(json.dumps(dict(density=part.density, reader_alive=alive, samples=bool(part.samples_ahead))))
    """)
    assert verdict == {"density": 7.85, "reader_alive": False, "samples": False}


def test_a_reader_crash_is_the_files_fault_and_a_refusal_comes_back_as_it_was():
    verdict = fresh(f"""
        import json
        from cadgrasp.runtime import read_ahead
        from cadgrasp.core.errors import InputError
        out = {{}}
        for name, path in (("crash", {str(CRASHES)!r}), ("missing", "/nonexistent/part.step")):
            read_ahead.start(path, None)
            from cadgrasp.part.model import load_part
            try:
                load_part(path)
                out[name] = "loaded"
            except InputError as error:
                out[name] = str(error)
            # read_ahead starts only before any native work; allow a second one for the test
            read_ahead.isolate._worked_in_process = False
            import sys; sys.modules.pop("OCP", None)
        print(json.dumps(out))
    """)
    assert verdict["crash"] == f"{CRASHES}: is a corrupt STEP file (the reader crashed on it)"
    assert verdict["missing"].startswith("/nonexistent/part.step: ") and "Traceback" not in verdict["missing"]


def test_no_reader_outlives_a_plan_stopped_by_its_time_limit(tmp_path):
    result = subprocess.run([sys.executable, "-m", "cadgrasp", "plan", str(HANGS), "-o", str(tmp_path / "g.json"),
                             "--time-limit", "8"], capture_output=True, text=True, timeout=600,
                            env={**os.environ, "PYTHONPATH": str(TESTS.parent / "src")})
    assert result.returncode == 2 and "took longer than --time-limit 8 s" in result.stderr
    import time

    time.sleep(0.5)  # the kernel delivers the reader's death signal as its parent goes
    readers = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            cmdline = Path("/proc", pid, "cmdline").read_bytes().decode(errors="replace")
        except (FileNotFoundError, PermissionError, ProcessLookupError):
            continue
        if str(HANGS) in cmdline:
            readers.append(pid)
    assert readers == []
    assert os.listdir(tmp_path) == []


def test_it_does_not_start_in_a_warm_process():
    verdict = fresh("""
        import json
        import OCP
        from cadgrasp.runtime import read_ahead
        print(json.dumps(dict(pays=read_ahead.pays(), started=read_ahead.start("x.step", None))))
    """)
    assert verdict == {"pays": False, "started": False}


def test_plan_of_one_part_starts_the_reader_before_parsing_and_nothing_else_does():
    from cadgrasp.cli.main import plans_one_part

    assert plans_one_part(["plan", "part.step"]) and plans_one_part(["--debug", "plan", "part.step", "-o", "g.json"])
    for argv in (["plan", "part.step", "--per-solid"], ["plan", "-h"], ["plan", "--help"], ["tools"],
                 ["simulate", "part.step"], ["batch", "plan"], []):
        assert not plans_one_part(argv), argv


def test_an_early_reader_serves_a_child_forked_after_it_and_ends_with_its_parent():
    """``start_early`` in one process, ``start`` + ``load_part`` in a child forked from it (as the
    CLI's plan child is): the same part and samples as reading in-process; ``stop_early`` then
    leaves no reader, and an early reader nobody asks is ended the same way."""
    verdict = fresh(f"""
        import json, os, pickle
        from cadgrasp.runtime import read_ahead
        assert read_ahead.start_early()
        early_pid = read_ahead._early[0].pid
        read_end, write_end = os.pipe()
        child = os.fork()
        if child == 0:
            os.close(read_end)
            started = read_ahead.start({str(EXAMPLE)!r}, None, density=2.7)
            from cadgrasp.part.model import load_part
            from cadgrasp.part.sampling import sample_surface
            ahead = load_part({str(EXAMPLE)!r}, density=2.7)
            had = bool(ahead.samples_ahead)
            samples = sample_surface(ahead)
            os.write(write_end, pickle.dumps((started, had, ahead.mesh.vertices, samples.points)))
            os._exit(0)
        os.close(write_end)
        data = b""
        while chunk := os.read(read_end, 1 << 20):
            data += chunk
        os.waitpid(child, 0)
        started, had, vertices, points = pickle.loads(data)
        read_ahead.stop_early()
        gone = not os.path.exists(f"/proc/{{early_pid}}")
        import numpy as np
        from cadgrasp.part.model import load_part
        from cadgrasp.part.sampling import sample_surface
        here = load_part({str(EXAMPLE)!r}, density=2.7)
        same = np.array_equal(vertices, here.mesh.vertices) and np.array_equal(points, sample_surface(here).points)
        print(json.dumps(dict(started=started, had=had, same=bool(same), gone=gone)))
    """)
    assert verdict == {"started": True, "had": True, "same": True, "gone": True}


def test_an_early_reader_nobody_asks_is_ended_by_stop_early():
    verdict = fresh("""
        import json, os, time
        from cadgrasp.runtime import read_ahead
        started = read_ahead.start_early()
        pid = read_ahead._early[0].pid
        time.sleep(0.2)
        alive = os.path.exists(f"/proc/{pid}")
        read_ahead.stop_early()
        print(json.dumps(dict(started=started, alive=alive, gone=not os.path.exists(f"/proc/{pid}"),
                              again=read_ahead._early is None)))
    """)
    assert verdict == {"started": True, "alive": True, "gone": True, "again": True}


def test_a_reader_the_early_one_cannot_read_crashes_into_the_same_one_line_error():
    """The plan child is the early reader's sibling and cannot see its exit status: a reader that
    ends without a word is still the file's crash."""
    verdict = fresh(f"""
        import json, os
        from cadgrasp.runtime import read_ahead
        from cadgrasp.core.errors import InputError
        read_ahead.start_early()
        read_end, write_end = os.pipe()
        child = os.fork()
        if child == 0:
            os.close(read_end)
            read_ahead.start({str(CRASHES)!r}, None)
            from cadgrasp.part.model import load_part
            try:
                load_part({str(CRASHES)!r})
                message = "loaded"
            except InputError as error:
                message = str(error)
            os.write(write_end, message.encode())
            os._exit(0)
        os.close(write_end)
        message = os.read(read_end, 4096).decode()
        os.waitpid(child, 0)
        read_ahead.stop_early()
        print(json.dumps(dict(message=message)))
    """)
    assert verdict["message"] == f"{CRASHES}: is a corrupt STEP file (the reader crashed on it)"


def test_the_part_arrives_before_its_samples_and_a_crash_while_sampling_is_the_files(tmp_path):
    """The reader sends the tessellated part first: load_part returns while the reader is still
    held in its sampling (here until a file appears); a reader that dies while sampling makes
    sample_surface raise the file's crash."""
    gate = tmp_path / "go"
    verdict = fresh(f"""
        import json, os, signal, time
        from pathlib import Path
        from cadgrasp.runtime import read_ahead; from cadgrasp.part import sampling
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
        from cadgrasp.part.model import load_part
        out = {{}}
        for mode in ("go", "crash"):
            Path({str(gate)!r}).unlink(missing_ok=True)
            read_ahead.isolate._worked_in_process = False
            import sys; sys.modules.pop("OCP", None); sys.modules.pop("trimesh", None)
            assert read_ahead.start({str(EXAMPLE)!r}, None, density=2.7)
            part = load_part({str(EXAMPLE)!r}, density=2.7)  # the reader is still held
            out[mode + "_faces"] = int(part.triangle_face.max()) + 1
            Path({str(gate)!r} + ".new").write_text(mode)
            os.replace({str(gate)!r} + ".new", {str(gate)!r})  # whole, or not yet there
            try:
                out[mode] = len(sampling.sample_surface(part))
            except InputError as error:
                out[mode] = str(error)
        print(json.dumps(out))
    """)
    assert verdict["go_faces"] == verdict["crash_faces"] > 10
    assert verdict["go"] > 100
    assert verdict["crash"] == f"{EXAMPLE}: is a corrupt STEP file (the reader crashed on it)"
