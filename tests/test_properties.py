"""Property tests (hypothesis): tool files and options either parse to what they say or fail in one line."""
from __future__ import annotations

import argparse
import copy
import difflib
import json
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cadgrasp.cli.common import positive_seconds
from cadgrasp.core.errors import InputError
from cadgrasp.families.planning import PlanOptions
from cadgrasp.tools import parse_tool
from cadgrasp.tools.loader import parse_tools
from test_tools import THESIS_CUP

numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6))
values = st.one_of(numbers, st.none(), st.booleans(), st.text(max_size=8), st.lists(st.integers(), max_size=2))
FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _one_line(error: BaseException) -> str:
    text = str(error)
    assert text and "\n" not in text, text
    return text


@FAST
@given(diameter=values, penetration=values, force=values, extra=st.dictionaries(
    st.text(alphabet="abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=12), values, max_size=2))
def test_native_cup_parses_to_its_numbers_or_fails_in_one_line(diameter, penetration, force, extra):
    entry = {"name": "c", "type": "suction", "diameter_mm": diameter, "penetration_mm": penetration,
             "rated_force_n": force, **extra}
    try:
        tool = parse_tool(entry)
    except ValueError as error:
        assert _one_line(error).startswith("$")
        return
    # What parsed is what was written: finite, positive, and no key dropped on the way.
    assert set(entry) <= set(type(tool).model_fields)
    assert math.isfinite(tool.diameter_mm) and tool.diameter_mm > 0 and tool.diameter_mm == float(diameter)
    assert tool.penetration_mm == float(penetration) > 0
    assert tool.rated_force_n is None if force is None else tool.rated_force_n == float(force) > 0


def _keys(node, path=()):
    for key, value in node.items():
        yield path + (key,)
        if isinstance(value, dict):
            yield from _keys(value, path + (key,))


@FAST
@given(data=st.data())
def test_a_misspelt_template_key_is_named_and_never_accepted(data):
    """Any key of a valid thesis entry, changed by one letter, is an error naming it (never silently
    read as 'not given'), and the suggestion, when there is one, is the key it came from."""
    paths = [p for p in _keys(THESIS_CUP) if p[-1] not in ("name", "type")]
    path = data.draw(st.sampled_from(paths))
    key = path[-1]
    at = data.draw(st.integers(0, len(key) - 1))
    letter = data.draw(st.sampled_from("abcdefghijklmnopqrstuvwxyz"))
    typo = key[:at] + letter + key[at + 1:]
    entry = copy.deepcopy(THESIS_CUP)
    node = entry
    for part in path[:-1]:
        node = node[part]
    known = _declared(path[:-1])
    if typo in known:  # one letter from the key, or another real key: not a typo
        return
    node[typo] = node.pop(key)
    with pytest.raises(InputError) as error:
        parse_tools([entry], "tools.json")
    message = _one_line(error.value)
    where = "$[0]." + ".".join(path[:-1] + (typo,))
    segment = message.split(where + ": ", 1)[1].split("; $")[0]
    assert segment.startswith("unknown field")
    if "did you mean" in segment:
        suggestion = segment.split("`")[1]
        assert suggestion in known
        ratio = lambda a, b: difflib.SequenceMatcher(None, a, b).ratio()  # noqa: E731
        assert ratio(typo, suggestion) >= ratio(typo, key)


def _declared(path) -> set:
    """Keys the template model declares for the object at ``path`` (a path of keys)."""
    from cadgrasp.tools.loader import _known_keys
    from cadgrasp.families.template import TemplateTool

    return set(_known_keys(TemplateTool, path))


@FAST
@given(st.text(max_size=12))
def test_time_limit_option_is_a_positive_finite_number_or_refused(text):
    try:
        value = positive_seconds(text)
    except argparse.ArgumentTypeError as error:
        _one_line(error)
        return
    assert math.isfinite(value) and value > 0 and value == float(text)


@FAST
@given(resolution=numbers, safety=numbers, accel=numbers, margin=numbers)
def test_plan_options_validate_or_refuse_in_one_line(resolution, safety, accel, margin):
    options = PlanOptions(resolution_mm=resolution, safety_factor=safety, acceleration=accel, min_margin_mm=margin)
    try:
        checked = options.validate()
    except (InputError, ValueError) as error:
        _one_line(error)
        return
    for value in (checked.resolution_mm, checked.safety_factor, checked.acceleration, checked.min_margin_mm):
        assert math.isfinite(value)
    assert checked.resolution_mm > 0 and checked.safety_factor > 0 and checked.acceleration >= 0
    assert checked.min_margin_mm >= 0
    json.dumps([checked.resolution_mm, checked.safety_factor])  # what the grasp file records
