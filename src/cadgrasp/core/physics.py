"""Forces, torques and safety factors. Every unit conversion of cadgrasp lives here.

Internal units: length mm, mass g, force N, torque N*m. The thesis-compatible export writes torque
in g*mm, which means gram-force times millimetre (1 N*m = 101971.6 g*mm).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

# NumPy is imported where it is used: the command line reads the defaults below before it starts
# the work, and its start-up is on every plan's critical path (``cli/read_ahead.py``).
G = 9.80665                      # m/s^2, standard gravity
NM_TO_GMM = 1000.0 * 1000.0 / G  # N*m -> gram-force * mm
DEFAULT_SAFETY_FACTOR = 2.0      # required holding force = S x the load
DEFAULT_ACCELERATION = 5.0       # m/s^2, the robot's vertical acceleration while lifting


def weight_n(mass_g: float) -> float:
    return mass_g / 1000.0 * G


def lift_load_n(mass_g: float, acceleration: float = DEFAULT_ACCELERATION) -> float:
    """Force (N) a tool must carry to lift the part vertically at ``acceleration`` m/s^2."""
    return mass_g / 1000.0 * (G + acceleration)


def required_force_n(mass_g: float, acceleration: float = DEFAULT_ACCELERATION,
                     safety_factor: float = DEFAULT_SAFETY_FACTOR) -> float:
    """m * (g + a) * S, in N."""
    return lift_load_n(mass_g, acceleration) * safety_factor


def lever_mm(points: np.ndarray, axes: np.ndarray, centre_of_mass: np.ndarray) -> np.ndarray:
    """Distance (mm) of the centre of mass from each grasp axis: |(c - p) x n| for unit n."""
    import numpy as np

    return np.linalg.norm(np.cross(centre_of_mass - points, axes), axis=-1)


def peel_torque_nm(mass_g: float, lever: np.ndarray, acceleration: float = 0.0) -> np.ndarray:
    """m * (g + a) * lever, in N*m, for lever in mm: the static peel torque when a = 0, the torque
    during a vertical lift accelerating at a m/s^2 otherwise (the planner checks the latter)."""
    import numpy as np

    return lift_load_n(mass_g, acceleration) * np.asarray(lever) / 1000.0


def vacuum_force_n(vacuum_kpa: float, area_mm2) -> np.ndarray:
    """Pressure difference x area: kPa * mm^2 = 1e3 N/m^2 * 1e-6 m^2 = 1e-3 N."""
    import numpy as np

    return vacuum_kpa * np.asarray(area_mm2) * 1e-3


def friction_grip_n(friction_coefficient: float, grip_force_n: float) -> float:
    """2 mu F, in N: what two pads pressed with F each can carry along their faces by friction."""
    return 2.0 * friction_coefficient * grip_force_n


def nm_to_gmm(torque_nm):
    import numpy as np

    return np.asarray(torque_nm) * NM_TO_GMM
