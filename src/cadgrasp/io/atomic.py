"""Atomic file writes: a reader never sees a half-written file, and a failure leaves none behind."""
from __future__ import annotations

import contextlib
import os
import shutil
import tempfile


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str, suffix: str = "", make_folder: bool = False):
    """A temporary file name beside ``path`` to write to; on leaving the block without an error it
    replaces ``path``, on any error it is removed. The folder must exist (``make_folder``: made)."""
    directory = os.path.dirname(os.path.abspath(path)) or "."
    if make_folder:
        os.makedirs(directory, exist_ok=True)
    if not os.path.isdir(directory):
        raise FileNotFoundError(f"output folder does not exist: {directory}")
    fd, tmp = tempfile.mkstemp(prefix=".cadgrasp-", suffix=suffix, dir=directory)
    os.close(fd)
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes it private; the result gets the usual mode
        yield tmp
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_text_atomic(path: str, text: str, suffix: str = "") -> str:
    with atomic_path(path, suffix) as tmp, open(tmp, "w", encoding="utf-8", newline="") as handle:
        handle.write(text)
    return path


def replace_tree_atomic(source: str, path: str) -> str:
    """Move the finished folder ``source`` to ``path`` (same file system), replacing what is there.
    Two renames: a reader finds the old folder, for an instant none, or the new one, never a part
    of either; a failure puts the old one back."""
    if not os.path.lexists(path):
        os.rename(source, path)
        return path
    old = tempfile.mkdtemp(prefix=".cadgrasp-old-", dir=os.path.dirname(os.path.abspath(path)))
    aside = os.path.join(old, "previous")
    os.rename(path, aside)
    try:
        os.rename(source, path)
    except BaseException:
        os.rename(aside, path)
        raise
    finally:
        shutil.rmtree(old, ignore_errors=True)
    return path
