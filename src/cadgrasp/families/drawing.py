"""Drawing data: what the PNG (``viewer/render.py``) and the HTML viewer (``viewer/template.html``)
draw at a grasp. The family gives it in the tool frame (``Family.drawing``); ``place`` here and
``place`` in the page's script put it at a grasp by the same rule.

A shape is JSON-ready, lengths in mm::

    {"pieces": [{"anchor": A, "plane": [U, V], "outline": [[u, v], ...], "pad": [[u, v], ...] | None,
                 "facing": F}, ...],
     "line": [[A, dz], [A, dz]] | None,   # an open line (a gripper's palm): anchor + dz * tool z
     "arrow": [A, dz],                     # the approach arrow ends at anchor + dz * tool z
     "fill": bool,                         # fill the outlines lightly (overlapping fingers stay open)
     "brief": [[A, dz], [A, dz]] | None}   # drawn instead of the pieces for all but the best few
                                           # grasps (a gripper's closing line between its contacts),
                                           # so many grasps read at a glance; None: always the pieces

``U``, ``V`` and ``F`` (the side a piece is seen from) are tool axes: "x", "y", "z", "-x", ...
Anchors: "position" (the grasp point), "contact_a", "contact_b" (a gripper's contacts; a point
without them has them half the jaw width either side of the position along x), "contacts"
(their midpoint) and "NAME[i]": the ``position`` of record i of a list the point carries (a suction
array's ``cups``); a piece with such an anchor gives ``offset`` [u, v] (tool x, y from the position),
where it is drawn when the point has no such record. A piece with ``solid_if`` "NAME[i].KEY" is
drawn solid (its outline as its pad) where that record's KEY is true (a sealed cup).
"""
from __future__ import annotations

import math
import re

import numpy as np

CIRCLE_POINTS = 48
_AXES = {"x": 0, "y": 1, "z": 2}


def disk(radius_mm: float) -> dict:
    """A cup's circle in the tool's x-y plane."""
    t = 2.0 * math.pi * np.arange(CIRCLE_POINTS) / CIRCLE_POINTS
    outline = np.column_stack([np.cos(t), np.sin(t)]) * radius_mm
    return {"pieces": [_piece("position", ["x", "y"], outline, None, "z")], "line": None,
            "arrow": ["position", 0.0], "fill": True, "brief": None}


def frame_of_cups(outline_xy: np.ndarray, offsets_xy: np.ndarray, radii_mm: np.ndarray, records: str) -> dict:
    """A frame's outline (m, 2) in the tool's x-y plane, open, and a circle per cup at ``offsets_xy``
    (n, 2) of ``radii_mm`` (n,), each anchored where the point's record ``records[i]`` puts that cup
    and drawn solid where the record says it is sealed."""
    t = 2.0 * math.pi * np.arange(CIRCLE_POINTS) / CIRCLE_POINTS
    unit = np.column_stack([np.cos(t), np.sin(t)])
    pieces = [_piece("position", ["x", "y"], outline_xy, None, "z")]
    for i, (offset, radius) in enumerate(zip(np.asarray(offsets_xy, float), np.asarray(radii_mm, float))):
        piece = _piece(f"{records}[{i}]", ["x", "y"], unit * radius, None, "z")
        piece.update(offset=offset.tolist(), solid_if=f"{records}[{i}].sealed")
        pieces.append(piece)
    return {"pieces": pieces, "line": None, "arrow": ["position", 0.0], "fill": False, "brief": None}


def rectangle(width_mm: float, height_mm: float) -> dict:
    """A pad's rectangle, ``width_mm`` along tool x, ``height_mm`` along y."""
    outline = _rect(-width_mm / 2, width_mm / 2, -height_mm / 2, height_mm / 2)
    return {"pieces": [_piece("position", ["x", "y"], outline, None, "z")], "line": None,
            "arrow": ["position", 0.0], "fill": True, "brief": None}


def two_fingers(width_mm: float, tip_mm: float, palm_mm: float, pad_mm: float) -> dict:
    """Two fingers in the tool's y-z plane at the contacts: ``width_mm`` across, from ``tip_mm`` past
    the contact to the palm ``palm_mm`` behind it; the pad (``pad_mm`` long, centred on the contact)
    drawn solid; the palm line joining the fingers."""
    finger = _rect(-width_mm / 2, width_mm / 2, -tip_mm, palm_mm)
    pad = _rect(-width_mm / 2, width_mm / 2, -pad_mm / 2, pad_mm / 2)
    return {"pieces": [_piece("contact_a", ["y", "z"], finger, pad, "-x"),
                       _piece("contact_b", ["y", "z"], finger, pad, "x")],
            "line": [["contact_a", palm_mm], ["contact_b", palm_mm]], "arrow": ["contacts", palm_mm],
            "fill": False, "brief": [["contact_a", 0.0], ["contact_b", 0.0]]}


def _rect(u0, u1, v0, v1) -> np.ndarray:
    return np.array([[u0, v0], [u1, v0], [u1, v1], [u0, v1]], dtype=float)


def _piece(anchor, plane, outline, pad, facing) -> dict:
    return {"anchor": anchor, "plane": plane, "outline": np.asarray(outline, float).tolist(),
            "pad": None if pad is None else np.asarray(pad, float).tolist(), "facing": facing}


def _axis(rotation: np.ndarray, name: str) -> np.ndarray:
    sign = -1.0 if name.startswith("-") else 1.0
    return sign * rotation[:, _AXES[name.lstrip("-")]]


def _point(value, fallback: np.ndarray) -> np.ndarray:
    if isinstance(value, dict) and all(k in value for k in "xyz"):
        return np.array([value[k] for k in "xyz"], dtype=float)
    return fallback


def anchors(position: np.ndarray, rotation: np.ndarray, point: dict) -> dict:
    """The anchor points (3,) of a grasp: its position, contacts and their midpoint, mm."""
    half_jaw = float(point.get("jaw_width") or 0.0) / 2.0
    a = _point(point.get("contact_a"), position - rotation[:, 0] * half_jaw)
    b = _point(point.get("contact_b"), position + rotation[:, 0] * half_jaw)
    at = {"position": position, "contact_a": a, "contact_b": b, "contacts": (a + b) / 2}
    for name, value in point.items():
        if isinstance(value, list):
            for i, item in enumerate(value):
                if isinstance(item, dict) and isinstance(item.get("position"), dict):
                    at[f"{name}[{i}]"] = _point(item["position"], position)
    return at


def _origin(at: dict, piece: dict, rotation: np.ndarray) -> np.ndarray:
    """A piece's anchor point; a record the point lacks puts it at the piece's ``offset``."""
    if piece["anchor"] in at:
        return at[piece["anchor"]]
    u, v = piece.get("offset") or (0.0, 0.0)
    return at["position"] + u * rotation[:, 0] + v * rotation[:, 1]


_RECORD_KEY = re.compile(r"^(\w+)\[(\d+)\]\.(\w+)$")


def _flag(point: dict, path: str | None) -> bool:
    """True where ``path`` ("NAME[i].KEY") names a true value of the point's records."""
    match = _RECORD_KEY.match(path or "")
    if not match:
        return False
    records, i, key = match.group(1), int(match.group(2)), match.group(3)
    items = point.get(records)
    return isinstance(items, list) and i < len(items) and isinstance(items[i], dict) and items[i].get(key) is True


def place(shape: dict, position: np.ndarray, rotation: np.ndarray, point: dict) -> dict:
    """The shape at a grasp, part frame, mm: ``pieces`` as dicts of ``outline`` (N, 3), ``pad``
    (M, 3) or None, ``anchor`` (3,) and ``facing`` (3,) unit; ``line`` (2, 3) or None; ``arrow`` (3,);
    ``brief`` (2, 3) or None."""
    at = anchors(np.asarray(position, float), rotation, point)
    z = rotation[:, 2]
    pieces = []
    for piece in shape["pieces"]:
        origin, (u, v) = _origin(at, piece, rotation), (_axis(rotation, a) for a in piece["plane"])

        def put(uv):
            uv = np.asarray(uv, float)
            return origin + uv[:, :1] * u + uv[:, 1:2] * v

        pad = piece["outline"] if _flag(point, piece.get("solid_if")) else piece["pad"]
        pieces.append({"outline": put(piece["outline"]), "pad": None if pad is None else put(pad),
                       "anchor": origin, "facing": _axis(rotation, piece["facing"])})
    line = None if shape["line"] is None else np.array([at[a] + z * dz for a, dz in shape["line"]])
    anchor, dz = shape["arrow"]
    brief = shape.get("brief")
    brief = None if brief is None else np.array([at[a] + z * dz for a, dz in brief])
    return {"pieces": pieces, "line": line, "arrow": at[anchor] + z * dz, "fill": bool(shape["fill"]), "brief": brief}
