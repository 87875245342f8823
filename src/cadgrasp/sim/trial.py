"""What one simulated trial gives, and what a family's simulation adapter provides.

A family that can be simulated returns a ``Simulation`` from ``Family.simulation(tool)``; a part's
trials (``part_trials.py``) and the runner (``runner.py``) ask only that. Every kind of trial (``ours``,
``random``, ``noisy``) is a tuple of per-trial arrays that starts with positions (n, 3) mm, approach
axes (n, 3) and tool x axes (n, 3), part frame; a family may append arrays of its own (a gripper's
jaw widths).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from cadgrasp.sim import baseline

#: The kinds of trial, in the order rows and tables list them.
KINDS = ("ours", "random", "noisy")


@dataclass
class Trial:
    code: str            # with the perturbation: success or a thesis failure code
    lift_code: str       # the same trial judged after lift and hold only (no perturbation)
    detail: dict = field(default_factory=dict)


class Simulation:
    """A family's trials of one tool. ``tool`` is what the trials need of the spec (it pickles, as
    chunks of trials go to worker processes with it). A subclass sets ``chunk_size`` and
    ``needs_friction``, and gives ``run_trials`` and ``random``; ``ours`` and ``noisy`` have defaults
    for a family whose trials take the pose alone."""

    #: Trials per chunk of work: a few seconds each, so progress moves and Ctrl-C loses little.
    chunk_size: ClassVar[int] = 16
    #: True when the tool holds the part by friction, so the part's own friction coefficient matters.
    needs_friction: ClassVar[bool] = False

    def __init__(self, tool):
        self.tool = tool

    def ours(self, points: list, positions: np.ndarray, axes: np.ndarray, x_axes: np.ndarray) -> tuple:
        """The trial arrays of the grasp file's ``points`` (their poses already read: (n, 3) each)."""
        return positions, axes, x_axes

    def random(self, caster, points: np.ndarray, normals: np.ndarray, rng: np.random.Generator) -> tuple:
        """The random baseline's trial arrays from random surface points and their normals (n, 3)."""
        raise NotImplementedError

    def noisy(self, ours: tuple, rng: np.random.Generator, noise_mm: float, noise_deg: float) -> tuple:
        """Our trials with pose noise (``baseline.jitter_poses``); arrays after the pose are kept."""
        return (*baseline.jitter_poses(*ours[:3], rng, noise_mm, noise_deg), *ours[3:])

    def run_trials(self, world, caster, *arrays) -> list[Trial]:
        """The trials of ``arrays`` (one kind's, sliced to a chunk) in ``world``, in order."""
        raise NotImplementedError
