"""Atomic writes: the target appears whole or not at all, and a failure leaves no temporary file."""
from __future__ import annotations

import os

import numpy as np
import pytest

from cadgrasp.io.atomic import atomic_path, write_text_atomic


def test_success_replaces_the_target_and_failure_leaves_it_and_nothing_else(tmp_path):
    target = tmp_path / "out.json"
    write_text_atomic(str(target), "old")
    with pytest.raises(RuntimeError):
        with atomic_path(str(target), ".json") as tmp:
            with open(tmp, "w") as handle:
                handle.write("half")
            raise RuntimeError("disk full")
    assert target.read_text() == "old" and os.listdir(tmp_path) == ["out.json"]
    write_text_atomic(str(target), "new")
    assert target.read_text() == "new" and os.listdir(tmp_path) == ["out.json"]


def test_a_writer_that_names_its_own_suffix_lands_on_the_target(tmp_path):
    target = tmp_path / "cache" / "hulls.npz"
    with atomic_path(str(target), ".npz", make_folder=True) as tmp:
        np.savez(tmp, h0=np.arange(3))  # numpy keeps a name that already ends in .npz
    with np.load(target) as data:
        np.testing.assert_array_equal(data["h0"], [0, 1, 2])
    assert os.listdir(target.parent) == ["hulls.npz"]


def test_a_missing_folder_is_refused_before_anything_is_written(tmp_path):
    with pytest.raises(FileNotFoundError, match="output folder does not exist"):
        write_text_atomic(str(tmp_path / "nowhere" / "out.json"), "x")


def test_the_file_gets_the_mode_a_plain_open_would_give(tmp_path):
    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    written = write_text_atomic(str(tmp_path / "atomic.txt"), "x")
    assert os.stat(written).st_mode & 0o777 == plain.stat().st_mode & 0o777
