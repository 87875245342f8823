"""Multi-cup vacuum gripper spec: suction cups on one rigid frame.

Tool frame (what the grasp file's pose means): origin at the frame's centre on the plane of the cup
lips, +Z the approach (every cup faces along it, pointing from the part toward the tool), +X along
the layout's rows. A grid layout is centred on the origin: ``cols`` cups per row at ``pitch_mm[0]``
along +X, ``rows`` rows at ``pitch_mm[1]`` along +Y; cup k is row ``k // cols``, column ``k % cols``,
both counted from the most negative coordinate. ``positions_mm`` gives the cup centres instead, in
that order.

Each cup is a suction cup (the suction family's own spec, ``cup`` for all or ``cups`` one per
position). ``stroke_mm`` is how far each cup's plunger (level compensator) lets it move back along
the axis, so cups reach surfaces at heights up to that apart (0 = every lip in one plane). Each cup
reaches back ``body_length_mm`` of its own spec behind its lip to the frame's underside (the frame
must clear the part by that), and the tool's ``body_length_mm`` reaches from the lips to the back of
the frame and everything behind it (the swept volume for reachability).

``circuit``: ``valve_per_cup`` shuts a cup off that does not seal and holds with the rest (at least
``min_sealed`` of them); ``shared`` needs every cup to seal.
"""
from __future__ import annotations

import math
from itertools import combinations
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from cadgrasp.core.physics import NM_TO_GMM
from cadgrasp.families.spec import DEFAULT_BODY_LENGTH_MM, SweptPrism, ToolSpec
from cadgrasp.families.suction.spec import SuctionCup
from cadgrasp.families.template import MissingField, body_length, need

VALVE_PER_CUP, SHARED = "valve_per_cup", "shared"
#: Cups of a layout closer than this (mm) to where the layout turned by a symmetry angle puts a cup
#: of the same spec are the same cup: the array looks the same after that turn.
_SYMMETRY_TOL_MM = 1e-6


class Layout(BaseModel):
    """Where the cups sit on the frame, tool x-y plane, mm: a grid or explicit positions."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    rows: int | None = Field(default=None, ge=1, le=64, description="rows of cups, stacked along tool +Y")
    cols: int | None = Field(default=None, ge=1, le=64, description="cups per row, along tool +X")
    pitch_mm: tuple[float, float] | None = Field(default=None, description="[x, y] centre distances, mm")
    positions_mm: list[tuple[float, float]] | None = Field(default=None, min_length=1, max_length=256,
                                                           description="explicit cup centres [x, y], mm")

    @model_validator(mode="after")
    def _grid_or_positions(self):
        grid = (self.rows, self.cols, self.pitch_mm)
        if self.positions_mm is not None:
            if any(v is not None for v in grid):
                raise ValueError("give either rows, cols and pitch_mm or positions_mm, not both")
            if not np.isfinite(np.asarray(self.positions_mm, dtype=float)).all():
                raise ValueError("positions_mm must be finite numbers")
            return self
        if any(v is None for v in grid):
            raise ValueError("a grid needs rows, cols and pitch_mm (or give positions_mm)")
        if not all(math.isfinite(p) and 0 <= p <= 5000 for p in self.pitch_mm):
            raise ValueError("pitch_mm must be two numbers in 0..5000 mm")
        return self

    def offsets_mm(self) -> np.ndarray:
        """(n, 2) cup centres in the tool x-y plane, mm, in layout order."""
        if self.positions_mm is not None:
            return np.asarray(self.positions_mm, dtype=float).reshape(-1, 2)
        row, col = np.divmod(np.arange(self.rows * self.cols), self.cols)
        return np.column_stack([(col - (self.cols - 1) / 2.0) * self.pitch_mm[0],
                                (row - (self.rows - 1) / 2.0) * self.pitch_mm[1]])


class SuctionArray(ToolSpec):
    """Suction cups on one rigid frame (see the module docstring for the frame and the layout)."""

    family = "suction_array"
    type: Literal["suction_array"] = "suction_array"
    cup: SuctionCup | None = Field(default=None, description="the cup at every position")
    cups: list[SuctionCup] | None = Field(default=None, min_length=1, max_length=256,
                                          description="one cup per position, in layout order")
    layout: Layout
    stroke_mm: float = Field(default=0.0, ge=0, le=500, description="each cup's plunger travel, mm")
    circuit: Literal["valve_per_cup", "shared"] = Field(default=SHARED, description="vacuum circuit")
    min_sealed: int | None = Field(default=None, ge=1, description="cups that must seal (default: all)")
    rotation_step_deg: float = Field(default=15.0, gt=0, le=180, description="turns tried about the approach")
    max_payload_kg: float | None = Field(default=None, gt=0)
    body_length_mm: float = Field(default=DEFAULT_BODY_LENGTH_MM, gt=0, le=5000,
                                  description="lips to the back of the frame and body, along the approach, mm")
    outline_mm: list[tuple[float, float]] | None = Field(
        default=None, min_length=3, max_length=256,
        description="the frame's outline in the tool x-y plane, mm (default: the cups' bounding "
                    "rectangle grown by one cup radius)")

    @model_validator(mode="before")
    @classmethod
    def _cups_named(cls, data):
        """A cup given by its fields alone (no name or type) is the array's own: it is named after
        the array and its position."""
        if not isinstance(data, dict):
            return data
        data = dict(data)
        base = data.get("name") or "array"
        if isinstance(data.get("cup"), dict):
            data["cup"] = {"name": f"{base} cup", "type": "suction", **data["cup"]}
        if isinstance(data.get("cups"), list):
            data["cups"] = [{"name": f"{base} cup {k}", "type": "suction", **c} if isinstance(c, dict) else c
                            for k, c in enumerate(data["cups"])]
        return data

    @model_validator(mode="after")
    def _consistent(self):
        n = len(self.layout.offsets_mm())
        if (self.cup is None) == (self.cups is None):
            raise ValueError("give either cup (one spec for every position) or cups (one per position)")
        if self.cups is not None and len(self.cups) != n:
            raise ValueError(f"cups lists {len(self.cups)} cups for {n} layout positions")
        if self.min_sealed is not None and self.min_sealed > n:
            raise ValueError(f"min_sealed ({self.min_sealed}) exceeds the {n} cups")
        if self.circuit == SHARED and self.min_sealed not in (None, n):
            raise ValueError(f"a shared circuit needs every cup to seal: min_sealed must be {n} or absent")
        offsets, radii = self.layout.offsets_mm(), self.radii_mm
        for i, j in combinations(range(n), 2):
            if np.hypot(*(offsets[i] - offsets[j])) < radii[i] + radii[j] - 1e-9:
                raise ValueError(f"cups {i} and {j} overlap: their centres are closer than their radii")
        if self.outline_mm is not None:
            outline = np.asarray(self.outline_mm, dtype=float)
            if not np.isfinite(outline).all() or _polygon_area(outline) <= 0:
                raise ValueError("outline_mm must be a polygon of finite points with an area")
        return self

    def listing(self) -> dict:
        """The frame as one row of ``cadgrasp tools``: its layout in words, each distinct cup's own
        listing in parentheses (with the layout positions it sits at when there are several kinds),
        then the frame's own fields."""
        layout = self.layout
        if layout.positions_mm is None:
            shape = f"{layout.rows} x {layout.cols}, pitch {layout.pitch_mm[0]:g} x {layout.pitch_mm[1]:g} mm"
        else:
            shape = ", ".join(f"({x:g}, {y:g})" for x, y in layout.positions_mm) + " mm"
        out = {"layout": shape}
        kinds: dict[str, list[int]] = {}
        for k, cup in enumerate(self.cup_specs):
            text = "(" + ", ".join(f"{key} {value}" for key, value in cup.listing().items()) + ")"
            kinds.setdefault(text, []).append(k)
        if len(kinds) == 1:
            out["cup"] = next(iter(kinds))
        else:
            out["cups"] = "; ".join(f"{', '.join(map(str, at))}: {text}" for text, at in kinds.items())
        out.update({k: v for k, v in super().listing().items() if k not in ("cup", "cups", "layout")})
        return out

    # --- the cups -----------------------------------------------------------------------------

    @property
    def cup_specs(self) -> list[SuctionCup]:
        """The cup at each layout position, in layout order."""
        return list(self.cups) if self.cups is not None else [self.cup] * len(self.layout.offsets_mm())

    @property
    def n_cups(self) -> int:
        return len(self.cup_specs)

    @property
    def offsets_mm(self) -> np.ndarray:
        """(n, 2) cup centres in the tool x-y plane, mm."""
        return self.layout.offsets_mm()

    @property
    def radii_mm(self) -> np.ndarray:
        return np.array([c.radius_mm for c in self.cup_specs])

    @property
    def penetrations_mm(self) -> np.ndarray:
        return np.array([c.penetration_mm for c in self.cup_specs])

    @property
    def needed(self) -> int:
        """How many cups must seal for a grasp."""
        return self.n_cups if self.circuit == SHARED or self.min_sealed is None else self.min_sealed

    def hold_n(self) -> np.ndarray:
        """(n,) N: each cup's holding force (``SuctionCup.holding_force_n``); NaN: not rated."""
        return np.array([math.nan if c.holding_force_n() is None else c.holding_force_n() for c in self.cup_specs])

    def torque_nm(self) -> np.ndarray:
        """(n,) N*m: each cup's rated peel torque; NaN: not rated."""
        return np.array([math.nan if c.rated_torque_nm is None else c.rated_torque_nm for c in self.cup_specs])

    # --- the frame ----------------------------------------------------------------------------

    def outline(self) -> np.ndarray:
        """(m, 2) the frame's outline, tool x-y plane, mm (counter-clockwise)."""
        if self.outline_mm is not None:
            outline = np.asarray(self.outline_mm, dtype=float)
            return outline if _polygon_area(outline) > 0 else outline[::-1]
        offsets, radii = self.offsets_mm, self.radii_mm
        lo = (offsets - radii[:, None]).min(axis=0) - radii.max()
        hi = (offsets + radii[:, None]).max(axis=0) + radii.max()
        return np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])

    def rotations_deg(self) -> np.ndarray:
        """The turns about the approach tried, deg: steps of ``rotation_step_deg`` over one period of
        the array's symmetry (90 deg for a square grid of one cup, 180 for a rectangle, else 360)."""
        period = 360.0
        for angle in (90.0, 180.0):
            if self._looks_the_same_turned(angle):
                period = angle
                break
        return np.arange(0.0, period - 1e-9, self.rotation_step_deg)

    def _looks_the_same_turned(self, angle_deg: float) -> bool:
        t = math.radians(angle_deg)
        turn = np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])
        offsets = self.offsets_mm
        turned = offsets @ turn.T
        specs = [c.model_dump(exclude={"name"}) for c in self.cup_specs]
        for k, point in enumerate(turned):
            match = np.flatnonzero(np.hypot(*(offsets - point).T) <= _SYMMETRY_TOL_MM)
            if len(match) != 1 or specs[match[0]] != specs[k]:
                return False
        outline = self.outline()
        return self.outline_mm is None or _same_polygon(outline @ turn.T, outline)

    def footprint_radius_mm(self) -> float:
        return float(np.hypot(*self.outline().T).max())

    def tcp_press_mm(self) -> float:
        """The TCP lies at the frame's centre pressed into the part as far as the lowest sealed cup's
        lip compresses when it seals (the least ``penetration_mm`` of the cups)."""
        return float(self.penetrations_mm.min())

    def swept_prisms(self, grasps) -> list[SweptPrism]:
        """A prism over the frame's outline (its convex hull: the pieces are convex) from the lips
        back ``body_length_mm``."""
        from scipy.spatial import ConvexHull

        outline = self.outline()
        return [SweptPrism(z_low=0.0, z_high=self.body_length_mm, outline=outline[ConvexHull(outline).vertices])]

    def contact_points(self, grasps) -> np.ndarray:
        """(K, n, 3) where every cup's lip centre lands (the grasp's ``cups``), part frame, mm."""
        cups = grasps.extras.get("cups")
        if cups is None:
            return super().contact_points(grasps)
        return np.asarray(cups["position"], dtype=float)

    def thesis_specifications(self) -> dict:
        torque = self.torque_nm()
        return {"name": self.name, "type": self.type, "max_width": float(2 * self.radii_mm.max()),
                "max_penetration": float(self.penetrations_mm.min()),
                "max_torque": None if np.isnan(torque).any() else float(torque.min() * NM_TO_GMM),
                "n_cups": self.n_cups}

    @classmethod
    def from_template(cls, entry: dict) -> dict:
        """Native fields from a thesis-template entry: the cup as a suction cup's template fields
        (``end_effector.dimensions.diameter``, ``max_distances.max_height_diff``, ``max_load``'s
        force and torque per cup), the plunger's travel as ``max_distances.max_stroke``, the frame
        in cadgrasp's ``specification.array`` (layout, circuit, min_sealed, rotation_step, outline),
        ``max_payload`` and ``dimensions.z`` for the whole tool."""
        what = "a suction array"
        spec = entry["specification"]
        load, dist = spec.get("max_load", {}), spec.get("max_distances", {})
        array = need(entry, "specification.array", what)
        if not isinstance(array, dict):
            raise MissingField("specification.array", "must be an object")
        unknown = sorted(set(array) - set(_TEMPLATE_ARRAY_KEYS))
        if unknown:
            raise MissingField(f"specification.array.{unknown[0]}",
                               f"unknown field (known: {', '.join(_TEMPLATE_ARRAY_KEYS)})")
        layout = {k: array[k] for k in ("rows", "cols") if k in array}
        if "pitch" in array:
            layout["pitch_mm"] = array["pitch"]
        if "positions" in array:
            layout["positions_mm"] = array["positions"]
        cup = {"diameter_mm": need(entry, "specification.end_effector.dimensions.diameter", what),
               "penetration_mm": need(entry, "specification.max_distances.max_height_diff", what),
               "rated_force_n": load.get("max_force") or None, "rated_torque_nm": load.get("max_torque") or None}
        native = {"name": entry["name"], "type": cls.model_fields["type"].default, "cup": cup, "layout": layout,
                  "stroke_mm": dist.get("max_stroke") or 0.0, "max_payload_kg": load.get("max_payload") or None,
                  **body_length(spec)}
        for key, field in (("circuit", "circuit"), ("min_sealed", "min_sealed"),
                           ("rotation_step", "rotation_step_deg"), ("outline", "outline_mm")):
            if key in array:
                native[field] = array[key]
        return native


#: The keys of a template's ``specification.array`` (cadgrasp's addition to the thesis template).
_TEMPLATE_ARRAY_KEYS = ("rows", "cols", "pitch", "positions", "circuit", "min_sealed", "rotation_step", "outline")


def _polygon_area(points: np.ndarray) -> float:
    """Signed area (mm^2) of a polygon (m, 2), positive when counter-clockwise."""
    x, y = points[:, 0], points[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _same_polygon(a: np.ndarray, b: np.ndarray) -> bool:
    """True when polygons ``a`` and ``b`` (m, 2) have the same vertices (in any order)."""
    if len(a) != len(b):
        return False
    return all(np.hypot(*(b - p).T).min() <= _SYMMETRY_TOL_MM for p in a)
