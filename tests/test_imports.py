"""Commands import only what they use: the CLI's start-up pays for no geometry or plotting library."""
from __future__ import annotations

import subprocess
import sys

HEAVY = ("trimesh", "OCP", "scipy", "matplotlib", "pybullet", "sklearn", "rosbags")


def _loaded_after(code: str) -> set[str]:
    probe = f"{code}\nimport sys\nprint(' '.join(sorted({{m.split('.')[0] for m in sys.modules}})))"
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    return set(run.stdout.split())


def test_building_the_cli_and_the_package_import_no_heavy_library():
    loaded = _loaded_after("import cadgrasp, cadgrasp.cli\ncadgrasp.cli.build_parser()")
    assert not loaded & set(HEAVY), sorted(loaded & set(HEAVY))


def test_the_public_api_is_imported_on_first_use():
    loaded = _loaded_after("import cadgrasp\nassert cadgrasp.plan.__module__ == 'cadgrasp.pipeline'")
    assert "trimesh" in loaded and "matplotlib" not in loaded and "pybullet" not in loaded
