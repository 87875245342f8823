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
TITLE_PX = 50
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
    """One grasp's overlay in 3-D: filled outlines, an optional open line, contact dots and the arrow."""

    outlines: list        # (N, 3) closed polygons: piece i (the cup or pad, or finger i)
    pads: list            # (N, 3) closed polygons filled solid (gripper pads), piece i
    lines: list           # (N, 3) open polylines (gripper palm)
    dots: np.ndarray      # (K, 3) where the tool touches, piece i
    arrow: tuple          # (tail, head) 3-D, head at the tool's contact side
    probes: np.ndarray    # (K, 3) just outside the surface; probe i decides whether piece i is visible
    fill: bool = True     # fill the outlines lightly (a finger's outline stays open: they overlap a lot)


def grasp_marker(tool: ToolGrasps, grasp, arrow_mm: float) -> Marker:
    """The tool's footprint at a grasp, from the shape data its family gives (``families.drawing``):
    a cup's circle, a pad's rectangle, a gripper's fingers at the contacts."""
    shape = tool.shape or drawing.disk(arrow_mm / 4)  # a file that does not say the tool's size
    placed = drawing.place(shape, grasp.position, grasp.rotation, grasp.raw)
    pieces, head, z = placed["pieces"], placed["arrow"], grasp.rotation[:, 2]
    eps = 0.05 + 2e-4 * arrow_mm
    return Marker([p["outline"] for p in pieces], [p["pad"] for p in pieces if p["pad"] is not None],
                  [] if placed["line"] is None else [placed["line"]], np.array([p["anchor"] for p in pieces]),
                  (head + z * arrow_mm, head), np.array([p["anchor"] + p["facing"] * eps for p in pieces]),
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
        markers = [grasp_marker(tool, g, arrow_mm) for g in grasps]
        seen = [scene.visible(m.probes) for m in markers]  # per piece (cup, or each finger)
        shown = np.array([v.any() for v in seen], dtype=bool)
        prepared.append((grasps, markers, seen, shown))
        for m in markers:
            extent.append(chosen.project(np.vstack(m.outlines + m.lines + [m.dots, np.array(m.arrow)])))
    pts = np.vstack(extent)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return prepared, (lo + hi) / 2, np.maximum(hi - lo, 1e-6) * 1.08


def _draw_marker(ax, chosen, m: Marker, grasp, seen, shown: bool, best: bool, span, halo) -> None:
    """One grasp's footprint, arrow, contact dots and rank label; far-side pieces dashed, pieces
    faded when on the far side or out of reach in the pose drawn."""
    from matplotlib.patches import FancyArrowPatch, Polygon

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
        ax.plot(xy[:, 0], xy[:, 1], color=color, lw=lw, ls=style, alpha=alpha, zorder=z, solid_capstyle="round")
    tail, head = chosen.project(np.array(m.arrow))
    if np.linalg.norm(tail - head) > 0.04 * np.linalg.norm(span):
        ax.add_patch(FancyArrowPatch(tail, head, arrowstyle="-|>", mutation_scale=12, color=color, lw=1.3,
                                     alpha=alpha, linestyle=style, zorder=z + 0.5, shrinkA=0, shrinkB=2))
        label_at, align = tail, ("center", "center")
    else:  # approach straight at the camera: the arrow is a point, label beside the outline
        label_at, align = chosen.project(np.vstack(m.outlines)).max(axis=0), ("left", "bottom")
    for i, dot in enumerate(chosen.project(m.dots)):
        d_alpha, _, d_z = look(seen[i])
        ax.scatter([dot[0]], [dot[1]], s=24 if best else 16, color=color, alpha=d_alpha, edgecolors="white",
                   linewidths=0.6, zorder=d_z + 0.6)
    ax.text(label_at[0], label_at[1], str(rank), ha=align[0], va=align[1], fontsize=9.5 if best else 8,
            fontweight="bold" if best else "normal", color=("#1a1a1a" if shown else "#777777"),
            path_effects=halo, zorder=6 + lift)


def _draw_centre_of_mass(ax, com_xy) -> None:
    """The usual quartered-circle symbol, always on top (it is inside the part)."""
    from matplotlib.path import Path

    ax.scatter([com_xy[0]], [com_xy[1]], s=110, marker="o", facecolor="white", edgecolor="black",
               linewidths=1.1, zorder=7)
    for start in (0, 180):
        ax.scatter([com_xy[0]], [com_xy[1]], s=110, marker=Path.wedge(start, start + 90), color="black",
                   linewidths=0, zorder=7.1)


def _panel_title(fig, tool, grasps, n_hidden: int, pose, x0, y0, x1, title_y, title_h, width_px,
                 height_px) -> None:
    if tool is None:
        fig.text((x0 + x1) / 2 / width_px, 1 - (y0 - title_h + 8) / height_px, "no tools in the grasp file",
                 ha="center", va="top", fontsize=12, fontweight="bold")
        return
    fig.text((x0 + 4) / width_px, title_y, tool.name, ha="left", va="top", fontsize=12.5,
             fontweight="bold", color="#111111")
    if tool.grasps:
        count = (f"{len(tool.grasps)} grasps" if len(grasps) == len(tool.grasps)
                 else f"{len(tool.grasps)} grasps, best {len(grasps)} shown")
        if pose is not None:
            count = f"{sum(g.reachable for g in tool.grasps)} of " + count.replace(" grasps", " reachable", 1)
        hidden = f", {n_hidden} on the far side" if n_hidden else ""
        line = f"{tool.caption}  \u00b7  {count}{hidden}  \u00b7  best score {tool.grasps[0].score:.3f}"
    else:
        line = f"{tool.caption}  \u00b7  no grasps"
    fig.text((x0 + 4) / width_px, title_y - 20 / height_px, line, ha="left", va="top", fontsize=9.5,
             color="#444444")


def _header_and_legend(fig, part, view: str, pose, notes, empty, width_px, height_px) -> None:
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
    if pose is not None:
        handles.append(Line2D([], [], color=UNREACHABLE_COLOR, lw=1.5, alpha=UNREACHABLE_ALPHA,
                              label="out of reach from above"))
    fig.legend(handles=handles, loc="lower left", ncol=4 if len(handles) == 4 else 3, frameon=False, fontsize=9,
               bbox_to_anchor=(6 / width_px, 4 / height_px), handlelength=2.2, columnspacing=1.6)
    if empty:
        fig.text(1 - 12 / width_px, 12 / height_px, "no grasps: " + ", ".join(empty), ha="right", va="bottom",
                 fontsize=8.5, color="#666666")


def render(part, sets: list[ToolGrasps], output: str, view: str = "iso", top: int | None = 10,
           size: tuple[int, int] | None = None, notes: list[str] | None = None,
           pose: dict | None = None) -> RenderResult:
    """Draw each tool of ``sets`` in its own panel and write the PNG atomically. With ``pose`` (a
    resting pose of the grasp file; part and sets already moved by ``data.as_it_lies``) the support
    plane z = 0 is drawn under the part and grasps out of reach are faded."""
    import matplotlib

    matplotlib.use("Agg", force=True)  # no display on a cell's PC or in CI
    from matplotlib import patheffects
    from matplotlib.collections import LineCollection, PolyCollection
    from matplotlib.figure import Figure
    from matplotlib.patches import Polygon

    started = time.perf_counter()
    chosen = VIEWS[view]
    scene = _PartScene(part, chosen)
    arrow_mm = max(8.0, 0.12 * scene.diagonal)
    panels_sets = [s for s in sets if s.grasps] or sets[:1] or [None]
    empty = [s.name for s in sets if not s.grasps and s not in panels_sets]
    cols, rows, width_px, height_px = _parse_size(size, len(panels_sets))
    if width_px < 200 or height_px < 200:
        raise ValueError(f"--size {width_px}x{height_px}: at least 200 x 200 pixels")
    fig = Figure(figsize=(width_px / DPI, height_px / DPI), dpi=DPI, facecolor="white")
    header = HEADER_PX if size is None else max(24, int(HEADER_PX * height_px / 1000))
    footer = FOOTER_PX if size is None else max(24, int(FOOTER_PX * height_px / 1000))
    cell_w = width_px / cols
    cell_h = (height_px - header - footer) / rows
    halo = [patheffects.withStroke(linewidth=3, foreground="white")]
    com_xy = chosen.project(np.asarray(part.centre_of_mass, dtype=float))

    result = RenderResult(path=output, size=(width_px, height_px), view=chosen, n_triangles=scene.n_triangles)
    support = None
    if pose is not None:
        # The support plane: the part's footprint grown by a tenth of its diagonal, at z = 0.
        (bx0, by0, _), (bx1, by1, _) = part.mesh.bounds
        grow = 0.1 * scene.diagonal
        support = np.array([(bx0 - grow, by0 - grow, 0), (bx1 + grow, by0 - grow, 0), (bx1 + grow, by1 + grow, 0),
                            (bx0 - grow, by1 + grow, 0)], dtype=float)
    prepared, view_centre, view_span = _prepare(scene, chosen, panels_sets, top, arrow_mm, com_xy, support)
    for i, tool in enumerate(panels_sets):
        row, col = divmod(i, cols)
        title_h = min(TITLE_PX, 0.2 * cell_h)
        margin = 10
        x0 = col * cell_w + margin
        x1 = (col + 1) * cell_w - margin
        y0 = header + row * cell_h + title_h
        y1 = header + (row + 1) * cell_h - margin
        ax = fig.add_axes((x0 / width_px, 1 - y1 / height_px, (x1 - x0) / width_px, (y1 - y0) / height_px))
        ax.set_axis_off()

        grasps, markers, seen, shown = prepared[i]
        centre, span = view_centre, view_span.copy()
        aspect = (x1 - x0) / (y1 - y0)
        span = np.array([max(span[0], span[1] * aspect), max(span[1], span[0] / aspect)])
        xlim = (centre[0] - span[0] / 2, centre[0] + span[0] / 2)
        ylim = (centre[1] - span[1] / 2, centre[1] + span[1] / 2)
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)

        if support is not None:  # under the part: the views look down on it or along it
            ax.add_patch(Polygon(chosen.project(support), closed=True, facecolor=SUPPORT_COLOR, edgecolor="#8d96a0",
                                 lw=0.8, alpha=0.6, zorder=0.5))
        # Faces edged in their own colour: antialiasing would otherwise leave light seams between them.
        ax.add_collection(PolyCollection(scene.polygons, facecolors=scene.colors, edgecolors=scene.colors,
                                         linewidths=1.0, antialiased=True, zorder=1))
        ax.add_collection(LineCollection(scene.edges, colors=EDGE_COLOR, linewidths=0.7, zorder=2,
                                         capstyle="round"))
        # Far-side pieces are drawn below visible ones (zorder), the best grasp above the others.
        for k in range(len(markers) - 1, -1, -1):
            _draw_marker(ax, chosen, markers[k], grasps[k], seen[k], shown[k], k == 0, span, halo)
        _draw_centre_of_mass(ax, com_xy)

        n_hidden = int((~shown).sum()) if len(shown) else 0
        _panel_title(fig, tool, grasps, n_hidden, pose, x0, y0, x1, 1 - (header + row * cell_h + 6) / height_px,
                     title_h, width_px, height_px)
        result.panels.append(Panel(tool=None if tool is None else tool.name, bbox_px=(x0, y0, x1, y1),
                                   xlim=xlim, ylim=ylim, n_drawn=len(grasps), n_hidden=n_hidden))

    _header_and_legend(fig, part, view, pose, notes, empty, width_px, height_px)
    _save_atomic(fig, output)
    result.seconds = time.perf_counter() - started
    return result


def _save_atomic(fig, path: str) -> None:
    with atomic_path(path, ".png") as tmp:
        fig.savefig(tmp, dpi=DPI, format="png", facecolor="white")
