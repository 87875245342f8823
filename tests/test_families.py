"""A tool family plugs in from outside cadgrasp: a spec, a planner and a Family, registered at run time,
and the tool files, pipeline, tool selection, grasp file, viewers and simulation take it without any
other change; and no code outside ``families/`` decides anything by a family's name."""
from __future__ import annotations

import ast
import json
import re
from pathlib import Path
from typing import Literal

import jsonschema
import numpy as np
import pytest
from pydantic import Field

import cadgrasp
from cadgrasp import families
from cadgrasp.cad import shapes
from cadgrasp.export import load_schema, to_document
from cadgrasp.core.frames import matrices_from_axes, quaternions_from_matrices, tangent_frames
from cadgrasp.core.grasps import GraspSet
from cadgrasp.planning.pipeline import plan
from cadgrasp.families import loads
from cadgrasp.planning.selection import select_tools
from cadgrasp.tools import load_tools
from cadgrasp.families.spec import ToolSpec, in_part_frame, prism_corners


class MagnetDisk(ToolSpec):
    """An electromagnet: a disk that holds with its rated force on any plane face."""

    family = "magnet"
    type: Literal["magnet"] = "magnet"
    diameter_mm: float = Field(gt=0)
    rated_force_n: float = Field(gt=0)
    max_payload_kg: float | None = None

    def footprint_radius_mm(self) -> float:
        return self.diameter_mm / 2

    def thesis_specifications(self) -> dict:
        return {"name": self.name, "type": "magnet", "max_width": self.diameter_mm}

    def swept_points(self, grasps) -> np.ndarray:
        """The magnet is a 20 mm high cylinder on its face; an octagon around its disk bounds it."""
        angle = np.arange(8) * np.pi / 4
        octagon = np.column_stack([np.cos(angle), np.sin(angle)]) * self.diameter_mm / 2 / np.cos(np.pi / 8)
        return in_part_frame(grasps, prism_corners(octagon, 0.0, 20.0))


class MagnetFamily(families.Family):
    name = "magnet"
    spec = MagnetDisk

    def plan(self, ctx, tools):
        samples = ctx.samples
        x_axes, _ = tangent_frames(samples.normals)
        quaternions = quaternions_from_matrices(matrices_from_axes(x_axes, samples.normals))
        out = []
        for tool in tools:
            checks = loads.load_checks(ctx, samples.points, samples.normals, tool.rated_force_n, None,
                                        tool.max_payload_kg)
            ok = samples.planar & checks["force_ok"] & checks["payload_ok"]
            keep = np.flatnonzero(ok)
            out.append(GraspSet(tool=tool, positions=samples.points[keep], approach=samples.normals[keep],
                                quaternions=quaternions[keep], torque_nm=checks["torque_nm"][keep],
                                score=1.0 - checks["torque_ratio"][keep], face=samples.face[keep],
                                score_parts={"force_safety_factor": checks["force_safety_factor"][keep]},
                                rejected=loads.rejection_counts({"not_plane": int((~samples.planar).sum())},
                                                                 checks["payload_ok"], len(samples)),
                                n_samples=len(samples)))
        return out

    def no_geometry_reason(self, tool, part) -> str:
        return f"no plane face for the {tool.diameter_mm:g} mm magnet"

    def simulation(self, tool):
        """In the simulation the magnet is a disk that holds with its rated force where it lies flat
        (within ``MAGNET_FLATNESS_MM``) on the part: the vacuum tools' trials with that disk."""
        from cadgrasp.sim.vacuum import VacuumSimulation, VacuumTool

        return VacuumSimulation(VacuumTool(name=tool.name, shape="disk", radius_mm=tool.diameter_mm / 2,
                                           penetration_mm=MAGNET_FLATNESS_MM, rated_force_n=tool.rated_force_n))


#: How far from flat (mm) the face under the magnet may be and it still holds.
MAGNET_FLATNESS_MM = 0.1


@pytest.fixture
def magnet(tmp_path):
    families.register(MagnetFamily())
    path = tmp_path / "magnet.json"
    path.write_text(json.dumps({"name": "Magnet 30", "type": "magnet", "diameter_mm": 30, "rated_force_n": 200}))
    yield load_tools(path)
    families.unregister("magnet")


def test_a_registered_family_plans_through_the_pipeline(magnet, write_part):
    (tool,) = magnet
    assert isinstance(tool, MagnetDisk)
    result = plan(write_part(shapes.centred_box(80, 60, 40)), magnet, spacing=4.0, density=1.0)
    (grasps,) = result.grasp_sets
    # Clustered like any DBSCAN family: one grasp per face of the box, each on the face's centre line.
    approach = np.round(grasps.approach).astype(int)
    assert sorted(map(tuple, approach)) == sorted(map(tuple, np.vstack([np.eye(3), -np.eye(3)]).astype(int)))
    np.testing.assert_allclose(np.abs(grasps.positions[np.abs(approach[:, 2]) == 1, 2]), 20.0)
    selection = select_tools(result)
    assert selection["recommended"] == "Magnet 30"
    document = to_document(result, selection=selection)
    jsonschema.validate(document, load_schema())
    assert document["point_sets"]["tool_0"]["family"] == "magnet"
    assert len(document["point_sets"]["tool_0"]["points"]) == 6


def test_the_family_words_its_own_verdict(magnet, write_part):
    result = plan(write_part(shapes.sphere(20.0)), magnet, spacing=4.0, density=1.0)
    (row,) = select_tools(result)["tools"]
    assert row["verdict"] == "rejected" and row["reason"] == "no plane face for the 30 mm magnet"


def test_an_unregistered_family_is_an_unknown_tool_type(tmp_path):
    path = tmp_path / "magnet.json"
    path.write_text(json.dumps({"name": "Magnet 30", "type": "magnet", "diameter_mm": 30, "rated_force_n": 200}))
    with pytest.raises(Exception, match="unknown tool type 'magnet'"):
        load_tools(path)


def test_the_viewers_draw_the_family_from_its_shape_data(magnet, write_part, tmp_path):
    from cadgrasp.io.grasp_file import write_grasp_file
    from cadgrasp.part.model import load_part
    from cadgrasp.export.views import tool_grasps
    from cadgrasp.viewer.html import page_data
    from cadgrasp.viewer.render import grasp_marker

    path = write_part(shapes.centred_box(80, 60, 40))
    result = plan(path, magnet, spacing=4.0, density=1.0)
    grasp_file = write_grasp_file(to_document(result), str(tmp_path / "grasps.json"))
    document = json.loads(open(grasp_file).read())
    (tool,) = tool_grasps(document)
    assert tool.caption == "magnet" and tool.shape["pieces"][0]["plane"] == ["x", "y"]
    marker = grasp_marker(tool, tool.grasps[0], arrow_mm=10.0)
    radius = np.linalg.norm(marker.outlines[0] - tool.grasps[0].position, axis=1)
    np.testing.assert_allclose(radius, 15.0)  # the default drawing: a disk of the footprint radius
    data = page_data(load_part(path), document, ["tool_0"], 10, grasp_file)
    assert data["shapes"]["tool_0"] == tool.shape


def test_the_page_script_places_shapes_as_the_png_does():
    import re
    import shutil
    import subprocess
    from importlib import resources

    from cadgrasp.families import drawing
    from cadgrasp.core.frames import matrices_from_quaternions

    node = shutil.which("node")
    if node is None:
        pytest.skip("node (JavaScript) is not installed")
    script = (resources.files("cadgrasp.viewer") / "template.html").read_text(encoding="utf-8")
    script = re.findall(r"<script>(.*?)</script>", script, re.S)[-1]
    functions = re.search(r"const add = .*\n", script).group(0) + re.search(r"const xyz = .*\n", script).group(0) + \
        script[script.index("function rotation("):script.index("// --- the scene")]
    quaternion = {"x": 0.2, "y": -0.4, "z": 0.1, "w": 0.9}
    points = [{"position": {"x": 1, "y": 2, "z": 3}, "quaternion": quaternion},
              {"position": {"x": 1, "y": 2, "z": 3}, "quaternion": quaternion, "jaw_width": 30,
               "contact_a": {"x": -14, "y": 2, "z": 3.5}},
              {"position": {"x": 1, "y": 2, "z": 3}, "quaternion": quaternion,
               "cups": [{"position": {"x": -40, "y": 2, "z": 4}, "sealed": True, "load_n": 2.0},
                        {"position": {"x": 41, "y": 3, "z": 2}, "sealed": False, "load_n": 0.0}]}]
    frame = drawing.frame_of_cups(np.array([[-60, -20], [60, -20], [60, 20], [-60, 20]]),
                                  np.array([[-40, 0], [40, 0]]), np.array([10.0, 10.0]), "cups")
    shapes_ = [drawing.disk(7.5), drawing.rectangle(60, 40), drawing.two_fingers(20, 10, 40, 20), frame]
    cases = [[s, p] for s in shapes_ for p in points]
    code = (f"const arrowMM = 10;\n{functions}\nconst cases = {json.dumps(cases)};\n"
            "console.log(JSON.stringify(cases.map(([s, p]) => placeShape(s, p, false))));")
    out = json.loads(subprocess.run([node, "-e", code], capture_output=True, text=True, check=True).stdout)
    for (shape, point), js in zip(cases, out):
        position = np.array([point["position"][k] for k in "xyz"], dtype=float)
        rotation = matrices_from_quaternions([quaternion[k] for k in "xyzw"])[0]
        py = drawing.place(shape, position, rotation, point)
        assert len(js["pieces"]) == len(py["pieces"])
        for j, p in zip(js["pieces"], py["pieces"]):
            np.testing.assert_allclose(j["poly"], p["outline"], atol=1e-9)
            np.testing.assert_allclose(j["dot"], p["anchor"], atol=1e-9)
            assert (j["pad"] is None) == (p["pad"] is None)
            if j["pad"] is not None:
                np.testing.assert_allclose(j["pad"], p["pad"], atol=1e-9)
        np.testing.assert_allclose(js["arrow"][1], py["arrow"], atol=1e-9)
        assert (js["line"] is None) == (py["line"] is None)


def _simulate(path, magnet, **options):
    from cadgrasp.part.model import load_part
    from cadgrasp.trials import part_trials

    result = plan(path, magnet, spacing=4.0, density=1.0)
    document = json.loads(json.dumps(to_document(result)))
    part = load_part(path, density=1.0)
    return part_trials.simulate_document(part, document, part_trials.RunOptions(**options))


def test_a_registered_family_simulates_through_its_own_adapter(magnet, write_part):
    pytest.importorskip("pybullet")
    # 80 x 60 x 40 mm at 1 g/cm^3: 192 g, 1.88 N; the 200 N magnet holds on the centre of every face.
    rows, summary, notes, complete = _simulate(write_part(shapes.centred_box(80, 60, 40)), magnet,
                                               n_random=2, noisy=False, max_grasps=3)
    assert complete and notes == []
    (row,) = summary
    assert row["family"] == "magnet" and row["n_ours"] == 3 and row["ours_perturb_pct"] == 100.0
    ours = [r for r in rows if r["kind"] == "ours"]
    assert all(r["seal"] == "sealed" and r["holding_force_n"] == 200.0 for r in ours)
    assert all(r["coverage"] > 0.95 for r in ours)


def test_a_family_without_simulation_is_named_and_skipped(magnet, write_part, monkeypatch):
    monkeypatch.setattr(MagnetFamily, "simulation", lambda self, tool: None)
    rows, summary, notes, complete = _simulate(write_part(shapes.centred_box(80, 60, 40)), magnet, n_random=2)
    assert complete and rows == [] and summary == []
    assert len(notes) == 1 and notes[0].endswith("tool_0 (Magnet 30): no simulation for family 'magnet'")


def _family_names_in(path: Path, names: set) -> list[str]:
    """Where ``path`` has a family's name as a whole string literal (Python: a str constant; other
    files: a quoted word), as "line: name"."""
    text = path.read_text(encoding="utf-8")
    if path.suffix == ".py":
        return [f"{node.lineno}: {node.value}" for node in ast.walk(ast.parse(text))
                if isinstance(node, ast.Constant) and node.value in names]
    pattern = re.compile(r"""(["'`])(%s)\1""" % "|".join(map(re.escape, sorted(names))))
    return [f"{text.count(chr(10), 0, m.start()) + 1}: {m.group(2)}" for m in pattern.finditer(text)]


def test_no_code_outside_the_families_decides_by_a_family_name():
    root = Path(cadgrasp.__file__).parent
    names = set(families.BUILT_IN)
    catalogue = root / "tools" / "catalogue"  # the tool files name their type; that is data
    found, own = [], []
    for path in sorted(root.rglob("*")):
        if path.suffix not in (".py", ".html", ".js", ".json") or catalogue in path.parents:
            continue
        hits = [f"{path.relative_to(root)}:{hit}" for hit in _family_names_in(path, names)]
        (own if path.relative_to(root).parts[0] == "families" else found).extend(hits)
    assert found == []
    assert any(hit.startswith("families/gripper/spec.py:") for hit in own)  # the scan sees literals
