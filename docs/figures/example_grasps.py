"""Draw docs/figures/example_grasps.png: the README's example part with grasps of one tool per family.

    python docs/figures/example_grasps.py

Runs the README's first command (``cadgrasp plan examples/mounting_plate.step --material aluminium``,
the built-in catalogue) into a temporary folder, then ``cadgrasp render`` with the best five grasps
of four catalogue tools, so the picture is what a user gets from the same commands.
"""
from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
PART = ROOT / "examples" / "mounting_plate.step"
OUT = HERE / "example_grasps.png"
TOOLS = ["Kenos KCS Foam-110", "Piab piGRIP S-50", "Robotiq 2F-85 style", "Robotiq 2F-140 style"]


def _cadgrasp(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "cadgrasp", *args], check=True, cwd=ROOT)


def main() -> int:
    with tempfile.TemporaryDirectory() as folder:
        grasps = str(Path(folder) / "grasps.json")
        _cadgrasp("plan", str(PART), "--material", "aluminium", "-o", grasps, "--quiet")
        tool_args = [arg for name in TOOLS for arg in ("--tool", name)]
        _cadgrasp("render", str(PART), grasps, "--material", "aluminium", *tool_args,
                  "--top", "5", "--size", "1500x900", "-o", str(OUT))
    return 0


if __name__ == "__main__":
    sys.exit(main())
