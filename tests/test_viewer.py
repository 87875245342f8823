"""The viewers: the PNG shows each grasp where it projects, the HTML page carries the data, bad files exit 2."""
import json
import re
import subprocess

import numpy as np
import pytest
import trimesh
from matplotlib.colors import to_rgb
from PIL import Image

from cadgrasp.cad import shapes
from cadgrasp.part.model import load_part
from cadgrasp.viewer import render as render_module
from cadgrasp.io.grasp_file import read_grasp_file
from cadgrasp.export.views import tool_grasps
from cadgrasp.viewer.data import decimate
from cadgrasp.viewer.html import decode_mesh, read_page_data

CUP = {"name": "cup 15", "type": "suction", "diameter_mm": 15, "penetration_mm": 0.5, "rated_torque_nm": 0.5}


@pytest.fixture(scope="module")
def planned(tmp_path_factory, cli):
    """A 80 x 60 x 40 box centred on the origin and its grasps: one cup at the middle of each face."""
    folder = tmp_path_factory.mktemp("viewer")
    part = shapes.write_step(shapes.centred_box(80, 60, 40), str(folder / "box.step"), "MM")
    tools = folder / "cup.json"
    tools.write_text(json.dumps([CUP]))
    grasps = folder / "box_grasps.json"
    result = cli("plan", part, "--tools", tools, "-o", grasps, "--density", "1.0", "--spacing", "2", "--quiet")
    assert result.returncode == 0, result.stderr
    return folder, part, grasps


def _iso_screen(point):
    """The iso view worked out by hand: camera on (1, -1, 1), +X+Y to the right, so
    right = (1, 1, 0) / sqrt 2 and up = toward x right = (-1, 1, 2) / sqrt 6."""
    right = np.array([1.0, 1.0, 0.0]) / np.sqrt(2)
    up = np.array([-1.0, 1.0, 2.0]) / np.sqrt(6)
    return float(point @ right), float(point @ up)


def _has_colour_near(pixels, xy, colours, radius=3, tolerance=12):
    col, row = int(round(xy[0])), int(round(xy[1]))
    patch = pixels[row - radius:row + radius + 1, col - radius:col + radius + 1, :3].astype(int)
    return any((np.abs(patch - np.array(c)).max(axis=2) <= tolerance).any() for c in colours)


def test_render_draws_each_grasp_where_it_projects(planned, tmp_path):
    _, part_path, grasps = planned
    part = load_part(part_path)
    sets = tool_grasps(read_grasp_file(str(grasps)))
    out = tmp_path / "box.png"
    result = render_module.render(part, sets, str(out), view="iso", size=(900, 760))
    image = Image.open(out)
    assert image.size == (900, 760) and result.size == (900, 760)
    pixels = np.asarray(image.convert("RGB"))
    colours = [tuple(round(255 * v) for v in to_rgb(c)) for c in (render_module.MARKER_COLOR,
                                                                   render_module.BEST_COLOR)]
    (panel,) = result.panels
    grasp_list = sets[0].grasps
    assert len(grasp_list) == 6
    toward = np.array([1.0, -1.0, 1.0]) / np.sqrt(3)
    seen = hidden = 0
    for grasp in grasp_list:
        xy = panel.pixel(_iso_screen(grasp.position))
        if grasp.approach @ toward > 0:  # +X, -Y and +Z faces face the camera: solid marker colour
            assert _has_colour_near(pixels, xy, colours), (grasp.position, xy)
            seen += 1
        else:  # the far faces' markers are drawn faded: never the full marker colour there
            assert not _has_colour_near(pixels, xy, colours, radius=2), (grasp.position, xy)
            hidden += 1
    assert (seen, hidden) == (3, 3) and panel.n_hidden == 3
    # and the part itself is there: the grey-blue of the mesh at the projected centre of the top face
    col, row = panel.pixel(_iso_screen(np.array([30.0, -20.0, 20.0])))  # clear of every marker
    top = pixels[int(row), int(col)].astype(int)
    assert top[2] > top[0] + 10  # bluish grey, not white background or the marker


@pytest.mark.slow
def test_render_command_views_and_tool_choice(planned, tmp_path, cli):
    _, part_path, grasps = planned
    out = tmp_path / "top.png"
    result = cli("render", part_path, grasps, "-o", out, "--view", "top", "--tool", "cup 15", "--top", "3")
    assert result.returncode == 0, result.stderr
    width, height = Image.open(out).size
    assert (width, height) == (render_module.PANEL_PX[0], render_module.HEADER_PX + render_module.PANEL_PX[1]
                               + render_module.FOOTER_PX)
    assert "cup 15 3" in result.stdout  # three grasps drawn
    bad = cli("render", part_path, grasps, "-o", tmp_path / "x.png", "--tool", "no such tool")
    assert bad.returncode == 2 and "no such tool" in bad.stderr and not (tmp_path / "x.png").exists()


def test_view_embeds_mesh_and_grasps(planned, tmp_path, cli):
    _, part_path, grasps = planned
    out = tmp_path / "box.html"
    result = cli("view", part_path, grasps, "-o", out)
    assert result.returncode == 0, result.stderr
    html = out.read_text(encoding="utf-8")
    # Offline: nothing is loaded from anywhere (the only URL, three.js's XHTML namespace, is a name).
    assert "<script src" not in html and "<link" not in html
    assert set(re.findall(r"https?://[^\"' )]*", html)) <= {"http://www.w3.org/1999/xhtml"}
    data = read_page_data(html)
    vertices, faces = decode_mesh(data)
    part = load_part(part_path)
    assert len(vertices) == data["mesh"]["n_vertices"] == len(part.mesh.vertices)  # a box: not decimated
    assert len(faces) == data["mesh"]["n_triangles"] == len(part.mesh.faces)
    np.testing.assert_allclose(vertices, part.mesh.vertices, atol=1e-4)
    original = json.loads(grasps.read_text())
    assert data["grasps"] == original
    for key, entry in original["point_sets"].items():
        for point_key, point in entry["points"].items():
            assert data["grasps"]["point_sets"][key]["points"][point_key]["position"] == point["position"]
    assert data["tools"] == ["tool_0"]
    np.testing.assert_allclose(data["part"]["centre_of_mass"], [0, 0, 0], atol=1e-6)


def test_decimation_keeps_a_budget_deterministically():
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=50)  # 20480 triangles
    v1, f1 = decimate(sphere.vertices, sphere.faces, 2000)
    v2, f2 = decimate(sphere.vertices, sphere.faces, 2000)
    assert 1000 < len(f1) <= 2000
    np.testing.assert_array_equal(f1, f2)
    np.testing.assert_array_equal(v1, v2)
    radii = np.linalg.norm(v1, axis=1)
    assert radii.min() > 45 and radii.max() <= 50 + 1e-9  # still the sphere, not a blob
    assert f1.max() < len(v1)


def _one_line_exit_2(result, *words):
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    for word in words:
        assert word in lines[0]


class _InProcess:
    """``cadgrasp ARGS`` run through ``cli.main`` in this process (no interpreter start-up per call)."""

    def __init__(self, capsys):
        self.capsys = capsys

    def __call__(self, *args):
        from cadgrasp.cli.main import main

        self.capsys.readouterr()
        code = main([str(a) for a in args])
        captured = self.capsys.readouterr()
        return subprocess.CompletedProcess(args, code, captured.out, captured.err)


def test_bad_grasp_files_exit_2_and_a_renamed_part_only_warns(planned, tmp_path, capsys, cli):
    run = _InProcess(capsys)
    folder, part_path, grasps = planned
    out = tmp_path / "out.png"
    broken = tmp_path / "broken.json"
    broken.write_text('{"schema_version": "1.0", ')
    _one_line_exit_2(cli("render", part_path, broken, "-o", out), "broken.json", "not valid JSON")
    document = json.loads(grasps.read_text())
    del document["point_sets"]["tool_0"]["points"]["point_0"]["rank"]
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps(document))
    _one_line_exit_2(cli("view", part_path, wrong, "-o", tmp_path / "out.html"), "wrong.json",
                     "$.point_sets.tool_0.points.point_0", "rank")
    _one_line_exit_2(cli("render", part_path, tmp_path / "missing.json", "-o", out), "missing.json")
    assert not out.exists() and not (tmp_path / "out.html").exists()

    renamed = tmp_path / "other_name.step"
    renamed.write_bytes(open(part_path, "rb").read())
    result = cli("render", renamed, grasps, "-o", out, "--quiet")
    assert result.returncode == 0, result.stderr
    assert "warning:" in result.stderr and "box.step" in result.stderr and out.exists()


GRIPPER = {"name": "gripper 100", "type": "gripper", "max_opening_mm": 100, "finger_width_mm": 20,
           "finger_depth_mm": 45, "grip_force_n": 150}


def test_ten_gripper_grasps_read_at_a_glance_and_captions_fit_their_panels(tmp_path):
    """Two narrow panels: every caption line fits its panel (wrapped, a long name shortened with an
    ellipsis); a gripper's best three grasps are drawn with fingers, the next seven as their
    contacts and closing line."""
    from cadgrasp.planning.pipeline import plan_document
    from cadgrasp.tools.loader import parse_tools

    path = shapes.write_step(shapes.centred_box(80, 60, 40), str(tmp_path / "box.step"), "MM")
    long_cup = {**CUP, "name": "A suction cup whose catalogue name is far too long for its panel"}
    result, _, document = plan_document(path, parse_tools([long_cup, GRIPPER], "tools"), spacing=4.0, density=1.0)
    sets = tool_grasps(document)
    out = tmp_path / "narrow.png"
    drawn = render_module.render(result.part, sets, str(out), size=(760, 420))
    cup, jaws = drawn.panels
    for panel in drawn.panels:
        room = panel.bbox_px[2] - panel.bbox_px[0]
        name, *caption = panel.captions
        assert render_module._text_px(name, 12.5, bold=True) <= room
        assert caption and all(render_module._text_px(line, 9.5) <= room for line in caption)
    assert cup.captions[0].endswith("\u2026") and long_cup["name"].startswith(cup.captions[0][:-1])
    assert any("best score" in line for line in jaws.captions)  # wrapped, not cut off
    assert (jaws.n_drawn, jaws.n_brief) == (10, 10 - render_module.FULL_SHAPES) and cup.n_brief == 0
    brief = render_module.grasp_marker(sets[1], sets[1].grasps[5], 10.0, brief=True)
    assert brief.outlines == [] and brief.arrow is None and len(brief.dots) == 2
    contacts = [[sets[1].grasps[5].raw[k][c] for c in "xyz"] for k in ("contact_a", "contact_b")]
    np.testing.assert_allclose(brief.lines[0], contacts)  # the closing line joins the contacts


def test_fit_lines_breaks_between_pieces_and_shortens_what_cannot_fit():
    lines = render_module.fit_lines(["gripper, stroke 0-140 mm", "123 grasps, best 10 shown", "best score 0.970"],
                                    380, 9.5)
    assert lines == ["gripper, stroke 0-140 mm  \u00b7  123 grasps, best 10 shown", "best score 0.970"]
    narrow = render_module.fit_lines(["gripper, stroke 0-140 mm", "123 grasps, best 10 shown", "best score 0.970"],
                                     330, 9.5)
    assert narrow == ["gripper, stroke 0-140 mm", "123 grasps, best 10 shown  \u00b7  best score 0.970"]
    assert render_module.fit_lines(["x" * 400], 200, 9.5)[0].endswith("\u2026")


def test_view_page_draws_the_part_and_markers_in_chromium_and_a_click_shows_details(planned, tmp_path, cli):
    """The page in headless Chromium (skipped without one): three.js draws the lit part and the
    grasp markers; clicking a marker selects it and its details show its robot targets."""
    from browser import chromium_page, colour_share, hex_rgb

    _, part_path, grasps = planned
    page_path = tmp_path / "box.html"
    assert cli("view", part_path, grasps, "-o", page_path, "--quiet").returncode == 0
    with chromium_page(page_path.as_uri()) as page:
        page.wait_for("window.cadgraspView !== undefined")
        if not page.evaluate("window.cadgraspView.ready"):
            pytest.skip("this chromium gives pages no WebGL")
        assert page.evaluate("window.cadgraspView.revision") == "187"
        shot = tmp_path / "page.png"
        page.screenshot(shot)
        assert colour_share(shot, (156, 168, 184), tolerance=45) > 0.02   # the part, lit grey-blue
        assert colour_share(shot, hex_rgb(render_module.MARKER_COLOR), tolerance=30) > 2e-5  # a marker
        document = json.loads(grasps.read_text())
        top = next(k for k, p in document["point_sets"]["tool_0"]["points"].items() if p["normal"]["z"] > 0.99)
        x, y, _ = page.evaluate(f"window.cadgraspView.screenOf('tool_0.{top}')")
        page.click(x, y)
        assert page.evaluate("window.cadgraspView.selected()") == f"tool_0.{top}"
        details = page.evaluate("document.getElementById('details').innerText")
        tcp = document["point_sets"]["tool_0"]["points"][top]["tcp"]["position"]
        assert f"tcp mm\t{tcp['x']:g}, {tcp['y']:g}, {tcp['z']:g}" in details
        assert "pre_grasp mm" in details and "retreat mm" in details and "\u2013, \u2013" not in details
        page.click(5, 400)  # nothing there: the selection is cleared
        assert page.evaluate("window.cadgraspView.selected()") is None
