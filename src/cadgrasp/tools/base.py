"""What every tool spec has. A family adds its own fields in its own module."""
from __future__ import annotations

from typing import ClassVar

from pydantic import BaseModel, ConfigDict, Field


class ToolSpec(BaseModel):
    """A tool in cadgrasp's native format. Field names carry their unit (``_mm``, ``_n``, ``_nm``, ``_kg``)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    family: ClassVar[str] = ""
    name: str = Field(min_length=1)
    type: str

    def thesis_specifications(self) -> dict:
        """The ``specifications`` block of the thesis's export, in the export's units."""
        raise NotImplementedError

    def footprint_radius_mm(self) -> float:
        """Radius of the circle that holds the tool's contact footprint (for reports and views)."""
        raise NotImplementedError
