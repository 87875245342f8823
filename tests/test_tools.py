"""Tool files: thesis template, native format, lists, folders, and errors with JSON paths."""
import json
from pathlib import Path

import pytest

from cadgrasp.core.errors import InputError
from cadgrasp.families.suction.spec import SuctionCup
from cadgrasp.tools import builtin_catalogue, load_tools
from cadgrasp.tools.loader import parse_tool

from conftest import SHARED_CAD

THESIS_CUP = {
    "name": "Piab piGRIP S-15", "type": "suction",
    "specification": {
        "end_effector": {"type": "circular", "dimensions": {"diameter": 15}},
        "max_load": {"max_payload": 0.87, "max_force": 8.5, "max_torque": 0.0638},
        "max_distances": {"min_reach": 0, "max_reach": 215, "max_height_diff": 0.5},
    },
}


def write(tmp_path, data, name="tools.json"):
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return str(path)


def test_thesis_template_cup(tmp_path):
    (tool,) = load_tools(write(tmp_path, THESIS_CUP))
    assert isinstance(tool, SuctionCup)
    assert (tool.diameter_mm, tool.penetration_mm, tool.rated_force_n, tool.rated_torque_nm) == (15, 0.5, 8.5, 0.0638)
    assert tool.max_payload_kg == 0.87 and tool.reach_mm == 215
    # Export keeps the thesis's torque unit: 0.0638 N*m = 6505.8 g*mm.
    assert tool.thesis_specifications()["max_torque"] == pytest.approx(0.0638 * 1e6 / 9.80665)


def test_false_means_not_rated(tmp_path):
    entry = json.loads(json.dumps(THESIS_CUP))
    entry["specification"]["max_load"].update(max_force=False, max_torque=False)
    (tool,) = load_tools(write(tmp_path, entry))
    assert tool.rated_force_n is None and tool.rated_torque_nm is None


def test_native_list_and_folder(tmp_path):
    native = {"name": "cup 20", "type": "suction", "diameter_mm": 20, "penetration_mm": 1.0}
    assert [t.name for t in load_tools(write(tmp_path, [native, THESIS_CUP]))] == ["cup 20", "Piab piGRIP S-15"]
    folder = tmp_path / "folder"
    folder.mkdir()
    write(folder, THESIS_CUP, "b.json")
    write(folder, native, "a.json")
    assert [t.name for t in load_tools(str(folder))] == ["cup 20", "Piab piGRIP S-15"]


def test_every_problem_reported_with_its_path(tmp_path):
    bad_template = json.loads(json.dumps(THESIS_CUP))
    bad_template["specification"]["max_load"]["max_force"] = "lots"
    del bad_template["specification"]["max_distances"]["max_height_diff"]
    bad_native = {"name": "x", "type": "suction", "diameter_mm": -3, "penetration_mm": 0.5, "colour": "red"}
    with pytest.raises(InputError) as info:
        load_tools(write(tmp_path, [bad_template, bad_native, {"name": "y", "type": "teleporter"}]))
    message = str(info.value)
    assert "\n" not in message
    assert "$[0].specification.max_load.max_force" in message
    assert "$[1].diameter_mm" in message and "$[1].colour" in message
    assert "$[2].type" in message and "teleporter" in message


def test_missing_template_field_named(tmp_path):
    entry = json.loads(json.dumps(THESIS_CUP))
    del entry["specification"]["max_distances"]["max_height_diff"]
    with pytest.raises(InputError, match=r"\$\.specification\.max_distances\.max_height_diff"):
        load_tools(write(tmp_path, entry))


@pytest.mark.parametrize("content, expected", [
    ("{not json", "not valid JSON"), ("[]", "empty list"), ("42", "JSON object"),
])
def test_malformed_files(tmp_path, content, expected):
    path = tmp_path / "t.json"
    path.write_text(content)
    with pytest.raises(InputError, match=expected):
        load_tools(str(path))


def test_missing_file_and_duplicates(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_tools(str(tmp_path / "nope.json"))
    with pytest.raises(InputError, match="unique"):
        load_tools(write(tmp_path, [THESIS_CUP, THESIS_CUP]))


def test_catalogue_has_the_piab_cups():
    names = {t.name for t in builtin_catalogue()}
    assert {"Piab piGRIP S-15", "Piab piGRIP S-25", "Piab piGRIP S-35", "Piab piGRIP S-50"} <= names


@pytest.mark.skipif(not (SHARED_CAD.parent / "tool-template-example.json").exists(), reason="shared absent")
def test_shared_template_cup_entry_parses():
    data = json.loads((SHARED_CAD.parent / "tool-template-example.json").read_text())
    from cadgrasp.tools.loader import parse_tool
    cup = parse_tool(data[0])
    assert cup.diameter_mm == 15 and cup.penetration_mm == 0.5


THESIS_FOLDER = Path(__file__).resolve().parent / "data" / "thesis_tools"


def test_template_typo_is_named_with_the_closest_known_key(tmp_path):
    """A misspelt rating must not silently become 'not rated'."""
    entry = json.loads(json.dumps(THESIS_CUP))
    entry["specification"]["max_load"]["max_forse"] = entry["specification"]["max_load"].pop("max_force")
    entry["specification"]["max_distances"]["max_heigth_diff"] = \
        entry["specification"]["max_distances"].pop("max_height_diff")
    with pytest.raises(InputError) as error:
        load_tools(write(tmp_path, [entry]))
    message = str(error.value)
    assert "$[0].specification.max_load.max_forse: unknown field; did you mean `max_force`?" in message
    assert "$[0].specification.max_distances.max_heigth_diff: unknown field; did you mean `max_height_diff`?" \
        in message
    assert "required" not in message  # the typo is reported, not the field it hides


def test_unknown_key_far_from_any_known_one_has_no_suggestion(tmp_path):
    entry = dict(THESIS_CUP, colour="red")
    with pytest.raises(InputError, match=r"\$\[0\]\.colour: unknown field(;|$)") as error:
        load_tools(write(tmp_path, [entry]))
    assert "did you mean" not in str(error.value)


def test_native_typo_is_named_too(tmp_path):
    tool = {"name": "c", "type": "suction", "diameter_mm": 20, "penetration_mm": 1, "rated_forse_n": 5}
    with pytest.raises(InputError, match=r"\$\.rated_forse_n: unknown field; did you mean `rated_force_n`\?"):
        load_tools(write(tmp_path, tool))


def test_thesis_folder_loads_as_it_is_and_skips_the_template_with_a_warning():
    warnings = []
    tools = load_tools(THESIS_FOLDER, warn=warnings.append)
    assert sorted(t.type for t in tools) == ["gripper", "sponge", "suction"]
    foam = next(t for t in tools if t.type == "sponge")
    assert foam.min_coverage == 0.5 and foam.penetration_mm == 20
    assert len(warnings) == 1 and "example_tool.json: skipped" in warnings[0] and "\n" not in warnings[0]


def test_the_template_alone_is_an_error():
    with pytest.raises(InputError, match="example_tool.json: is the tool-file template itself"):
        load_tools(THESIS_FOLDER / "example_tool.json")


def test_folder_of_only_the_template_is_an_error(tmp_path):
    (tmp_path / "example_tool.json").write_text((THESIS_FOLDER / "example_tool.json").read_text())
    with pytest.raises(InputError, match="no tools"):
        load_tools(tmp_path, warn=lambda message: None)


def test_a_template_with_one_number_is_a_tool_file_and_its_errors_are_reported(tmp_path):
    """Only an all-description file is the template; one filled-in value makes it a (bad) tool."""
    data = json.loads((THESIS_FOLDER / "example_tool.json").read_text())
    data["specification"]["end_effector"]["dimensions"]["diameter"] = 15
    with pytest.raises(InputError, match="unknown tool type"):
        load_tools(write(tmp_path, data))


def test_cli_thesis_folder_warns_once_and_lists_three_tools(cli):
    run = cli("tools", "--file", THESIS_FOLDER, "--json")
    assert run.returncode == 0, run.stderr
    assert len(json.loads(run.stdout)) == 3
    assert run.stderr.count("\n") == 1 and run.stderr.startswith("cadgrasp: warning: ")


@pytest.mark.parametrize("kind", ["suction", "sponge", "gripper"])
def test_every_key_of_the_thesis_template_is_accepted_by_every_family(tmp_path, kind):
    """The thesis's template lists every key for every tool; filled in, none of them is 'unknown'."""
    data = json.loads((THESIS_FOLDER / "example_tool.json").read_text())

    def fill(node):
        for key, value in node.items():
            if isinstance(value, dict):
                fill(value)
            else:
                node[key] = {"min_coverage": 0.5, "max_height_diff": 0.5, "min_stroke": 0.0}.get(key, 20.0)
    fill(data["specification"])
    data.update(name=f"every key {kind}", type=kind)
    data["specification"]["end_effector"]["type"] = "circular" if kind == "suction" else "rectangular"
    (tool,) = load_tools(write(tmp_path, data))
    assert tool.type == kind


def test_thesis_tool_files_carry_source_and_keep_it():
    """Every tool file of the thesis carries a top-level ``source`` (the vendor's page)."""
    tools = load_tools(THESIS_FOLDER, warn=lambda message: None)
    for tool in tools:
        entry = json.loads(next(p for p in THESIS_FOLDER.glob("*.json")
                                if json.loads(p.read_text())["name"] == tool.name).read_text())
        assert tool.source == entry["source"] and tool.source.startswith("https://")
        assert tool.model_dump(mode="json")["source"] == entry["source"]


@pytest.mark.parametrize("native", [True, False], ids=["native", "template"])
def test_free_text_keys_are_kept_and_absent_ones_left_out(tmp_path, native):
    text = {"source": "https://example.com/cup", "description": "bellows cup, NBR", "notes": "figures at 60 kPa",
            "part_number": "0101234"}
    base = ({"name": "cup 20", "type": "suction", "diameter_mm": 20, "penetration_mm": 1.0} if native
            else json.loads(json.dumps(THESIS_CUP)))
    (tool,) = load_tools(write(tmp_path, {**base, **text}))
    block = tool.model_dump(mode="json")
    assert {key: block[key] for key in text} == text
    assert type(tool).model_validate(block) == tool  # the grasp file's block reads back
    (bare,) = load_tools(write(tmp_path, base, "bare.json"))
    assert not set(text) & set(bare.model_dump(mode="json"))


def test_free_text_must_be_text(tmp_path):
    entry = {**THESIS_CUP, "part_number": {"vendor": 1}}
    with pytest.raises(InputError, match=r"\$\.part_number: Input should be a valid string"):
        load_tools(write(tmp_path, entry))


def test_a_typo_in_specification_is_named_against_the_template_keys():
    """A thesis entry whose ``specification`` is misspelt is still read as a template entry, so the
    suggestion is the template key, not a native free-text key such as ``description``."""
    with pytest.raises(ValueError) as error:
        parse_tool({"name": "cup", "type": "suction", "specipication": {"end_effector": {}}})
    assert "$.specipication: unknown field; did you mean `specification`?" in str(error.value)
