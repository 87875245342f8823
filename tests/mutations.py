"""Mutated copies of STEP files, as a careless exporter, a broken transfer or a hostile user makes them.

Five kinds, each a pure function of (file bytes, random generator), so a seed gives the same files:

* ``truncate``: the file cut at a random byte (a transfer that stopped);
* ``flip``: a few random bytes of the data section overwritten with random bytes;
* ``delete_lines``: a few entity lines of the data section removed (dangling references);
* ``numbers``: numbers of the data section replaced by huge, tiny, NaN-like or malformed ones;
* ``junk``: entities with unknown types, wrong arities or self references inserted.
"""
from __future__ import annotations

import re

import numpy as np

KINDS = ("truncate", "flip", "delete_lines", "numbers", "junk")

_NUMBER = re.compile(rb"(?<![#\w.])-?\d+\.\d*(?:[eE][-+]?\d+)?")
_ENTITY_LINE = re.compile(rb"^#\d+\s*=", re.MULTILINE)
_BAD_NUMBERS = (b"1.E308", b"-1.E308", b"1.E-308", b"NAN", b"1.#INF", b"1.E999", b"0.", b"-0.", b"1.E+",
                b"123456789012345678901234567890.", b"--1.")
_JUNK = (
    b"#{n}=CARTESIAN_POINT('',(#{n}));",
    b"#{n}=NOT_AN_ENTITY('',1.,2.);",
    b"#{n}=B_SPLINE_CURVE_WITH_KNOTS('',3,(#{r},#{r}),.UNSPECIFIED.,.F.,.F.,(4),(0.,1.),.UNSPECIFIED.);",
    b"#{n}=ADVANCED_FACE('',(#{r}),#{r},.T.);",
    b"#{n}=DIRECTION('',(0.,0.,0.));",
    b"#{n}=CIRCLE('',#{r},-5.);",
    b"#{n}=MANIFOLD_SOLID_BREP('',#{n});",
    b"#{n}=EDGE_LOOP('',());",
    b"#{n}=VERTEX_POINT('',#{r});",
)


def _data_span(data: bytes) -> tuple[int, int]:
    start = data.find(b"DATA;")
    end = data.rfind(b"ENDSEC;")
    if start < 0 or end <= start:
        return 0, len(data)
    return start + 5, end


def truncate(data: bytes, rng: np.random.Generator) -> bytes:
    return data[:int(rng.integers(len(data) // 10, len(data) - 1))]


def flip(data: bytes, rng: np.random.Generator) -> bytes:
    lo, hi = _data_span(data)
    out = bytearray(data)
    for at in rng.integers(lo, hi, size=int(rng.integers(1, 12))):
        out[at] = int(rng.integers(0, 256))
    return bytes(out)


def delete_lines(data: bytes, rng: np.random.Generator) -> bytes:
    lo, hi = _data_span(data)
    starts = [m.start() + lo for m in _ENTITY_LINE.finditer(data[lo:hi])]
    if not starts:
        return truncate(data, rng)
    doomed = set(rng.choice(len(starts), size=min(len(starts), int(rng.integers(1, 6))), replace=False).tolist())
    out, previous = [], 0
    for i, at in enumerate(starts):
        if i in doomed:
            out.append(data[previous:at])
            end = data.find(b";", at)
            previous = len(data) if end < 0 else end + 1
    out.append(data[previous:])
    return b"".join(out)


def numbers(data: bytes, rng: np.random.Generator) -> bytes:
    lo, hi = _data_span(data)
    spans = [(m.start() + lo, m.end() + lo) for m in _NUMBER.finditer(data[lo:hi])]
    if not spans:
        return flip(data, rng)
    chosen = sorted(rng.choice(len(spans), size=min(len(spans), int(rng.integers(1, 20))), replace=False))
    out, previous = [], 0
    for i in chosen:
        a, b = spans[i]
        out.append(data[previous:a])
        out.append(_BAD_NUMBERS[int(rng.integers(len(_BAD_NUMBERS)))])
        previous = b
    out.append(data[previous:])
    return b"".join(out)


def junk(data: bytes, rng: np.random.Generator) -> bytes:
    lo, hi = _data_span(data)
    ids = [int(m.group(1)) for m in re.finditer(rb"^#(\d+)\s*=", data[lo:hi], re.MULTILINE)]
    top = max(ids, default=0)
    lines = []
    for k in range(int(rng.integers(1, 6))):
        template = _JUNK[int(rng.integers(len(_JUNK)))]
        n = top + 1 + k if rng.random() < 0.5 or not ids else ids[int(rng.integers(len(ids)))]
        r = ids[int(rng.integers(len(ids)))] if ids else 1
        lines.append(template.replace(b"{n}", str(n).encode()).replace(b"{r}", str(r).encode()))
    return data[:hi] + b"\n".join(lines) + b"\n" + data[hi:]


MUTATORS = {"truncate": truncate, "flip": flip, "delete_lines": delete_lines, "numbers": numbers, "junk": junk}


def mutate(data: bytes, kind: str, seed: int) -> bytes:
    """One mutated copy of ``data``; the same (kind, seed) always gives the same bytes."""
    return MUTATORS[kind](data, np.random.default_rng(seed))
