"""Atomic file writes: a reader never sees a half-written file, and a failure leaves none behind."""
from __future__ import annotations

import os
import tempfile


def write_text_atomic(path: str, text: str, suffix: str = "") -> str:
    directory = os.path.dirname(os.path.abspath(path)) or "."
    if not os.path.isdir(directory):
        raise FileNotFoundError(f"output folder does not exist: {directory}")
    fd, tmp = tempfile.mkstemp(prefix=".cadgrasp-", suffix=suffix, dir=directory)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as handle:
            handle.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path
