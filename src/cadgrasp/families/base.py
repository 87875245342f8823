"""What a tool family provides. Everything outside ``families/`` asks one of these, never a name."""
from __future__ import annotations

import importlib
from typing import ClassVar

import numpy as np

from cadgrasp.families.spec import ToolSpec

#: How the pipeline thins a family's candidates: two-stage DBSCAN (approach directions, then
#: positions; the best grasp per cluster), or the thesis's f5 (best first, drop any grasp closer
#: than one footprint width with the same approach).
DBSCAN, FOOTPRINT = "dbscan", "footprint"


def mm_text(value: float) -> str:
    """A length for a sentence: 25, 0.5, 12.5 (no trailing zeros)."""
    return f"{value:g}"


class Family:
    """One kind of tool: its spec model, planner, thinning rule, exact re-test, verdict wording,
    drawing and simulation. A subclass sets ``name`` (the tool files' ``type``) and ``spec``, and
    either ``planner`` (a module with ``plan`` and, when ``verifies``, ``verify``, imported on first
    use) or its own ``plan``; the other methods have defaults a simple family can keep."""

    name: ClassVar[str]
    spec: ClassVar[type[ToolSpec]]
    planner: ClassVar[str] = ""
    thinning: ClassVar[str] = DBSCAN
    #: True when ``verify`` re-tests cluster representatives exactly (the planner approximates).
    verifies: ClassVar[bool] = False
    #: Planning CPU per tool relative to other families, for sharing a plan's families between two
    #: processes (``pipeline``): it sets only who plans what, never the grasps.
    planning_weight: ClassVar[float] = 1.0

    def plan(self, ctx, tools: list) -> list:
        """Candidate grasps, one GraspSet per tool (before thinning)."""
        return importlib.import_module(self.planner).plan(ctx, tools)

    def prepare(self) -> None:
        """Import what ``plan`` will need, ahead of the first part (a family without a planner
        module has nothing to import)."""
        if self.planner:
            importlib.import_module(self.planner)

    def verify(self, ctx, grasps) -> np.ndarray:
        """(n,) bool: which grasps pass the exact re-test (only called when ``verifies``)."""
        return importlib.import_module(self.planner).verify(ctx, grasps)

    def holding(self, part, grasps, downs: np.ndarray, options):
        """Whether each of the K grasps of ``grasps`` (one tool's GraspSet) holds ``part`` lifted
        with gravity along each of ``downs`` (P, 3) unit vectors, part frame, under the plan's
        ``options`` (safety factor, acceleration): a ``core.statics.Holding`` of (K, P) arrays, or
        None for a family without a load model (its grasps then count as holding)."""
        return None

    def perturbed_pass(self, ctx, grasps, positions: np.ndarray, axes: np.ndarray, x_axes: np.ndarray):
        """(K, M) bool: which of M perturbed placements of each of the K grasps of ``grasps`` (one
        tool's GraspSet) still pass the family's own geometric and load tests; ``positions``,
        ``axes`` (approach) and ``x_axes`` (K, M, 3), mm and unit vectors, part frame
        (``planning.robust``). None: the family has no such re-test and its grasps get no
        robustness. The default asks the planner module's ``perturbed_pass`` when it has one."""
        if not self.planner:
            return None
        test = getattr(importlib.import_module(self.planner), "perturbed_pass", None)
        return None if test is None else test(ctx, grasps, positions, axes, x_axes)

    def load_words(self) -> dict:
        """How this family words each ``core.statics`` check in a reason (``statics.describe``)."""
        return {}

    def most_force_n(self, tool) -> float | None:
        """The most force any grasp of ``tool`` can hold, N, whatever the grasp (a fixed rating, or
        a vacuum over the tool's whole contact); None when the family has no such bound."""
        return None

    def outgrows(self, tool, part, options) -> str | None:
        """The geometric filter (one of the planner's rejection names) that removes every sample
        because the tool's contact cannot fit on a part of this size at all, judged from the
        part's box alone; None when it may fit somewhere (the planner then decides)."""
        return None

    def rejects_outright(self, tool, part, options) -> str | None:
        """The filter that removes every sample of ``part`` for ``tool`` before any sample is
        tested: the part is over the tool's payload or beyond ``most_force_n`` (``loads.unliftable``),
        or the tool ``outgrows`` it; None when the planner must look. Microseconds: the part's mass
        and box and the tool's ratings only."""
        from cadgrasp.families import loads

        verdict = loads.unliftable(part, options, getattr(tool, "max_payload_kg", None), self.most_force_n(tool))
        return verdict or self.outgrows(tool, part, options)

    def no_geometry_reason(self, tool, part) -> str:
        """Plain words for a part where no sample passed the family's geometric filters."""
        return "no valid grasp geometry"

    def caption(self, tool) -> str:
        """A short description of a tool (its spec model) for figure titles."""
        return self.name

    def drawing(self, tool) -> dict:
        """Shape data the PNG and the HTML viewer draw at every grasp (see ``families.drawing``)."""
        from cadgrasp.families.drawing import disk

        return disk(tool.footprint_radius_mm())

    def simulation(self, tool):
        """The family's trials of ``tool`` in PyBullet (a ``sim.trial.Simulation``), or None: the
        family has no simulation and ``simulate`` says so for its tools."""
        return None
