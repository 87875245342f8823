"""``cadgrasp batch``: error rows instead of aborts, schema-valid outputs, determinism across job
counts, resume, per-part manifest overrides, crash isolation and the Dask path."""
import csv
import json
import os
import shutil
import time
from pathlib import Path

import jsonschema
import pytest

from cadgrasp.batch import EXIT_SOME_FAILED, find_parts, output_paths, plan_task, run_batch
from cadgrasp.batch.executors import run_local as _run_local
from cadgrasp.cad import shapes
from cadgrasp.core.errors import InputError
from cadgrasp.export import load_schema
from cadgrasp.families.planning import PlanOptions

CUP = [{"name": "cup 15", "type": "suction", "diameter_mm": 15, "penetration_mm": 0.5, "rated_torque_nm": 0.5}]


@pytest.fixture
def tools_file(tmp_path):
    path = tmp_path / "cup.json"
    path.write_text(json.dumps(CUP))
    return str(path)


@pytest.fixture
def catalogue(tmp_path, write_part):
    """parts/a.step, parts/sub/b.STP (mirrored into OUT/sub) and a corrupt parts/broken.stp."""
    root = tmp_path / "parts"
    (root / "sub").mkdir(parents=True)
    os.replace(write_part(shapes.centred_box(40, 30, 20), "a"), root / "a.step")
    os.replace(write_part(shapes.cylinder(15, 25), "b"), root / "sub" / "b.STP")
    (root / "broken.stp").write_text("ISO-10303-21;\nHEADER;\nthis is not a STEP body\n")
    (root / "notes.txt").write_text("not a part")
    return root


def comparable(path):
    """A grasp file without what legitimately differs between runs: the clock."""
    document = json.loads(open(path).read())
    document.pop("export_time")
    document["meta"]["run"].pop("timings_s")
    return document


@pytest.mark.slow
def test_bad_part_is_an_error_row_and_exit_3(catalogue, tools_file, tmp_path, cli):
    out = tmp_path / "out"
    result = cli("batch", catalogue, "-o", out, "--tools", tools_file, "--spacing", "2", "--jobs", "2")
    assert result.returncode == EXIT_SOME_FAILED == 3, result.stderr
    schema = load_schema()
    for name in ("a_grasps.json", os.path.join("sub", "b_grasps.json")):
        jsonschema.validate(json.loads((out / name).read_text()), schema)
    assert not (out / "broken_grasps.json").exists()
    with open(out / "summary.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    # Input order (sorted relative paths), not completion order.
    assert [os.path.relpath(r["path"], catalogue) for r in rows] == ["a.step", "broken.stp",
                                                                     os.path.join("sub", "b.STP")]
    assert [r["status"] for r in rows] == ["ok", "error", "ok"]
    assert "broken.stp" in rows[1]["error"] and "\n" not in rows[1]["error"]
    assert rows[1]["output"] == "" and all(os.path.exists(r["output"]) for r in (rows[0], rows[2]))
    assert float(rows[0]["mass_g"]) == pytest.approx(40 * 30 * 20 * 7.85e-3)
    assert rows[0]["best_tool"] == "cup 15" and rows[0]["qualifying_tools"] == "1"
    assert int(rows[0]["grasps: cup 15"]) == 6  # one cup centre per box face
    summary = json.loads((out / "summary.json").read_text())
    assert summary["counts"] == {"parts": 3, "ok": 2, "error": 1, "resumed": 0}
    assert summary["parts"][0]["grasps"] == {"cup 15": 6}
    assert summary["parts"][1]["output"] is None  # the failed part's grasp file was never written
    assert "1 failed" in result.stdout


@pytest.mark.slow
def test_all_good_exits_0_and_a_list_file_works(catalogue, tools_file, tmp_path, cli):
    listing = tmp_path / "parts.txt"
    listing.write_text("# the good ones\nparts/a.step\n\nparts/sub/b.STP  # a cylinder\n")
    out = tmp_path / "out"
    result = cli("batch", listing, "-o", out, "--tools", tools_file, "--spacing", "2", "--jobs", "1",
                     "--quiet")
    assert result.returncode == 0, result.stderr
    assert result.stdout == ""
    assert (out / "a_grasps.json").exists() and (out / "sub" / "b_grasps.json").exists()


def test_batch_that_cannot_start_exits_2(tmp_path, tools_file, cli):
    (tmp_path / "empty").mkdir()
    result = cli("batch", tmp_path / "empty", "-o", tmp_path / "out", "--tools", tools_file)
    assert result.returncode == 2 and "no .step" in result.stderr


def test_outputs_do_not_depend_on_the_number_of_jobs(catalogue, tools_file, tmp_path):
    parts = find_parts(catalogue)
    one = run_batch(parts, tmp_path / "one", tools=tools_file, spacing=2.0, jobs=1, source=str(catalogue))
    two = run_batch(parts, tmp_path / "two", tools=tools_file, spacing=2.0, jobs=2, source=str(catalogue))
    for a, b in zip(one.rows, two.rows):
        assert (a.status, a.error, a.mass_g, a.samples, a.grasps) == (b.status, b.error, b.mass_g, b.samples,
                                                                      b.grasps)
        if a.status == "ok":
            assert comparable(a.output) == comparable(b.output)
    assert one.summary_csv().count("\n") == 4


def test_resume_skips_current_outputs_and_redoes_stale_ones(catalogue, tools_file, tmp_path):
    parts = find_parts(catalogue)
    out = tmp_path / "out"
    first = run_batch(parts, out, tools=tools_file, spacing=2.0, jobs=2, source=str(catalogue))
    stamps = {r.path: os.path.getmtime(r.output) for r in first.rows if r.status == "ok"}
    again = run_batch(parts, out, tools=tools_file, spacing=2.0, jobs=2, source=str(catalogue), resume=True)
    assert [r.resumed for r in again.rows] == [True, False, True]  # the broken part is retried
    assert [r.status for r in again.rows] == ["ok", "error", "ok"]
    assert again.rows[0].grasps == first.rows[0].grasps and again.rows[0].mass_g == first.rows[0].mass_g
    assert {p: os.path.getmtime(p2) for p, p2 in ((r.path, r.output) for r in again.rows if r.resumed)} == stamps

    edited = catalogue / "a.step"
    later = time.time() + 5  # newer than its grasp file, whatever the file system's clock resolution
    os.utime(edited, (later, later))
    third = run_batch(parts, out, tools=tools_file, spacing=2.0, jobs=2, source=str(catalogue), resume=True)
    assert [r.resumed for r in third.rows] == [False, False, True]

    # Same files, stricter options: nothing may be kept.
    fourth = run_batch(parts, out, tools=tools_file, spacing=2.0, jobs=2, source=str(catalogue), resume=True,
                       options=PlanOptions(safety_factor=3.0))
    assert not any(r.resumed for r in fourth.rows)


@pytest.mark.slow
def test_manifest_material_changes_the_mass(catalogue, tools_file, tmp_path, cli):
    manifest = tmp_path / "parts.csv"
    manifest.write_text("path,material,density,unit\nparts/a.step,aluminium,,\nparts/sub/b.STP,,1.25,\n")
    out = tmp_path / "out"
    result = cli("batch", catalogue, "-o", out, "--tools", tools_file, "--spacing", "2", "--jobs", "2",
                     "--manifest", manifest, "--density", "7.0")
    assert result.returncode == 3, result.stderr
    a = json.loads((out / "a_grasps.json").read_text())["meta"]
    b = json.loads((out / "sub" / "b_grasps.json").read_text())["meta"]
    assert (a["density"], b["density"]) == (pytest.approx(2.70, abs=0.02), 1.25)
    assert a["mass"] == pytest.approx(40 * 30 * 20 * a["density"] * 1e-3)
    assert a["mass"] < 0.4 * 40 * 30 * 20 * 7.0e-3  # not the command line's 7.0


def test_manifest_with_a_misspelt_column_or_material_is_refused(tmp_path):
    from cadgrasp.batch import read_manifest

    bad = tmp_path / "m.csv"
    bad.write_text("path,materail\na.step,steel\n")
    with pytest.raises(InputError, match="unknown: materail"):
        read_manifest(bad)
    bad.write_text("path,material\na.step,unobtainium\n")
    with pytest.raises(InputError, match="line 2.*unobtainium"):
        read_manifest(bad)


def test_find_parts_and_output_names(tmp_path):
    for rel in ("b/z.STEP", "a.stp", "b/a.Step", "c.txt"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text("")
    parts = find_parts(tmp_path)
    assert [os.path.relpath(p, tmp_path) for p in parts] == ["a.stp", os.path.join("b", "a.Step"),
                                                             os.path.join("b", "z.STEP")]
    outs = output_paths(parts, "OUT", str(tmp_path))
    assert outs == [os.path.join("OUT", "a_grasps.json"), os.path.join("OUT", "b", "a_grasps.json"),
                    os.path.join("OUT", "b", "z_grasps.json")]
    (tmp_path / "a.STEP").write_text("")  # same stem, same folder as a.stp
    with pytest.raises(InputError, match="would both be written"):
        output_paths(find_parts(tmp_path), "OUT", str(tmp_path))


def crash_on_second(task):
    """A worker that dies like a segfaulting native library on one part."""
    if task["index"] == 1:
        os._exit(11)
    return {"document": None, "seconds": 0.0, "index": task["index"]}


def test_a_crashing_worker_fails_only_its_part():
    delivered = {}
    tasks = [{"index": i} for i in range(5)]
    _run_local(tasks, 2, lambda task, outcome: delivered.setdefault(task["index"], outcome), worker=crash_on_second)
    assert sorted(delivered) == [0, 1, 2, 3, 4]
    assert "crashed" in delivered[1]["error"]
    assert all(delivered[i]["index"] == i for i in (0, 2, 3, 4))


def test_plan_task_turns_any_failure_into_a_message(tmp_path):
    outcome = plan_task({"path": str(tmp_path / "missing.step"), "tools": None, "spacing": None,
                         "options": None, "part_kwargs": {}})
    assert "missing.step" in outcome["error"] and "document" not in outcome


@pytest.mark.slow
def test_dask_cluster_gives_the_same_outputs(catalogue, tools_file, tmp_path):
    """A LocalCluster batch of 3 parts (Dask is in the test extra: this runs in CI, never skips). Each
    part is planned in a child of the Dask worker, so a part that crashes the reader is that part's
    error row, not a killed worker."""
    from dask import distributed

    crash = sorted((Path(__file__).resolve().parent / "data" / "crash_corpus").glob("*.step"))[0]
    shutil.copy(crash, catalogue / "crashes.step")
    parts = find_parts(catalogue)
    local = run_batch(parts, tmp_path / "local", tools=tools_file, spacing=2.0, jobs=2, source=str(catalogue))
    with distributed.LocalCluster(n_workers=2, processes=False, threads_per_worker=1,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        remote = run_batch(parts, tmp_path / "dask", tools=tools_file, spacing=2.0, scheduler=client,
                           source=str(catalogue))
    assert [r.status for r in remote.rows] == ["ok", "error", "error", "ok"]
    assert remote.rows[2].error.endswith("crashes.step: is a corrupt STEP file (the reader crashed on it)")
    for a, b in zip(local.rows, remote.rows):
        assert a.error == b.error
        if a.status == "ok":
            assert comparable(a.output) == comparable(b.output)
