"""``cadgrasp view``: one self-contained HTML file with the part and its grasps, viewable offline.

The page's viewer is ``template.html``, drawn with three.js (``vendor/three.min.js``, MIT, inlined:
the page needs no network); this module fills in its data: the mesh cut to at most ``MESH_BUDGET``
triangles as little-endian float32 / uint32 base64 (a quarter of the size of JSON numbers), and the
grasp document exactly as read, so the page shows the numbers a robot cell would load.
"""
from __future__ import annotations

import base64
import json
import os
import re
from importlib import resources

import numpy as np

from cadgrasp.core.numbers import clean, clean_list
from cadgrasp.io.atomic import write_text_atomic
from cadgrasp.export.views import tool_grasps
from cadgrasp.viewer.data import decimate

#: Triangles embedded at most: ~1.2 MB of base64, drawn at once by WebGL.
MESH_BUDGET = 50_000
DATA_ID = "cadgrasp-data"


def _b64(array: np.ndarray, dtype: str) -> str:
    return base64.b64encode(np.ascontiguousarray(array, dtype=dtype).tobytes()).decode("ascii")


def page_data(part, document: dict, tools: list[str], top: int | None, grasp_file: str,
              warnings: list[str] | None = None, budget: int = MESH_BUDGET, pose: str | None = None) -> dict:
    """What the page embeds; ``pose`` is the resting pose it opens in (None: as modelled). The
    page moves the part into any of the file's poses itself (its pose selector)."""
    mesh = part.mesh
    vertices, faces = decimate(mesh.vertices, mesh.faces, budget)
    low, high = mesh.bounds
    return {
        "format": "cadgrasp-view-1",
        "part": {"name": os.path.basename(part.path), "extent": clean_list(high - low),
                 "bounds": [clean_list(low), clean_list(high)],
                 "centre_of_mass": clean_list(part.centre_of_mass), "mass": clean(part.mass)},
        "mesh": {"n_vertices": int(len(vertices)), "n_triangles": int(len(faces)),
                 "closed": bool(mesh.is_watertight),
                 "positions": _b64(vertices, "<f4"), "indices": _b64(faces, "<u4")},
        "grasp_file": os.path.basename(grasp_file),
        "top": int(top) if top else 1 << 30,
        "tools": tools,
        "shapes": {t.key: t.shape for t in tool_grasps(document)},
        "warnings": list(warnings or []),
        "pose": None if pose is None else str(pose),
        "grasps": document,
    }


#: Where the template takes the page's title, its data and three.js.
_SLOTS = re.compile(r"__TITLE__|__DATA__|/\*CADGRASP_THREE\*/")


def build_html(data: dict) -> str:
    folder = resources.files("cadgrasp.viewer")
    template = (folder / "template.html").read_text(encoding="utf-8")
    # "</" inside a <script> block would end it early; "<\/" is the same JSON string.
    payload = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    title = f"{data['part']['name']} grasps \u2013 cadgrasp"
    title = title.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    # Only "</script" could end the inlined library's block early; in its strings "<\/" reads the same.
    three = re.sub(r"</(script)", r"<\\/\1", (folder / "vendor" / "three.min.js").read_text(encoding="utf-8"),
                   flags=re.IGNORECASE)
    slots = {"__TITLE__": title, "__DATA__": payload, "/*CADGRASP_THREE*/": three}
    # One pass: text put into one slot (a tool's name, three.js itself) is never read as another.
    return _SLOTS.sub(lambda match: slots[match.group(0)], template)


def read_page_data(html: str) -> dict:
    """The data embedded in a page written by ``write_view`` (for tests and other tools)."""
    start_tag = f'<script type="application/json" id="{DATA_ID}">'
    start = html.index(start_tag) + len(start_tag)
    return json.loads(html[start:html.index("</script>", start)])


def decode_mesh(data: dict) -> tuple[np.ndarray, np.ndarray]:
    mesh = data["mesh"]
    vertices = np.frombuffer(base64.b64decode(mesh["positions"]), dtype="<f4").reshape(-1, 3)
    faces = np.frombuffer(base64.b64decode(mesh["indices"]), dtype="<u4").reshape(-1, 3)
    return vertices, faces


def write_view(part, document: dict, output: str, tools: list[str], top: int | None, grasp_file: str,
               warnings: list[str] | None = None, pose: str | None = None) -> dict:
    data = page_data(part, document, tools, top, grasp_file, warnings, pose=pose)
    write_text_atomic(output, build_html(data), suffix=".html")
    return data
