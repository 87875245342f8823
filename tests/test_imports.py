"""Commands import only what they use: the CLI's start-up pays for no geometry or plotting library."""
from __future__ import annotations

import subprocess
import sys

HEAVY = ("trimesh", "OCP", "scipy", "matplotlib", "pybullet", "sklearn", "rosbags")


def _run(code: str, env: dict | None = None) -> str:
    """What ``python -c code`` prints (stripped)."""
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert run.returncode == 0, run.stderr
    return run.stdout.strip()


def _loaded_after(code: str) -> set[str]:
    return set(_run(f"{code}\nimport sys\nprint(' '.join(sorted({{m.split('.')[0] for m in sys.modules}})))").split())


def test_building_the_cli_and_the_package_import_no_heavy_library():
    loaded = _loaded_after("import cadgrasp, cadgrasp.cli.main\ncadgrasp.cli.main.build_parser()")
    assert not loaded & set(HEAVY), sorted(loaded & set(HEAVY))


def test_the_public_api_is_imported_on_first_use():
    loaded = _loaded_after("import cadgrasp\nassert cadgrasp.plan.__module__ == 'cadgrasp.planning.pipeline'")
    assert "scipy" in loaded and "matplotlib" not in loaded and "pybullet" not in loaded


def test_plan_reaches_its_child_with_the_part_unread_so_the_reader_can_start():
    """What ``cadgrasp plan`` runs before its isolated child (parsing, the part's arguments) loads
    no heavy library, not even NumPy, and starts no thread: the child then starts its reader
    (cli/read_ahead.py) at once and makes the plan options while the reader imports OpenCASCADE."""
    loaded = _loaded_after(
        "from cadgrasp.cli import main as cli\nfrom cadgrasp.cli.common import part_kwargs\n"
        "args = cli.build_parser().parse_args(['plan', 'part.step', '--density', '2.7'])\n"
        "part_kwargs(args)\nfrom cadgrasp.cli import read_ahead\n"
        "import sys, os\nassert read_ahead.pays() or len(os.sched_getaffinity(0)) < 2, sorted(sys.modules)")
    assert not loaded & {*HEAVY, "numpy", "pydantic"}, sorted(loaded & {*HEAVY, "numpy", "pydantic"})


def test_the_command_runs_numpy_without_a_blas_thread_pool_unless_the_caller_asks():
    """Idle OpenBLAS threads spin and take the reader's core; the command keeps one thread."""
    import os

    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    probe = "import cadgrasp.cli.main, os\nprint(os.environ.get('OPENBLAS_NUM_THREADS'))"
    assert _run(probe, env) == "1"
    assert _run(probe, {**env, "OPENBLAS_NUM_THREADS": "2"}) == "2"


def test_opencascade_loads_with_the_collector_off_and_its_objects_frozen():
    """OpenCASCADE's bindings are frozen out of the cyclic collector, which is on again after."""
    probe = ("import gc\nbefore = gc.get_freeze_count()\nimport cadgrasp.cad\n"
             "print(gc.isenabled(), gc.get_freeze_count() - before > 100000)")
    assert _run(probe) == "True True"
