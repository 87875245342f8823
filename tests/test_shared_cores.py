"""Planning a part's tool families in two processes (``plan_part(..., beside=read_ahead.beside)``,
as ``cadgrasp plan`` does): the same candidates as planning them all here, a crashed second process
leaves its families to this one, and no fork happens once Embree may have threads."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from cadgrasp.planning.pipeline import split_by_weight

TESTS = Path(__file__).resolve().parent
EXAMPLE = TESTS.parent / "examples" / "mounting_plate.step"


def test_the_families_split_into_two_shares_of_about_equal_weight():
    assert split_by_weight([4.0, 24.0, 8.0]) == ([1], [0, 2])
    assert split_by_weight([3.0, 3.0, 2.0, 2.0, 2.0]) == ([0, 2, 4], [1, 3])  # 7 against 5
    assert split_by_weight([1.0, 1.0]) == ([0], [1])  # a tie keeps the given order
    assert split_by_weight([5.0]) == ([0], [])
    assert split_by_weight([]) == ([], [])


def plan_both_ways(patch: str = "", before: str = "") -> str:
    """The script of PLAN_BOTH_WAYS with code put in at #PATCH (before loading) and #BEFORE (before planning)."""
    return PLAN_BOTH_WAYS.replace("#PATCH", patch).replace("#BEFORE", before)


def fresh(script: str) -> dict:
    """Run ``script`` in a new interpreter and return the JSON it prints last."""
    result = subprocess.run([sys.executable, "-c", textwrap.dedent(script)], capture_output=True, text=True,
                            timeout=600, env={**os.environ, "PYTHONPATH": str(TESTS.parent / "src"),
                                              "OPENBLAS_NUM_THREADS": "1"})
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout.strip().splitlines()[-1])


PLAN_BOTH_WAYS = f"""
    import json, os
    import numpy as np
    from cadgrasp.runtime import forked
    from cadgrasp.cli import read_ahead
    from cadgrasp.planning import pipeline
    from cadgrasp.part.model import load_part
    from cadgrasp.tools import load_tools

    forks = []
    fork = forked.fork
    forked.fork = lambda work, **options: forks.append(1) or fork(work, **options)
    MAIN = os.getpid()
    #PATCH
    tools = load_tools(None)
    ahead = read_ahead.start({str(EXAMPLE)!r}, None, density=2.7)  # as plan does: this process loads no OCP
    part = ahead.part()
    #BEFORE
    del forks[:]  # the reader's
    from cadgrasp.part.sampling import checked_spacing
    shared = pipeline.plan_part(part, tools, samples=ahead.samples(checked_spacing(part, None)),
                                beside=read_ahead.beside)
    alone = pipeline.plan_part(load_part({str(EXAMPLE)!r}, density=2.7), tools)
    same = all(len(a) == len(b) and np.array_equal(a.positions, b.positions) and np.array_equal(a.score, b.score)
               and np.array_equal(a.quaternions, b.quaternions) and a.rejected == b.rejected
               for a, b in zip(shared.grasp_sets, alone.grasp_sets))
    print(json.dumps(dict(forks=len(forks), same=bool(same), grasps=sum(len(g) for g in alone.grasp_sets),
                          families=len({{t.family for t in tools}}))))
"""

needs_two_cores = pytest.mark.skipif(not sys.platform.startswith("linux") or len(os.sched_getaffinity(0)) < 2,
                                     reason="families share cores on Linux with two cores")


@needs_two_cores
def test_families_planned_in_two_processes_give_the_same_grasps():
    verdict = fresh(plan_both_ways())
    assert verdict["families"] >= 2 and verdict["grasps"] > 0
    assert verdict == {**verdict, "forks": 1, "same": True}


@needs_two_cores
def test_a_second_process_that_dies_leaves_its_families_to_this_one():
    patch = ("plan_families = pipeline._plan_families\n"
             "    pipeline._plan_families = lambda *a: os._exit(3) if os.getpid() != MAIN else plan_families(*a)")
    verdict = fresh(plan_both_ways(patch))
    assert verdict == {**verdict, "forks": 1, "same": True}


@needs_two_cores
def test_an_error_in_the_second_process_is_raised_here():
    verdict = fresh(f"""
        import json, os
        from cadgrasp.cli import read_ahead
        from cadgrasp.planning import pipeline
        from cadgrasp.tools import load_tools
        MAIN = os.getpid()
        plan_families = pipeline._plan_families
        def failing(*args):
            if os.getpid() != MAIN:
                raise ValueError("planned badly over there")
            return plan_families(*args)
        pipeline._plan_families = failing
        ahead = read_ahead.start({str(EXAMPLE)!r}, None)
        try:
            from cadgrasp.part.sampling import checked_spacing
            part = ahead.part()
            pipeline.plan_part(part, load_tools(None), samples=ahead.samples(checked_spacing(part, None)),
                               beside=read_ahead.beside)
            print(json.dumps(dict(raised=None)))
        except ValueError as error:
            print(json.dumps(dict(raised=str(error))))
    """)
    assert verdict == {"raised": "planned badly over there"}


@needs_two_cores
def test_no_fork_once_embree_runs_threads_or_with_one_family():
    # Embree's worker threads start with the first rays cast: a fork after that could hang in them.
    embree_first = ("from cadgrasp.geometry.raycast import RayCaster\n    import trimesh\n"
                    "    RayCaster(trimesh.creation.box()).first_hit(np.zeros((9, 3)), np.array([0.0, 0.0, 1.0]))")
    verdict = fresh(plan_both_ways(before=embree_first))
    assert verdict == {**verdict, "forks": 0, "same": True}
    one_family = plan_both_ways().replace(
        "tools = load_tools(None)", "tools = [t for t in load_tools(None) if t.family == load_tools(None)[0].family]")
    verdict = fresh(one_family)
    assert verdict == {**verdict, "forks": 0, "same": True, "families": 1}
