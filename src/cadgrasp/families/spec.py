"""What every tool spec has. A family adds its own fields in its own module."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, SerializerFunctionWrapHandler, model_serializer

from cadgrasp.core.frames import matrices_from_quaternions

#: Free text a tool may carry that cadgrasp does not plan with: where its figures come from (the
#: thesis's tool files give ``source``, a link to the vendor's page), the vendor's part number, notes.
#: Kept in the grasp file's native ``tool`` block; left out there when not given.
FREE_TEXT_KEYS = ("source", "description", "notes", "part_number")

#: Length of a vacuum tool's body behind its contact (cup or pad, fitting, tube), mm, when not given.
DEFAULT_BODY_LENGTH_MM = 100.0
#: Friction coefficient of a vacuum lip (cup or foam) on the part when a tool file gives none: the
#: 0.5 the suction-cup makers' catalogues calculate shear with (dry, clean surfaces; oily ones less).
DEFAULT_LIP_FRICTION = 0.5
#: Sides of the polygon whose corners stand for a round prism in ``swept_points`` (it circumscribes
#: the circle, so the volume is never underestimated; 16 sides overshoot the radius by 2 %).
ROUND_OUTLINE_SIDES = 16


@dataclass(frozen=True)
class SweptPrism:
    """One convex piece of a tool's swept volume: a right prism along the tool's +Z axis (the
    approach, from the part toward the tool), in the grasp's tool frame.

    ``outline``: (n, 2) float, mm, shared by every grasp, or (K, n, 2), one per grasp: the corners of
    a convex polygon in tool x, y, counter-clockwise; None for a round prism of ``radius_mm`` about
    the tool axis. ``z_low``, ``z_high``: float or (K,) float, mm along tool +Z.
    """

    z_low: float | np.ndarray
    z_high: float | np.ndarray
    outline: np.ndarray | None = None
    radius_mm: float | None = None

    def corners(self) -> np.ndarray:
        """(2 n, 3) or (K, 2 n, 3) mm, tool frame: the prism's corners (a round prism's
        circumscribed ``ROUND_OUTLINE_SIDES``-gon)."""
        if self.outline is None:
            angles = 2.0 * np.pi * np.arange(ROUND_OUTLINE_SIDES) / ROUND_OUTLINE_SIDES
            radius = self.radius_mm / np.cos(np.pi / ROUND_OUTLINE_SIDES)
            outline = radius * np.column_stack([np.cos(angles), np.sin(angles)])
        else:
            outline = np.asarray(self.outline, dtype=float)
        low, high = np.asarray(self.z_low, dtype=float), np.asarray(self.z_high, dtype=float)
        if outline.ndim == 2 and low.ndim == 0 and high.ndim == 0:
            return prism_corners(outline, float(low), float(high))
        count = len(outline) if outline.ndim == 3 else max(low.size, high.size)
        outline = np.broadcast_to(outline, (count,) + outline.shape[-2:])
        heights = [np.broadcast_to(z, (count,))[:, None, None] for z in (low, high)]
        return np.concatenate([np.concatenate([outline, np.broadcast_to(z, outline.shape[:2] + (1,))], axis=2)
                               for z in heights], axis=1)


@dataclass(frozen=True)
class JointPosture:
    """What a gripper's joints are sent to at one posture (``trajectory_msgs/JointTrajectoryPoint``):
    the joints' names as the robot's description names them, their positions (rad or m, each
    joint's own unit), efforts (N; empty: not limited) and the time to reach it, s."""

    names: list[str]
    positions: list[float]
    effort: list[float] = field(default_factory=list)
    seconds: float = 0.0


class ToolSpec(BaseModel):
    """A tool in cadgrasp's native format. Field names carry their unit (``_mm``, ``_n``, ``_nm``, ``_kg``)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    family: ClassVar[str] = ""
    name: str = Field(min_length=1)
    type: str
    tcp_offset_mm: float | None = Field(default=None, ge=0, le=5000,
                                        description="flange to TCP along the tool axis, mm; given, the "
                                                    "grasp file also carries flange poses")
    source: str | None = Field(default=None, description="where the figures come from (a link to the "
                                                         "vendor's page, as the thesis's files give); kept")
    description: str | None = Field(default=None, description="free text, kept, not planned with")
    notes: str | None = Field(default=None, description="free text, kept, not planned with")
    part_number: str | None = Field(default=None, description="the vendor's part number; kept")

    @model_serializer(mode="wrap")
    def _without_absent_text(self, handler: SerializerFunctionWrapHandler) -> dict:
        """The native block names free text only when the tool gives it, so a tool without any
        writes the same block as before these keys existed."""
        return {k: v for k, v in handler(self).items() if v is not None or k not in FREE_TEXT_KEYS}

    def listing(self) -> dict:
        """{field: value}: the parameters ``cadgrasp tools`` lists for this tool in its row (not its
        name, type or free text; ``--json`` gives everything)."""
        return {k: v for k, v in self.model_dump(exclude_none=True).items()
                if k not in ("name", "type", *FREE_TEXT_KEYS)}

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

    def joint_posture(self, opening_mm: float, grasp: bool) -> JointPosture | None:
        """The finger joints at jaw opening ``opening_mm`` (the pre-grasp opening, or with
        ``grasp`` the jaw width the grasp closes on); None for a tool without jaws."""
        return None

    def max_contact_force_n(self) -> float:
        """The force the tool presses on the part while grasping, N; 0 = not limited by cadgrasp
        (MoveIt's ``max_contact_force`` reads <= 0 as disabled)."""
        return 0.0

    def swept_prisms(self, grasps) -> list[SweptPrism]:
        """The tool's swept volume at each grasp of ``grasps`` (a GraspSet of this tool) as convex
        prisms along the tool axis, tool frame: everything of the tool that moves onto the part along
        the approach, at the grasp (the cell's collision tests sweep them along the approach)."""
        raise NotImplementedError

    def swept_points(self, grasps) -> np.ndarray:
        """(K, m, 3) float, mm, part frame: for each grasp of ``grasps`` (a GraspSet of this tool),
        points whose convex hulls hold everything of the tool that moves onto the part along the
        approach (the lowest of them is the tool's lowest point in any orientation): the corners of
        ``swept_prisms``, unless a family gives its own."""
        return np.concatenate([in_part_frame(grasps, prism.corners()) for prism in self.swept_prisms(grasps)],
                              axis=1)

    def contact_points(self, grasps) -> np.ndarray:
        """(K, c, 3) float, mm, part frame: where the tool touches the part (default: the position)."""
        return np.asarray(grasps.positions, dtype=float)[:, None, :]


def in_part_frame(grasps, local: np.ndarray) -> np.ndarray:
    """Tool-frame points ``local`` ((m, 3) shared or (K, m, 3) per grasp, mm) -> (K, m, 3) part frame."""
    rotations = matrices_from_quaternions(grasps.quaternions)                 # (K, 3, 3)
    local = np.broadcast_to(local, (len(rotations),) + np.shape(local)[-2:])
    return np.einsum("kij,kmj->kmi", rotations, local) + np.asarray(grasps.positions)[:, None, :]


def prism_corners(outline_xy: np.ndarray, z_low: float, z_high: float) -> np.ndarray:
    """(2 n, 3) corners of a prism along tool +Z over the outline (n, 2), mm."""
    outline_xy = np.asarray(outline_xy, dtype=float)
    n = len(outline_xy)
    return np.vstack([np.column_stack([outline_xy, np.full(n, z_low)]),
                      np.column_stack([outline_xy, np.full(n, z_high)])])
