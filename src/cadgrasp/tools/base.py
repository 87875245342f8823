"""What every tool spec has. A family adds its own fields in its own module."""
from __future__ import annotations

from typing import ClassVar

import numpy as np

from pydantic import BaseModel, ConfigDict, Field


class ToolSpec(BaseModel):
    """A tool in cadgrasp's native format. Field names carry their unit (``_mm``, ``_n``, ``_nm``, ``_kg``)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    family: ClassVar[str] = ""
    name: str = Field(min_length=1)
    type: str
    tcp_offset_mm: float | None = Field(default=None, ge=0, le=5000,
                                        description="flange to TCP along the tool axis, mm; given, the "
                                                    "grasp file also carries flange poses")

    def thesis_specifications(self) -> dict:
        """The ``specifications`` block of the thesis's export, in the export's units."""
        raise NotImplementedError

    def footprint_radius_mm(self) -> float:
        """Radius of the circle that holds the tool's contact footprint (for reports and views)."""
        raise NotImplementedError

    def tcp_press_mm(self) -> float:
        """How far the TCP target lies below the contact point, mm: a tool that must be pressed onto
        the part to hold (a foam pad, a cup lip) goes that far in; a rigid tool stops at the surface."""
        return 0.0

    def openings_mm(self, jaw_width_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """``(pre_grasp, grasp)`` openings, mm, (n,) each, for (n,) jaw widths; None for a tool
        without jaws."""
        return None

    def max_contact_force_n(self) -> float:
        """The force the tool presses on the part while grasping, N; 0 = not limited by cadgrasp
        (MoveIt's ``max_contact_force`` reads <= 0 as disabled)."""
        return 0.0
