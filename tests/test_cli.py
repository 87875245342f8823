"""The command line: output document, JSON Schema, and one-line errors with exit code 2."""
import json

import jsonschema
import numpy as np
import pytest

from cadgrasp.cad import shapes
from cadgrasp.export import load_schema

CUPS = [{"name": "cup 15", "type": "suction", "diameter_mm": 15, "penetration_mm": 0.5, "rated_torque_nm": 0.5},
        {"name": "cup 45", "type": "suction", "diameter_mm": 45, "penetration_mm": 0.5}]


@pytest.fixture
def tools_file(tmp_path):
    path = tmp_path / "cups.json"
    path.write_text(json.dumps(CUPS))
    return path


def test_plan_writes_a_valid_thesis_compatible_document(write_part, tools_file, tmp_path, cli):
    part = write_part(shapes.centred_box(80, 60, 40))
    out = tmp_path / "grasps.json"
    result = cli("plan", part, "--tools", tools_file, "-o", out, "--density", "1.0", "--spacing", "2")
    assert result.returncode == 0, result.stderr
    doc = json.loads(out.read_text())
    jsonschema.validate(doc, load_schema())
    assert doc["meta"]["descriptions"]["units"] == {**doc["meta"]["descriptions"]["units"], "length": "mm",
                                                    "mass": "g", "torque": "g*mm"}
    assert doc["meta"]["mass"] == pytest.approx(80 * 60 * 40 * 1e-3)
    small, large = doc["point_sets"]["tool_0"], doc["point_sets"]["tool_1"]
    assert small["tool_name"] == "cup 15" and small["specifications"]["max_width"] == 15
    assert small["specifications"]["max_torque"] == pytest.approx(0.5 * 1e6 / 9.80665)
    assert len(small["points"]) == 6
    assert len(large["points"]) == 2  # only the two 80 x 60 faces are wider than 45 mm
    for point in small["points"].values():
        n = np.array([point["normal"][k] for k in "xyz"])
        q = np.array([point["quaternion"][k] for k in "xyzw"])
        x, y, z, w = q
        tool_z = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
        np.testing.assert_allclose(tool_z, n, atol=1e-9)  # the quaternion takes tool +Z onto the normal
        if n[2] > 0.99:
            np.testing.assert_allclose(q, [0, 0, 0, 1], atol=1e-12)
        if n[2] < -0.99:
            np.testing.assert_allclose(q, [1, 0, 0, 0], atol=1e-12)


def test_default_output_path_and_catalogue(write_part, cli):
    part = write_part(shapes.centred_box(120, 100, 30), "plate")
    result = cli("plan", part, "--material", "aluminium", "--quiet")
    assert result.returncode == 0, result.stderr
    doc = json.loads(open(part[:-5] + "_grasps.json").read())
    jsonschema.validate(doc, load_schema())
    assert "Piab piGRIP S-50" in {s["tool_name"] for s in doc["point_sets"].values()}


def _assert_clean_error(result, out, *words):
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr
    for word in words:
        assert word in lines[0]
    assert not out.exists()


@pytest.mark.slow
def test_bad_inputs_exit_2_with_one_line(tmp_path, write_part, tools_file, cli):
    out = tmp_path / "out.json"
    _assert_clean_error(cli("plan", tmp_path / "missing.step", "-o", out), out, "missing.step", "not found")
    (tmp_path / "empty.step").write_bytes(b"")
    _assert_clean_error(cli("plan", tmp_path / "empty.step", "-o", out), out, "empty")
    (tmp_path / "c.stp").write_text("ISO-10303-21;\nHEADER;\nENDSEC;\nDATA;\n#1=JUNK(;\nENDSEC;\n")
    _assert_clean_error(cli("plan", tmp_path / "c.stp", "-o", out), out, "c.stp")
    surface = write_part(shapes.planar_face([(0, 0), (10, 0), (0, 10)]), "surface")
    _assert_clean_error(cli("plan", surface, "-o", out), out, "no solid")
    box = write_part(shapes.box(10, 10, 10), "box")
    bad_tools = tmp_path / "bad.json"
    bad_tools.write_text('[{"name": "c", "type": "suction", "diameter_mm": "big", "penetration_mm": 1}]')
    _assert_clean_error(cli("plan", box, "--tools", bad_tools, "-o", out), out, "bad.json", "$[0].diameter_mm")
    _assert_clean_error(cli("plan", box, "--tools", tmp_path / "none.json", "-o", out), out, "not found")
    _assert_clean_error(cli("plan", box, "--spacing", "-1", "-o", out), out, "spacing")
    _assert_clean_error(cli("plan", box, "-o", tmp_path / "no" / "dir" / "x.json"), tmp_path / "no", "folder")


def test_tools_command_lists_catalogue(cli):
    result = cli("tools", "--json")
    assert result.returncode == 0
    names = [t["name"] for t in json.loads(result.stdout)]
    assert "Piab piGRIP S-15" in names


@pytest.mark.parametrize("argv, prog, hint", [
    (["plan", "part.step", "--materail", "aluminium"], "cadgrasp plan", "did you mean --material?"),
    (["plan", "part.step", "--poses", "stabel"], "cadgrasp plan", "did you mean stable?"),
    (["tools", "--jsno"], "cadgrasp tools", "did you mean --json?"),
    (["simulate", "g.json", "--lift-nm=30"], "cadgrasp simulate", "did you mean --lift-mm?"),
    (["plna", "part.step"], "cadgrasp", "did you mean plan?"),
])
def test_a_misspelt_word_is_reported_by_its_sub_command_with_the_closest_word(capsys, argv, prog, hint):
    from cadgrasp.cli.main import build_parser

    with pytest.raises(SystemExit) as exit_:
        build_parser().parse_args(argv)
    assert exit_.value.code == 2
    usage, error = capsys.readouterr().err.splitlines()
    assert usage.startswith(f"usage: {prog} [options]") and error.startswith(f"{prog}: error: ")
    assert error.endswith(hint)


def test_an_option_far_from_every_known_one_gets_no_hint(capsys):
    from cadgrasp.cli.main import build_parser

    with pytest.raises(SystemExit):
        build_parser().parse_args(["plan", "part.step", "--zzzzzz"])
    assert capsys.readouterr().err.splitlines()[-1] == "cadgrasp plan: error: unrecognized arguments: --zzzzzz"


def test_misspelt_option_from_the_command_line(tmp_path, cli):
    result = cli("plan", tmp_path / "part.step", "--materail", "aluminium")
    assert result.returncode == 2 and not list(tmp_path.iterdir())
    assert result.stderr.splitlines()[-1].endswith("did you mean --material?")
    assert result.stderr.startswith("usage: cadgrasp plan ")


def test_every_option_of_every_command_is_in_docs_cli():
    """docs/cli.md is the reference: each sub-command has a section naming every one of its options."""
    import argparse
    import re
    from pathlib import Path

    from cadgrasp.cli.main import build_parser

    text = (Path(__file__).resolve().parents[1] / "docs" / "cli.md").read_text(encoding="utf-8")
    sections = dict(re.findall(r"^## ([^\n]+)\n(.*?)(?=^## |\Z)", text, flags=re.M | re.S))
    subparsers = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    missing = []
    for name, parser in subparsers.choices.items():
        shown = "".join(body for title, body in sections.items() if re.search(rf"\b{name}\b", title))
        if not shown:
            missing.append(f"{name}: no '## {name}' section")
            continue
        shown += sections["plan"] if name == "batch" else ""  # batch names plan's options
        for action in parser._actions:
            names = [o for o in action.option_strings if o not in ("-h", "--help")]
            if names and not any(f"`{o}" in shown for o in names):
                missing.append(f"{name} {names[-1]}")
    assert not missing, f"docs/cli.md lacks: {', '.join(missing)}"


LONG_NAMES = [{"name": "Vendor X bellows cup 15 mm", "type": "suction", "diameter_mm": 15, "penetration_mm": 0.5,
               "rated_force_n": 0.5},
              {"name": "Vendor X bellows cup 45 mm", "type": "suction", "diameter_mm": 45, "penetration_mm": 0.5},
              {"name": "Vendor Y parallel gripper 100", "type": "gripper", "max_opening_mm": 100,
               "finger_width_mm": 20, "finger_depth_mm": 40, "grip_force_n": 100}]


@pytest.fixture(scope="module")
def planned_box(tmp_path_factory):
    from cadgrasp.planning.pipeline import plan_document
    from cadgrasp.tools.loader import parse_tools

    path = shapes.write_step(shapes.centred_box(80, 60, 40), str(tmp_path_factory.mktemp("box") / "box.step"), "MM")
    return plan_document(path, parse_tools(LONG_NAMES, "tools"), spacing=4.0, density=1.0)


def _printed(planned_box, width, wide=None):
    import io

    from rich.console import Console

    from cadgrasp.cli.summary import print_summary

    result, selection, document = planned_box
    buffer = io.StringIO()
    print_summary(result, "box_grasps.json", selection, document, Console(file=buffer, width=width), wide=wide)
    return buffer.getvalue().splitlines()


def test_plan_summary_fits_80_columns_with_whole_tool_names_and_reasons_below(planned_box):
    lines = _printed(planned_box, 80)
    assert max(map(len, lines)) <= 80
    for tool in LONG_NAMES:  # each table row holds the whole name on one line
        assert sum(f"│ {tool['name']} " in line for line in lines) == 2
    rejected = [line for line in lines if line.startswith("  Vendor X bellows cup 15 mm: rejected, force: ")]
    assert len(rejected) == 1  # the verdict's reason, below the table
    assert len(lines) < 45


def test_plan_summary_wide_layout_has_every_column(planned_box):
    lines = _printed(planned_box, 160)
    assert any("rejected (samples)" in line for line in lines)
    assert any("rejected: " in line and "│" in line for line in lines)
    assert _printed(planned_box, 80, wide=True) != _printed(planned_box, 80)


def test_printed_numbers_have_no_round_off(planned_box):
    """A zero peel torque (a cup centred over the centre of mass) prints as 0, not 2e-17."""
    text = "\n".join(_printed(planned_box, 80))
    assert "e-1" not in text and "-0 " not in text and "-0.0" not in text


@pytest.mark.parametrize("command, default", [("plan", "default: 7.85, steel"),
                                              ("simulate", "default: the density the grasp file was planned with"),
                                              ("render", "default: the density the grasp file was planned with"),
                                              ("view", "default: the density the grasp file was planned with")])
def test_density_help_says_what_the_default_really_is(command, default):
    import argparse

    from cadgrasp.cli.main import build_parser

    subparsers = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    (density,) = [a for a in subparsers.choices[command]._actions if "--density" in a.option_strings]
    assert density.help.startswith(f"material density in g/cm^3 ({default}")
