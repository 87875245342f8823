"""The thesis's tool-file template (one object per tool: name, type, specification).

A foam pad's ``min_coverage`` sits inside ``specification`` in the thesis's own files; files that put
it at the top level are read too, and two different values are refused.
"""
from __future__ import annotations

from typing import Literal, Union

from pydantic import BaseModel, ConfigDict, Field

#: A rating is a number or ``false`` for "not rated".
Rating = Union[Literal[False], None, float]


class _Strict(BaseModel):
    """A template object: a key it does not declare is a typo until proven otherwise."""

    model_config = ConfigDict(extra="forbid")


class Dimensions(_Strict):
    diameter: float | None = Field(default=None, gt=0)
    x: float | None = Field(default=None, gt=0)
    y: float | None = Field(default=None, gt=0)
    z: float | None = Field(default=None, gt=0)


class EndEffector(_Strict):
    type: Literal["circular", "rectangular"] | None = None
    dimensions: Dimensions


class MaxLoad(_Strict):
    max_payload: Rating = None
    max_force: Rating = None
    max_torque: Rating = None


class MaxDistances(_Strict):
    min_reach: Rating = None
    max_reach: Rating = None
    max_height_diff: Rating = None
    min_stroke: Rating = None
    max_stroke: Rating = None
    max_convex_curve: Rating = None


class Specification(_Strict):
    end_effector: EndEffector
    max_load: MaxLoad = MaxLoad()
    max_distances: MaxDistances = MaxDistances()
    min_coverage: float | None = Field(default=None, ge=0, le=1)
    #: cadgrasp's extension for a frame of cups: its layout and circuit (the family reads its keys).
    array: dict | None = None


class TemplateTool(_Strict):
    name: str = Field(min_length=1)
    type: str
    specification: Specification
    min_coverage: float | None = Field(default=None, ge=0, le=1)
    #: cadgrasp's extension (the thesis has no friction value): a gripper's pads, a cup's or pad's lip.
    friction_coefficient: float | None = None
    #: Free text (``families.spec.FREE_TEXT_KEYS``): the thesis's files carry ``source``.
    source: str | None = None
    description: str | None = None
    notes: str | None = None
    part_number: str | None = None


class MissingField(ValueError):
    """A template entry lacks a field its family needs, or gives one twice; ``path`` is relative to the entry."""

    def __init__(self, path: str, message: str):
        super().__init__(message)
        self.path = path


def need(entry: dict, dotted: str, what: str):
    """The value at ``dotted`` in a template entry, or MissingField naming the path."""
    value = entry
    for key in dotted.split("."):
        value = value.get(key) if isinstance(value, dict) else None
    if value is None or value is False:
        raise MissingField(dotted, f"required for {what}")
    return value


def min_coverage(entry: dict, what: str) -> float:
    """A foam entry's ``min_coverage`` from ``specification`` or the top level; MissingField when
    neither gives it, or when both give different values."""
    inner = entry["specification"].get("min_coverage")
    outer = entry.get("min_coverage")
    if inner is not None and outer is not None and inner != outer:
        raise MissingField("min_coverage", f"given twice with different values ({outer} here, "
                                           f"{inner} in specification.min_coverage); keep one")
    if inner is None and outer is None:
        raise MissingField("specification.min_coverage", f"required for {what}")
    return inner if inner is not None else outer


def body_length(spec: dict) -> dict:
    """``{"body_length_mm": end_effector.dimensions.z}`` for a vacuum tool when the template gives it."""
    z = spec["end_effector"]["dimensions"].get("z")
    return {"body_length_mm": z} if z else {}


def lip_friction(entry: dict) -> dict:
    """``{"friction_coefficient": ...}`` when a template entry gives one (top level, beside ``name``)."""
    value = entry.get("friction_coefficient")
    return {} if value is None else {"friction_coefficient": value}
