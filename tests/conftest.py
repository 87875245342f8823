"""Shared fixtures: analytic parts written to STEP by cadgrasp's own builders, and the real parts."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

from cadgrasp.cad import shapes

SHARED_CAD = Path(__file__).resolve().parents[1].parent / "shared" / "cad"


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
