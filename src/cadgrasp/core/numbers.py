"""How numbers are written to every output (grasp file, CSV, YAML, bag, tables): float64 values
rounded to a fixed precision, with no negative zeros.

The work is done in float64 throughout; what is written is rounded so that round-off of that work
(``2.1e-17`` for a zero torque, ``0.05000000074505806`` for 50 mm in metres) never reaches a file,
and equal values read equal. Precision, in the unit each value is written in:

* ``DECIMALS`` = 6: lengths (1e-6 mm; 1e-9 m in the ROS outputs), masses, forces, torques,
  scores, areas, volumes, inertias, times, probabilities;
* ``UNIT_DECIMALS`` = 9: components of unit vectors, quaternions, rotation matrices and rotation
  vectors (1e-9 of a radian is 1e-6 mm at a 1 m lever).
"""
from __future__ import annotations

import math

import numpy as np

DECIMALS = 6
UNIT_DECIMALS = 9


def clean(value, decimals: int = DECIMALS) -> float | None:
    """``value`` as a float64 rounded to ``decimals`` places, ``-0.0`` as ``0.0``; None when it is
    None, NaN or infinite (JSON has no such numbers)."""
    if value is None:
        return None
    value = float(value)
    if not math.isfinite(value):
        return None
    return round(value, decimals) + 0.0


def cleaned(values, decimals: int = DECIMALS) -> np.ndarray:
    """An array of any shape as float64, rounded to ``decimals`` places, without negative zeros
    (NaN and infinities pass through: the caller decides how to write them)."""
    return np.round(np.asarray(values, dtype=np.float64), decimals) + 0.0


def clean_list(values, decimals: int = DECIMALS) -> list:
    """Nested lists of rounded floats (``clean``) for an array of any shape."""
    array = np.asarray(values, dtype=np.float64)
    if array.ndim == 0:
        return clean(array, decimals)
    return [clean_list(v, decimals) for v in array]


def clean_tree(value, decimals: int = DECIMALS):
    """A JSON-ready tree (dicts, lists, numbers, strings) with every float ``clean``ed; ints, bools
    and strings as they are."""
    if isinstance(value, dict):
        return {k: clean_tree(v, decimals) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [clean_tree(v, decimals) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return clean(value, decimals)
    return value
