"""``cadgrasp view``: one self-contained HTML file with the part and its grasps, viewable offline.

The page's viewer is ``template.html`` (plain 2-D canvas, no third-party code); this module fills in
its data: the mesh cut to at most ``MESH_BUDGET`` triangles as little-endian float32 / uint32 base64
(a quarter of the size of JSON numbers), and the grasp document exactly as read, so the page shows
the numbers a robot cell would load.
"""
from __future__ import annotations

import base64
import json
import os
from importlib import resources

import numpy as np

from cadgrasp.io.atomic import write_text_atomic
from cadgrasp.export.views import tool_grasps
from cadgrasp.viewer.data import decimate

#: Triangles embedded at most: ~1.2 MB of base64 and still smooth to rotate on a 2-D canvas.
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
        "part": {"name": os.path.basename(part.path), "extent": [float(v) for v in high - low],
                 "bounds": [[float(v) for v in low], [float(v) for v in high]],
                 "centre_of_mass": [float(v) for v in part.centre_of_mass], "mass": float(part.mass)},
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


def build_html(data: dict) -> str:
    template = (resources.files("cadgrasp.viewer") / "template.html").read_text(encoding="utf-8")
    # "</" inside a <script> block would end it early; "<\/" is the same JSON string.
    payload = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    title = f"{data['part']['name']} grasps \u2013 cadgrasp"
    title = title.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    return template.replace("__TITLE__", title, 1).replace("__DATA__", payload, 1)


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
