"""The grasp-file reader shared by simulate, render, view and export: schema first, one-line errors."""
from __future__ import annotations

import json

import pytest

from cadgrasp.cad import shapes
from cadgrasp.core.errors import InputError
from cadgrasp.io.grasp_file import read_grasp_file, thesis_layout

CUP = [{"name": "cup 20", "type": "suction", "diameter_mm": 20, "penetration_mm": 0.5, "rated_force_n": 30}]

#: The thesis's export layout (its appendix 1): specifications and points, nothing of cadgrasp's own.
THESIS_DOCUMENT = {
    "cad_file_path": "cads/silver_box.stp", "export_time": "Mon May 12 09:23:25 2025",
    "meta": {"mass": 2248.87, "centre_of_mass": [0.2, -0.07, -45.0],
             "matrix_of_inertia": [[4.6e8, 0, 2524.8], [0, 1.1e9, 0], [2524.8, 0, 9.2e8]]},
    "descriptions": {"units": {"length": "mm", "mass": "g", "torque": "g*mm"}},
    "point_sets": {"tool_0": {
        "specifications": {"name": "Piab piGRIP S-35", "type": "suction", "max_width": 35.0,
                           "max_penetration": 0.5, "max_torque": 61486},
        "points": {"point_0": {"position": {"x": 0.2, "y": -0.07, "z": -90.0},
                               "quaternion": {"x": 1.0, "y": 0.0, "z": 0.0, "w": 6.1e-17},
                               "max_torque": 1.66}}}},
}


@pytest.fixture(scope="module")
def planned(tmp_path_factory, cli):
    """A real grasp file of a box, written by the CLI."""
    folder = tmp_path_factory.mktemp("planned")
    part = shapes.write_step(shapes.centred_box(60, 40, 20), str(folder / "box.step"))
    tools = folder / "cup.json"
    tools.write_text(json.dumps(CUP))
    out = folder / "box_grasps.json"
    result = cli("plan", part, "--tools", tools, "-o", out, "--density", "1", "--quiet")
    assert result.returncode == 0, result.stderr
    return part, out


def write(tmp_path, document, name="grasps.json"):
    path = tmp_path / name
    path.write_text(json.dumps(document) if not isinstance(document, str) else document)
    return str(path)


def test_a_planned_file_reads_and_carries_its_tools(planned):
    _, path = planned
    document = read_grasp_file(path, need_tools=True)
    assert document["point_sets"]["tool_0"]["tool"]["diameter_mm"] == 20
    assert not thesis_layout(document)


@pytest.mark.parametrize("text, expected", [
    ('{"schema_version": "1.0", ', "is not valid JSON"),
    ("\xff\xfe", "is not valid JSON"),
])
def test_unreadable_files_are_one_line_errors(tmp_path, text, expected):
    with pytest.raises(InputError) as error:
        read_grasp_file(write(tmp_path, text))
    assert expected in str(error.value) and "\n" not in str(error.value)


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(InputError, match="grasp file not found"):
        read_grasp_file(str(tmp_path / "nope.json"))
    with pytest.raises(InputError, match="is a folder, not a grasp file"):
        read_grasp_file(str(tmp_path))


def test_schema_error_names_the_json_path(planned, tmp_path):
    document = json.loads(planned[1].read_text())
    document["point_sets"]["tool_0"]["points"]["point_0"]["score"] = "high"
    with pytest.raises(InputError, match=r"not a cadgrasp grasp file: \$\.point_sets\.tool_0\.points\.point_0"
                                         r"\.score: 'high' is not of type 'number'"):
        read_grasp_file(write(tmp_path, document))


def test_thesis_layout_is_refused_saying_what_is_missing(tmp_path):
    assert thesis_layout(THESIS_DOCUMENT)
    with pytest.raises(InputError) as error:
        read_grasp_file(write(tmp_path, THESIS_DOCUMENT))
    message = str(error.value)
    assert "thesis's own layout" in message and "no native `tool` block" in message and "\n" not in message


def test_a_point_set_without_its_tool_block_cannot_be_simulated(planned, tmp_path):
    document = json.loads(planned[1].read_text())
    del document["point_sets"]["tool_0"]["tool"]
    path = write(tmp_path, document)
    assert read_grasp_file(path)["point_sets"]["tool_0"]["tool_name"] == "cup 20"  # drawing needs no tool block
    with pytest.raises(InputError, match=r"point set tool_0 has no native `tool` block .* which a simulation needs"):
        read_grasp_file(path, need_tools=True)


@pytest.mark.parametrize("command", ["simulate", "render", "view", "export"])
def test_every_command_refuses_a_thesis_layout_file_with_one_line(planned, tmp_path, command, cli):
    part, _ = planned
    path = write(tmp_path, THESIS_DOCUMENT, "thesis.json")
    args = {"simulate": ["simulate", part, path, "--random", "0"],
            "render": ["render", part, path, "-o", str(tmp_path / "x.png")],
            "view": ["view", part, path, "-o", str(tmp_path / "x.html")],
            "export": ["export", path, "-f", "csv", "-o", str(tmp_path / "x.csv")]}[command]
    result = cli(*args)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "thesis's own layout" in lines[0], result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["thesis.json"]
