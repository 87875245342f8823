"""Shared fixtures: analytic parts written to STEP by cadgrasp's own builders, and the real parts."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from cadgrasp.cad import shapes

SHARED_CAD = Path(__file__).resolve().parents[1].parent / "shared" / "cad"


def run_cli(*args, timeout: float = 300) -> subprocess.CompletedProcess:
    """``python -m cadgrasp ARGS`` in a fresh process; exit code, stdout and stderr as text."""
    return subprocess.run([sys.executable, "-m", "cadgrasp", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(autouse=True, scope="session")
def private_cache(tmp_path_factory):
    """Simulation hulls (V-HACD) go to a temporary cache for the session, never the user's, and
    plans leave no warm processes behind (``tests/test_warm.py`` asks for them); child processes
    inherit both through the environment."""
    folder = tmp_path_factory.mktemp("cadgrasp-cache")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("CADGRASP_CACHE", os.fspath(folder))
        patch.setenv("CADGRASP_WARM_S", "0")
        yield folder


def real_parts() -> list[Path]:
    """Every STEP file of ../shared/cad (empty if the folder is absent)."""
    if not SHARED_CAD.is_dir():
        return []
    return sorted(p for p in SHARED_CAD.iterdir() if p.suffix.lower() in (".step", ".stp"))


@pytest.fixture
def write_part(tmp_path):
    """write_part(shape, name="part", unit="MM") -> path of a STEP file holding ``shape``."""

    def _write(shape, name: str = "part", unit: str = "MM") -> str:
        return shapes.write_step(shape, os.fspath(tmp_path / f"{name}.step"), unit)

    return _write
