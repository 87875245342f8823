"""``cadgrasp render``: a PNG of a part with each tool's best grasps drawn in their poses.

The part is projected orthographically onto the view plane here rather than through mplot3d:
mplot3d depth-sorts whole artists, not triangles, so a cup outline would be drawn through the part or
vanish behind it depending on the angle, and its layout hides where a point lands on the image. A
plain 2-D axes with a painter-sorted ``PolyCollection`` of the front faces gives correct shading
order, an exact and testable projection (``Panel`` records it) and is deterministic.

Occlusion of the overlay (tool outlines, edges) is decided by casting rays from each item toward the
viewer: an item with the part in between is drawn faded and dashed instead of being hidden, because
an engineer wants to see that a grasp on the far side exists.
"""
from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field

import numpy as np

from cadgrasp.io.atomic import atomic_path
from cadgrasp.families import drawing
from cadgrasp.export.views import ToolGrasps
from cadgrasp.viewer.data import decimate

#: Colours. The marker colour is a saturated vermilion that no shade of the grey-blue part takes.
MARKER_COLOR = "#e4572e"
BEST_COLOR = "#b8321a"
MESH_COLOR = np.array([0.70, 0.75, 0.82])
EDGE_COLOR = "#27303b"
HIDDEN_ALPHA = 0.4
#: A grasp out of reach in the pose drawn: grey and faint, so the reachable ones stand out.
UNREACHABLE_COLOR = "#8d96a0"
UNREACHABLE_ALPHA = 0.35
SUPPORT_COLOR = "#c9ced4"
#: Triangles drawn per panel at most; more add render time but nothing visible at this size.
MESH_BUDGET = 30_000
PANEL_PX = (640, 560)
HEADER_PX = 44
FOOTER_PX = 40
TITLE_PX = 64
DPI = 100
#: Edges sharper than this (degrees) are drawn as lines; tessellated curves stay below it.
FEATURE_ANGLE_DEG = 30.0


@dataclass(frozen=True)
class View:
    """An orthographic view: screen x = p . right, screen y = p . up, depth = p . toward (camera side)."""

    name: str
    right: np.ndarray
    up: np.ndarray
    toward: np.ndarray

    def project(self, points: np.ndarray) -> np.ndarray:
        points = np.asarray(points, dtype=float)
        return np.stack([points @ self.right, points @ self.up], axis=-1)

    def depth(self, points: np.ndarray) -> np.ndarray:
        return np.asarray(points, dtype=float) @ self.toward


def _view(name: str, toward, right) -> View:
    toward = np.asarray(toward, dtype=float)
    toward /= np.linalg.norm(toward)
    right = np.asarray(right, dtype=float)
    right -= (right @ toward) * toward
    right /= np.linalg.norm(right)
    return View(name, right, np.cross(toward, right), toward)


#: The camera sits on ``toward``. iso looks from front-right-top, the usual CAD isometric; front looks
#: along +Y (the camera at -Y), side along -X (the camera at +X); top has +X right and +Y up.
VIEWS = {
    "iso": _view("iso", (1, -1, 1), (1, 1, 0)),
    "top": _view("top", (0, 0, 1), (1, 0, 0)),
    "front": _view("front", (0, -1, 0), (1, 0, 0)),
    "side": _view("side", (1, 0, 0), (0, 1, 0)),
}


@dataclass
class Panel:
    """Where one tool's panel is on the image: axes box in pixels (x0, y0, x1, y1 from the top-left)
    and the screen-coordinate limits it shows, so a caller can find any projected point."""

    tool: str | None
    bbox_px: tuple
    xlim: tuple
    ylim: tuple
    n_drawn: int = 0
    n_hidden: int = 0
    n_brief: int = 0                     # grasps drawn in their brief form (contacts and closing line)
    captions: list = field(default_factory=list)  # the title's lines as drawn: name, then the caption

    def pixel(self, screen_xy) -> tuple[float, float]:
        x0, y0, x1, y1 = self.bbox_px
        sx, sy = screen_xy
        return (x0 + (sx - self.xlim[0]) / (self.xlim[1] - self.xlim[0]) * (x1 - x0),
                y0 + (self.ylim[1] - sy) / (self.ylim[1] - self.ylim[0]) * (y1 - y0))


@dataclass
class RenderResult:
    path: str
    size: tuple
    view: View
    panels: list = field(default_factory=list)
    seconds: float = 0.0
    n_triangles: int = 0


# --- geometry of the overlay -------------------------------------------------------------------------

@dataclass
class Marker:
    """One grasp's overlay in 3-D: filled outlines, an optional open line, contact dots and the arrow.
    A brief marker (all but the best few grasps of a tool whose shape gives a brief form) has no
    outlines, pads or arrow: its line (a gripper's closing line) and contact dots say where it holds."""

    outlines: list        # (N, 3) closed polygons: piece i (the cup or pad, or finger i)
    pads: list            # (N, 3) closed polygons filled solid (gripper pads), piece i
    lines: list           # (N, 3) open polylines (gripper palm; a brief marker's closing line)
    dots: np.ndarray      # (K, 3) where the tool touches, piece i
    arrow: tuple | None   # (tail, head) 3-D, head at the tool's contact side; None: brief
    probes: np.ndarray    # (K, 3) just outside the surface; probe i decides whether piece i is visible
    fill: bool = True     # fill the outlines lightly (a finger's outline stays open: they overlap a lot)

    @property
    def brief(self) -> bool:
        return self.arrow is None

    def points(self) -> np.ndarray:
        """(n, 3) every point drawn, mm."""
        return np.vstack(self.outlines + self.lines + [self.dots] + ([] if self.brief else [np.array(self.arrow)]))


#: Grasps per tool drawn whole; the rest in their brief form where the tool's shape has one.
FULL_SHAPES = 3


def grasp_marker(tool: ToolGrasps, grasp, arrow_mm: float, brief: bool = False) -> Marker:
    """The tool's footprint at a grasp, from the shape data its family gives (``families.drawing``):
    a cup's circle, a pad's rectangle, a gripper's fingers at the contacts; ``brief``: the shape's
    brief form when it has one (a gripper's contacts and closing line)."""
    shape = tool.shape or drawing.disk(arrow_mm / 4)  # a file that does not say the tool's size
    placed = drawing.place(shape, grasp.position, grasp.rotation, grasp.raw)
    pieces, head, z = placed["pieces"], placed["arrow"], grasp.rotation[:, 2]
    eps = 0.05 + 2e-4 * arrow_mm
    dots = np.array([p["anchor"] for p in pieces])
    probes = np.array([p["anchor"] + p["facing"] * eps for p in pieces])
    if brief and placed["brief"] is not None:
        return Marker([], [], [placed["brief"]], dots, None, probes, fill=False)
    return Marker([p["outline"] for p in pieces], [p["pad"] for p in pieces if p["pad"] is not None],
                  [] if placed["line"] is None else [placed["line"]], dots, (head + z * arrow_mm, head), probes,
                  fill=placed["fill"])


# --- the part ----------------------------------------------------------------------------------------

class _PartScene:
    """What every panel shares: the projected, sorted, shaded front faces and the visible edges."""

    def __init__(self, part, view: View, budget: int = MESH_BUDGET):
        from cadgrasp.geometry.raycast import RayCaster

        mesh = part.mesh
        self.view = view
        self.caster = RayCaster(mesh)
        low, high = mesh.bounds
        self.diagonal = float(np.linalg.norm(high - low)) or 1.0
        self.eps = max(0.05, 2e-4 * self.diagonal)

        vertices, faces = decimate(mesh.vertices, mesh.faces, budget)
        triangles = vertices[faces]
        normals = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
        length = np.linalg.norm(normals, axis=1)
        ok = length > 0
        triangles, normals = triangles[ok], normals[ok] / length[ok, None]
        facing = normals @ view.toward
        # A closed mesh's back faces are always covered by front ones: skipping them halves the work.
        keep = facing > 0 if mesh.is_watertight else np.ones(len(triangles), bool)
        triangles, normals = self._split_large(triangles[keep], normals[keep])
        # Painter's order is wrong wherever a triangle far behind pokes out past a large near one (a
        # bore's wall behind a plate's top face): drop every triangle whose centre and corners are all
        # covered, then sort what is left. Large triangles were split first so their centres are local.
        shrunk = triangles * 0.9 + triangles.mean(axis=1, keepdims=True) * 0.1
        probes = np.concatenate([triangles.mean(axis=1)[:, None], shrunk], axis=1)
        probes = probes + normals[:, None, :] * self.eps
        seen = self.visible(probes.reshape(-1, 3)).reshape(-1, 4).any(axis=1)
        triangles, normals = triangles[seen], normals[seen]
        facing = np.abs(normals @ view.toward)
        order = np.argsort(view.depth(triangles.mean(axis=1)), kind="stable")  # far first (painter)
        triangles, normals, facing = triangles[order], normals[order], facing[order]
        light = 0.9 * view.toward + 0.55 * view.up - 0.35 * view.right  # key light above-left of the eye
        light /= np.linalg.norm(light)
        lambert = np.abs(normals @ light) if not mesh.is_watertight else np.clip(normals @ light, 0, 1)
        shade = 0.34 + 0.52 * lambert + 0.14 * facing  # ambient + key + a little headlight
        self.polygons = view.project(triangles)
        self.colors = np.column_stack([np.clip(MESH_COLOR[None, :] * shade[:, None], 0, 1), np.ones(len(shade))])
        self.n_triangles = len(triangles)
        self.screen_points = view.project(vertices)
        self.edges = self._visible_edges(mesh, view)

    def _split_large(self, triangles: np.ndarray, normals: np.ndarray, parts: int = 16):
        """Cut triangles longer than diagonal / ``parts`` into four, repeatedly (midpoint subdivision)."""
        limit = self.diagonal / parts
        for _ in range(6):
            edge = np.linalg.norm(triangles - np.roll(triangles, 1, axis=1), axis=2).max(axis=1)
            big = edge > limit
            if not big.any() or len(triangles) + 3 * big.sum() > 1.5 * MESH_BUDGET:
                break
            t = triangles[big]
            a, b, c = t[:, 0], t[:, 1], t[:, 2]
            ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
            pieces = np.concatenate([np.stack(v, axis=1) for v in
                                     ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])
            triangles = np.concatenate([triangles[~big], pieces])
            normals = np.concatenate([normals[~big], np.tile(normals[big], (4, 1))])
        return triangles, normals

    def visible(self, points: np.ndarray) -> np.ndarray:
        """True where a ray from the point toward the camera meets no part of the mesh."""
        if len(points) == 0:
            return np.zeros(0, bool)
        origins = np.asarray(points, dtype=float) + self.view.toward * self.eps
        distance, _ = self.caster.first_hit(origins, self.view.toward)
        return ~np.isfinite(distance)

    def _visible_edges(self, mesh, view: View) -> np.ndarray:
        """Screen segments of the visible sharp edges and silhouettes, from the full-resolution mesh."""
        normals = mesh.face_normals
        pairs = mesh.face_adjacency
        facing = normals @ view.toward > 0
        sharp = mesh.face_adjacency_angles > np.radians(FEATURE_ANGLE_DEG)
        silhouette = facing[pairs[:, 0]] != facing[pairs[:, 1]]
        front = facing[pairs[:, 0]] | facing[pairs[:, 1]]
        pick = (sharp | silhouette) & front
        edges = mesh.face_adjacency_edges[pick]
        bisector = normals[pairs[pick, 0]] + normals[pairs[pick, 1]]
        bisector /= np.maximum(np.linalg.norm(bisector, axis=1, keepdims=True), 1e-12)
        start, end = mesh.vertices[edges[:, 0]], mesh.vertices[edges[:, 1]]
        # Long edges are cut into pieces so that a partly covered edge shows its visible part.
        piece = self.diagonal / 120
        counts = np.maximum(1, np.ceil(np.linalg.norm(end - start, axis=1) / piece).astype(int))
        index = np.repeat(np.arange(len(edges)), counts)
        step = np.concatenate([np.arange(c) for c in counts]) if len(counts) else np.zeros(0, int)
        t0 = step / counts[index]
        t1 = (step + 1) / counts[index]
        a = start[index] + (end - start)[index] * t0[:, None]
        b = start[index] + (end - start)[index] * t1[:, None]
        probe = (a + b) / 2 + bisector[index] * self.eps
        seen = self.visible(probe)
        return np.stack([view.project(a[seen]), view.project(b[seen])], axis=1)


# --- drawing -----------------------------------------------------------------------------------------

def _parse_size(size, n_panels: int) -> tuple[int, int, int, int]:
    cols = max(1, math.ceil(math.sqrt(n_panels)))
    rows = max(1, math.ceil(n_panels / cols))
    if size is None:
        return cols, rows, cols * PANEL_PX[0], HEADER_PX + rows * PANEL_PX[1] + FOOTER_PX
    return cols, rows, int(size[0]), int(size[1])


def _prepare(scene, chosen, panels_sets, top, arrow_mm, com_xy, support):
    """Per panel (grasps, markers, per-piece visibility, per-grasp visibility), and the screen span
    every panel shows: the same region at the same scale, so tools can be compared side by side."""
    prepared, extent = [], [scene.screen_points, com_xy[None, :]]
    if support is not None:
        extent.append(chosen.project(support))
    for tool in panels_sets:
        grasps = tool.top(top) if tool is not None else []
        markers = [grasp_marker(tool, g, arrow_mm, brief=k >= FULL_SHAPES) for k, g in enumerate(grasps)]
        seen = [scene.visible(m.probes) for m in markers]  # per piece (cup, or each finger)
        shown = np.array([v.any() for v in seen], dtype=bool)
        prepared.append((grasps, markers, seen, shown))
        for m in markers:
            extent.append(chosen.project(m.points()))
    pts = np.vstack(extent)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return prepared, (lo + hi) / 2, np.maximum(hi - lo, 1e-6) * 1.08


def _draw_marker(ax, chosen, m: Marker, grasp, seen, shown: bool, best: bool, span, halo) -> None:
    """One grasp's footprint, arrow, contact dots and rank label; far-side pieces dashed, pieces
    faded when on the far side or out of reach in the pose drawn."""
    from matplotlib.patches import Polygon

    rank = grasp.rank
    color = BEST_COLOR if best else MARKER_COLOR
    if not grasp.reachable:
        color = UNREACHABLE_COLOR
    lw = 2.2 if best else 1.5
    lift = 0.2 if best else 0.0
    fade = 1.0 if grasp.reachable else UNREACHABLE_ALPHA

    def look(visible):
        return (fade * (1.0 if visible else HIDDEN_ALPHA), "solid" if visible else (0, (3, 2)),
                (4 if visible else 3) + lift)

    for i, outline in enumerate(m.outlines):
        alpha, style, z = look(seen[i])
        xy = chosen.project(outline)
        if seen[i] and m.fill:  # light fill under a full-strength outline
            ax.add_patch(Polygon(xy, closed=True, facecolor=color, edgecolor="none", alpha=0.22, zorder=z))
        ax.add_patch(Polygon(xy, closed=True, facecolor="none", edgecolor=color, lw=lw, ls=style, alpha=alpha,
                             zorder=z))
    for i, pad in enumerate(m.pads):
        alpha, style, z = look(seen[i])
        ax.add_patch(Polygon(chosen.project(pad), closed=True, facecolor=color, edgecolor=color, lw=0.8, ls=style,
                             alpha=0.7 * alpha, zorder=z))
    alpha, style, z = look(shown)
    for line in m.lines:
        xy = chosen.project(line)
        ax.plot(xy[:, 0], xy[:, 1], color=color, lw=1.1 if m.brief else lw, ls=style, alpha=alpha, zorder=z,
                solid_capstyle="round")
    if m.brief:  # the rank beside the closing line's midpoint, clear of the dots
        label_at, align = chosen.project(m.lines[0]).mean(axis=0), ("left", "bottom")
    else:
        label_at, align = _draw_arrow(ax, chosen, m, color, alpha, style, z, span)
    for i, dot in enumerate(chosen.project(m.dots)):
        d_alpha, _, d_z = look(seen[i])
        ax.scatter([dot[0]], [dot[1]], s=24 if best else 16, color=color, alpha=d_alpha, edgecolors="white",
                   linewidths=0.6, zorder=d_z + 0.6)
    ax.text(label_at[0], label_at[1], str(rank), ha=align[0], va=align[1], fontsize=9.5 if best else 8,
            fontweight="bold" if best else "normal", color=("#1a1a1a" if shown else "#777777"),
            path_effects=halo, zorder=6 + lift)


def _draw_arrow(ax, chosen, m: Marker, color, alpha, style, z, span) -> tuple:
    """The approach arrow; where the rank label goes and how it is aligned."""
    from matplotlib.patches import FancyArrowPatch

    tail, head = chosen.project(np.array(m.arrow))
    if np.linalg.norm(tail - head) > 0.04 * np.linalg.norm(span):
        ax.add_patch(FancyArrowPatch(tail, head, arrowstyle="-|>", mutation_scale=12, color=color, lw=1.3,
                                     alpha=alpha, linestyle=style, zorder=z + 0.5, shrinkA=0, shrinkB=2))
        return tail, ("center", "center")
    # Approach straight at the camera: the arrow is a point, the label goes beside the outline.
    return chosen.project(np.vstack(m.outlines or [m.dots])).max(axis=0), ("left", "bottom")


def _draw_centre_of_mass(ax, com_xy) -> None:
    """The usual quartered-circle symbol, always on top (it is inside the part)."""
    from matplotlib.path import Path

    ax.scatter([com_xy[0]], [com_xy[1]], s=110, marker="o", facecolor="white", edgecolor="black",
               linewidths=1.1, zorder=7)
    for start in (0, 180):
        ax.scatter([com_xy[0]], [com_xy[1]], s=110, marker=Path.wedge(start, start + 90), color="black",
                   linewidths=0, zorder=7.1)


def _text_px(text: str, fontsize: float, bold: bool = False) -> float:
    """Width of ``text`` in pixels as the PNG draws it (Agg, ``DPI``)."""
    from matplotlib.backends.backend_agg import RendererAgg
    from matplotlib.font_manager import FontProperties

    global _MEASURE
    if _MEASURE is None:
        _MEASURE = RendererAgg(1, 1, DPI)
    prop = FontProperties(size=fontsize, weight="bold" if bold else "normal")
    return _MEASURE.get_text_width_height_descent(text, prop, ismath=False)[0]


_MEASURE = None


def fit_lines(pieces: list[str], width_px: float, fontsize: float, max_lines: int = 2, bold: bool = False,
              separator: str = "  \u00b7  ") -> list[str]:
    """``pieces`` joined by ``separator`` into at most ``max_lines`` lines of at most ``width_px``,
    broken between pieces; what does not fit is shortened with an ellipsis (a long tool name), so a
    caption never runs into its neighbour's panel or past the image's edge."""
    lines = []
    for piece in pieces:
        joined = lines[-1] + separator + piece if lines else piece
        if lines and _text_px(joined, fontsize, bold) <= width_px:
            lines[-1] = joined
        else:
            lines.append(piece)
    if len(lines) > max_lines:
        lines = lines[:max_lines - 1] + [separator.join(lines[max_lines - 1:])]
    return [_shortened(line, width_px, fontsize, bold) for line in lines]


def _shortened(text: str, width_px: float, fontsize: float, bold: bool) -> str:
    if _text_px(text, fontsize, bold) <= width_px:
        return text
    low, high = 0, len(text)  # the longest prefix that fits with the ellipsis
    while low < high:
        mid = (low + high + 1) // 2
        if _text_px(text[:mid].rstrip() + "\u2026", fontsize, bold) <= width_px:
            low = mid
        else:
            high = mid - 1
    return text[:low].rstrip() + "\u2026"


def _caption_pieces(tool, grasps, n_hidden: int, pose) -> list[str]:
    """The panel caption's parts: the tool, how many grasps (reachable, shown, on the far side), the best score."""
    if not tool.grasps:
        return [tool.caption, "no grasps"]
    count = (f"{len(tool.grasps)} grasps" if len(grasps) == len(tool.grasps)
             else f"{len(tool.grasps)} grasps, best {len(grasps)} shown")
    if pose is not None:
        count = f"{sum(g.reachable for g in tool.grasps)} of " + count.replace(" grasps", " reachable", 1)
    hidden = f", {n_hidden} on the far side" if n_hidden else ""
    best = tool.grasps[0]  # as it lies: the best reachable one first, when there is one
    return [tool.caption, count + hidden] + ([f"best score {best.score:.3f}"] if best.reachable else [])


def _panel_title(fig, tool, grasps, n_hidden: int, pose, box, title_y, width_px, height_px) -> list[str]:
    """The tool's name and its caption (wrapped to two lines, shortened to fit) above its panel;
    returns the lines drawn."""
    x0, y0, x1, _ = box
    room = x1 - x0 - 8
    if tool is None:
        fig.text((x0 + x1) / 2 / width_px, title_y, "no tools in the grasp file",
                 ha="center", va="top", fontsize=12, fontweight="bold")
        return ["no tools in the grasp file"]
    (name,) = fit_lines([tool.name], room, 12.5, max_lines=1, bold=True)
    fig.text((x0 + 4) / width_px, title_y, name, ha="left", va="top", fontsize=12.5, fontweight="bold",
             color="#111111")
    lines = fit_lines(_caption_pieces(tool, grasps, n_hidden, pose), room, 9.5)
    for i, line in enumerate(lines):
        fig.text((x0 + 4) / width_px, title_y - (20 + 15 * i) / height_px, line, ha="left", va="top",
                 fontsize=9.5, color="#444444")
    return [name] + lines


def _header_and_legend(fig, part, view: str, pose, notes, empty, width_px, height_px, brief: bool = False) -> None:
    """Header: what part, which view; footer: the legend and the tools that have nothing to show."""
    import matplotlib
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    size_text = " x ".join(f"{v:.1f}" for v in part.extent)
    lying = ""
    if pose is not None:
        chance = "given" if pose.get("probability") is None else f"{pose['probability']:.0%}"
        lying = f"   \u00b7   as it lies: pose {pose['id']} ({chance})"
    fig.text(12 / width_px, 1 - 10 / height_px,
             f"{os.path.basename(part.path)}   {size_text} mm   \u00b7   {view} view{lying}", ha="left", va="top",
             fontsize=13, fontweight="bold", color="#111111")
    if notes:
        fig.text(1 - 12 / width_px, 1 - 13 / height_px, "; ".join(notes), ha="right", va="top",
                 fontsize=8.5, color="#a33")
    handles = [
        Patch(facecolor=(*matplotlib.colors.to_rgb(MARKER_COLOR), 0.22), edgecolor=MARKER_COLOR, lw=1.5,
              label="tool footprint (label: rank, 0 = best)"),
        Line2D([], [], color=MARKER_COLOR, lw=1.3, marker=">", markersize=6, label="approach (tool moves along)"),
        Line2D([], [], color=MARKER_COLOR, lw=1.5, ls=(0, (3, 2)), alpha=HIDDEN_ALPHA, label="on the far side"),
        Line2D([], [], ls="none", marker="o", markerfacecolor="white", markeredgecolor="black", markersize=9,
               label="centre of mass"),
    ]
    if brief:
        handles.insert(2, Line2D([], [], color=MARKER_COLOR, lw=1.1, marker="o", markersize=4,
                                 markeredgecolor="white", label=f"after the best {FULL_SHAPES}: contacts, closing line"))
    if pose is not None:
        handles.append(Line2D([], [], color=UNREACHABLE_COLOR, lw=1.5, alpha=UNREACHABLE_ALPHA,
                              label="out of reach from above"))
    fig.legend(handles=handles, loc="lower left", ncol=len(handles) if len(handles) <= 5 else 3, frameon=False,
               fontsize=9,
               bbox_to_anchor=(6 / width_px, 4 / height_px), handlelength=2.2, columnspacing=1.6)
    if empty:
        fig.text(1 - 12 / width_px, 12 / height_px, "no grasps: " + ", ".join(empty), ha="right", va="bottom",
                 fontsize=8.5, color="#666666")


@dataclass
class _Canvas:
    """The image's layout in pixels: a grid of ``cols`` x ``rows`` panels between the header and
    the footer."""

    cols: int
    rows: int
    width: int
    height: int
    header: float
    footer: float

    @property
    def cell(self) -> tuple[float, float]:
        return self.width / self.cols, (self.height - self.header - self.footer) / self.rows

    def panel_box(self, i: int) -> tuple[tuple, float]:
        """Panel i's axes box (x0, y0, x1, y1 from the top-left, px) and its title's top in figure
        coordinates (0 at the bottom, 1 at the top)."""
        row, col = divmod(i, self.cols)
        cell_w, cell_h = self.cell
        title_h, margin = min(TITLE_PX, 0.22 * cell_h), 10
        box = (col * cell_w + margin, self.header + row * cell_h + title_h,
               (col + 1) * cell_w - margin, self.header + (row + 1) * cell_h - margin)
        return box, 1 - (self.header + row * cell_h + 6) / self.height


def _canvas(size, n_panels: int) -> _Canvas:
    cols, rows, width_px, height_px = _parse_size(size, n_panels)
    if width_px < 200 or height_px < 200:
        raise ValueError(f"--size {width_px}x{height_px}: at least 200 x 200 pixels")
    header = HEADER_PX if size is None else max(24, int(HEADER_PX * height_px / 1000))
    footer = FOOTER_PX if size is None else max(24, int(FOOTER_PX * height_px / 1000))
    return _Canvas(cols, rows, width_px, height_px, header, footer)


def _support_plane(part, diagonal: float) -> np.ndarray:
    """(4, 3) corners, mm, of the support under a part as it lies: its footprint grown by a tenth of
    its diagonal, at z = 0."""
    (bx0, by0, _), (bx1, by1, _) = part.mesh.bounds
    grow = 0.1 * diagonal
    return np.array([(bx0 - grow, by0 - grow, 0), (bx1 + grow, by0 - grow, 0), (bx1 + grow, by1 + grow, 0),
                     (bx0 - grow, by1 + grow, 0)], dtype=float)


def render(part, sets: list[ToolGrasps], output: str, view: str = "iso", top: int | None = 10,
           size: tuple[int, int] | None = None, notes: list[str] | None = None,
           pose: dict | None = None) -> RenderResult:
    """Draw each tool of ``sets`` in its own panel and write the PNG atomically. With ``pose`` (a
    resting pose of the grasp file; part and sets already moved by ``data.as_it_lies``) the support
    plane z = 0 is drawn under the part and grasps out of reach are faded."""
    import matplotlib

    matplotlib.use("Agg", force=True)  # no display on a cell's PC or in CI
    from matplotlib.figure import Figure

    started = time.perf_counter()
    chosen = VIEWS[view]
    scene = _PartScene(part, chosen)
    arrow_mm = max(8.0, 0.12 * scene.diagonal)
    panels_sets = [s for s in sets if s.grasps] or sets[:1] or [None]
    empty = [s.name for s in sets if not s.grasps and s not in panels_sets]
    canvas = _canvas(size, len(panels_sets))
    fig = Figure(figsize=(canvas.width / DPI, canvas.height / DPI), dpi=DPI, facecolor="white")
    com_xy = chosen.project(np.asarray(part.centre_of_mass, dtype=float))
    result = RenderResult(path=output, size=(canvas.width, canvas.height), view=chosen,
                          n_triangles=scene.n_triangles)
    support = None if pose is None else _support_plane(part, scene.diagonal)
    prepared, view_centre, view_span = _prepare(scene, chosen, panels_sets, top, arrow_mm, com_xy, support)
    for i, tool in enumerate(panels_sets):
        box, title_y = canvas.panel_box(i)
        panel = _draw_panel(fig, canvas, box, scene, chosen, prepared[i], view_centre, view_span, support, com_xy)
        panel.tool = None if tool is None else tool.name
        panel.captions = _panel_title(fig, tool, prepared[i][0], panel.n_hidden, pose, box, title_y, canvas.width,
                                      canvas.height)
        result.panels.append(panel)
    brief = any(p.n_brief for p in result.panels)
    _header_and_legend(fig, part, view, pose, notes, empty, canvas.width, canvas.height, brief)
    _save_atomic(fig, output)
    result.seconds = time.perf_counter() - started
    return result


def _draw_panel(fig, canvas: _Canvas, box, scene, chosen: View, prepared, view_centre, view_span, support,
                com_xy) -> Panel:
    """One tool's panel: the support, the shaded part and its edges, the grasps (best on top) and
    the centre of mass, every panel at the same scale."""
    from matplotlib import patheffects
    from matplotlib.collections import LineCollection, PolyCollection
    from matplotlib.patches import Polygon

    x0, y0, x1, y1 = box
    ax = fig.add_axes((x0 / canvas.width, 1 - y1 / canvas.height, (x1 - x0) / canvas.width,
                       (y1 - y0) / canvas.height))
    ax.set_axis_off()
    grasps, markers, seen, shown = prepared
    aspect = (x1 - x0) / (y1 - y0)
    span = np.array([max(view_span[0], view_span[1] * aspect), max(view_span[1], view_span[0] / aspect)])
    xlim = (view_centre[0] - span[0] / 2, view_centre[0] + span[0] / 2)
    ylim = (view_centre[1] - span[1] / 2, view_centre[1] + span[1] / 2)
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    if support is not None:  # under the part: the views look down on it or along it
        ax.add_patch(Polygon(chosen.project(support), closed=True, facecolor=SUPPORT_COLOR, edgecolor="#8d96a0",
                             lw=0.8, alpha=0.6, zorder=0.5))
    # Faces edged in their own colour: antialiasing would otherwise leave light seams between them.
    ax.add_collection(PolyCollection(scene.polygons, facecolors=scene.colors, edgecolors=scene.colors,
                                     linewidths=1.0, antialiased=True, zorder=1))
    ax.add_collection(LineCollection(scene.edges, colors=EDGE_COLOR, linewidths=0.7, zorder=2, capstyle="round"))
    halo = [patheffects.withStroke(linewidth=3, foreground="white")]
    # Far-side pieces are drawn below visible ones (zorder), the best grasp above the others.
    for k in range(len(markers) - 1, -1, -1):
        _draw_marker(ax, chosen, markers[k], grasps[k], seen[k], shown[k], k == 0, span, halo)
    _draw_centre_of_mass(ax, com_xy)
    n_hidden = int((~shown).sum()) if len(shown) else 0
    return Panel(tool=None, bbox_px=box, xlim=xlim, ylim=ylim, n_drawn=len(grasps), n_hidden=n_hidden,
                 n_brief=sum(m.brief for m in markers))


def _save_atomic(fig, path: str) -> None:
    with atomic_path(path, ".png") as tmp:
        fig.savefig(tmp, dpi=DPI, format="png", facecolor="white")
