"""Hostile input: files that crash OpenCASCADE, runaway parts, and the child process that contains them."""
from __future__ import annotations

import json
import os
import re
import signal
import time
from pathlib import Path

import pytest

from cadgrasp.batch import isolated
from cadgrasp.core import stages
from cadgrasp.core.errors import InputError
from cadgrasp.runtime import isolate

CORPUS = sorted((Path(__file__).resolve().parent / "data" / "crash_corpus").glob("*.step"))
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "mounting_plate.step"


def one_line_error(result) -> str:
    """The run's stderr, checked to be exactly one 'cadgrasp: error:' line with no traceback."""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cadgrasp: error: "), result.stderr
    assert "Traceback" not in result.stderr
    return lines[0]


# ----------------------------------------------------------------------------- the isolated child

def _square(x):
    return x * x


def _refuse(path):
    raise InputError("is not to my taste", subject=path)


def _die_while(stage):
    stages.mark(stage, "part.step")  # the domain's mark: the child's listener passes it on
    os.kill(os.getpid(), signal.SIGSEGV)


def _sleep(seconds):
    stages.mark("planning grasps", "slow.step")
    time.sleep(seconds)
    return "woke"


def _die_marked_by_runtime():
    isolate.mark("counting", "n.txt")  # the runtime's own report, with no domain listener
    os.kill(os.getpid(), signal.SIGKILL)


def test_result_and_errors_come_back_from_the_child():
    assert isolated.run_isolated(_square, 7) == 49
    with pytest.raises(InputError) as error:
        isolated.run_isolated(_refuse, "x.step")
    assert str(error.value) == "x.step: is not to my taste"  # the subject survives the trip


def test_a_segfault_while_reading_is_the_files_fault():
    with pytest.raises(InputError) as error:
        isolated.run_isolated(_die_while, stages.READING, subject="part.step")
    assert str(error.value) == "part.step: is a corrupt STEP file (the reader crashed on it)"


def test_a_segfault_elsewhere_is_reported_as_a_crash_with_its_stage():
    with pytest.raises(isolated.ChildCrashed, match=r"part.step: the planner crashed \(SIGSEGV while sampling"):
        isolated.run_isolated(_die_while, "sampling the surface")


def test_the_runtime_reports_its_crashes_in_its_own_neutral_words():
    """runtime.isolate knows no file and no domain: its exceptions carry the stage and the signal."""
    with pytest.raises(isolate.Crashed) as crash:
        isolate.run_isolated(_die_marked_by_runtime)
    assert (crash.value.stage, crash.value.subject, crash.value.exitcode) == ("counting", "n.txt", -signal.SIGKILL)
    with pytest.raises(isolate.TimedOut) as late:
        isolate.run_isolated(time.sleep, 60, time_limit_s=0.3)
    assert late.value.limit_s == 0.3 and late.value.stage is None
    with pytest.raises(ValueError, match="positive"):
        isolate.run_isolated(_square, 2, time_limit_s=0)


def test_time_limit_stops_the_child_and_says_where():
    t0 = time.perf_counter()
    with pytest.raises(InputError, match=r"slow.step: took longer than --time-limit 0.5 s \(while planning grasps\)"):
        isolated.run_isolated(_sleep, 60, time_limit_s=0.5, subject="slow.step")
    assert time.perf_counter() - t0 < 20
    assert isolated.run_isolated(_sleep, 0.01, time_limit_s=30) == "woke"


# ----------------------------------------------------------------------------- the crash corpus

def test_corpus_is_there():
    assert len(CORPUS) >= 5


@pytest.mark.parametrize("path", CORPUS[:1], ids=lambda p: p.name)
def test_plan_on_a_file_that_crashes_the_reader_exits_2_with_one_line(path, tmp_path, cli):
    out = tmp_path / "grasps.json"
    result = cli("plan", path, "-o", out)
    assert result.returncode == 2, (result.returncode, result.stderr)
    assert one_line_error(result) == f"cadgrasp: error: {path}: is a corrupt STEP file (the reader crashed on it)"
    assert os.listdir(tmp_path) == []


@pytest.mark.slow
def test_batch_over_the_corpus_reports_every_crash_as_a_row(tmp_path, cli):
    """One process for the whole corpus: each file crashes its own child, never the batch."""
    out = tmp_path / "out"
    result = cli("batch", CORPUS[0].parent, "-o", out, "--jobs", "2", "--quiet")
    assert result.returncode == 3, result.stderr
    rows = json.loads((out / "summary.json").read_text())["parts"]
    assert len(rows) == len(CORPUS)
    for row in rows:
        assert row["status"] == "error"
        assert row["error"].endswith(": is a corrupt STEP file (the reader crashed on it)") or \
            "(the reader crashed" not in row["error"]  # a future reader may refuse it politely instead
    assert sorted(os.listdir(out)) == ["summary.csv", "summary.json"]


# ----------------------------------------------------------------------------- time limits

HANGS = Path(__file__).resolve().parent / "data" / "reader_hang" / "mounting_plate_numbers_11000.step"


@pytest.mark.slow
def test_a_file_that_hangs_the_reader_is_stopped_by_the_time_limit(tmp_path, cli):
    """A mutated example part (tests/mutations.py, numbers, seed 11000) on which OpenCASCADE's reader
    runs for more than 15 minutes: --time-limit ends it, names the stage, and nothing is written."""
    out = tmp_path / "grasps.json"
    result = cli("plan", HANGS, "-o", out, "--time-limit", "10")
    assert result.returncode == 2
    # The stage is named once the child got that far (imports can take seconds on a loaded machine).
    assert re.fullmatch(rf"cadgrasp: error: {re.escape(str(HANGS))}: took longer than --time-limit 10 s"
                        r"( \(while reading\))?; stopped", one_line_error(result))
    assert os.listdir(tmp_path) == []


def test_plan_time_limit_exits_2_and_writes_nothing(tmp_path, cli):
    out = tmp_path / "grasps.json"
    t0 = time.perf_counter()
    result = cli("plan", EXAMPLE, "-o", out, "--time-limit", "0.05")
    assert time.perf_counter() - t0 < 60
    assert result.returncode == 2
    assert "took longer than --time-limit 0.05 s" in one_line_error(result)
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("value", ["0", "-3", "nan", "inf", "soon"])
def test_time_limit_must_be_a_positive_number(value, tmp_path, cli):
    result = cli("plan", EXAMPLE, "-o", tmp_path / "g.json", "--time-limit", value)
    assert result.returncode == 2
    assert "--time-limit" in result.stderr and "Traceback" not in result.stderr
    assert os.listdir(tmp_path) == []
