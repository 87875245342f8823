"""The statics of a held part (core/statics.py): loads and holding checks with analytic answers."""
from __future__ import annotations

import numpy as np
import pytest

from cadgrasp.core import statics
from cadgrasp.core.physics import G

MASS_G = 1000.0                      # 1 kg
W = MASS_G / 1000.0 * (G + 5.0)       # N at a = 5 m/s^2


def test_loads_split_along_and_across_each_axis_for_every_gravity_direction():
    com = np.zeros(3)
    points = np.array([[0.0, 0.0, 10.0], [50.0, 0.0, 0.0]])      # on top, on the +X side
    axes = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    downs = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])       # resting on -Z, resting on -X
    loads = statics.grasp_loads(MASS_G, com, points, axes, downs, 5.0)
    assert loads.axial_n.shape == (2, 2)
    # The top cup lifted straight up carries the whole load as pull; turned on its side, as shear.
    assert loads.axial_n[0] == pytest.approx([W, 0.0])
    assert loads.lateral_n[0] == pytest.approx([0.0, W])
    # The side cup (50 mm from the centre of mass): shear and a 50 mm peel lever when the part
    # lies on -Z, pull when it lies on -X.
    assert loads.axial_n[1] == pytest.approx([0.0, W])
    assert loads.lateral_n[1] == pytest.approx([W, 0.0])
    assert loads.bending_nm[1] == pytest.approx([W * 0.05, 0.0])
    assert loads.bending_nm[0] == pytest.approx([0.0, W * 0.01])
    assert np.allclose(loads.twist_nm, 0.0)
    # One set of directions per grasp gives the same numbers.
    per_grasp = statics.grasp_loads(MASS_G, com, points, axes, np.broadcast_to(downs, (2, 2, 3)), 5.0)
    assert np.allclose(per_grasp.lateral_n, loads.lateral_n)


def test_a_cup_on_a_vertical_face_needs_m_g_plus_a_s_over_mu():
    loads = statics.grasp_loads(MASS_G, np.zeros(3), [[50.0, 0.0, 0.0]], [[1.0, 0.0, 0.0]], [[0.0, 0.0, -1.0]])
    need = W * 2.0 / 0.5
    for force, holds in ((need * 0.99, False), (need * 1.01, True)):
        verdict = statics.vacuum_holds(loads, force, 0.5, 2.0, edge_mm=10.0, twist_mm=5.0, rated_torque_nm=10.0)
        assert bool(verdict.ok[0, 0]) is holds
        if not holds:
            assert verdict.limit[0, 0] == statics.SHEAR
            assert verdict.need[0, 0] == pytest.approx(2.0 * W)
            assert verdict.have[0, 0] == pytest.approx(0.5 * force)
            text = statics.describe(verdict.limit[0, 0], verdict.need[0, 0], verdict.have[0, 0])
            assert text == f"needs {2 * W:.3g} N across the lip, holds {0.5 * force:.3g} N"


def test_a_lip_peels_about_its_nearest_edge_with_what_the_pull_leaves():
    # Cup on top, 40 mm off the centre of mass: pull W, peel W * 0.04 N*m; lip edge 10 mm out.
    loads = statics.grasp_loads(MASS_G, np.zeros(3), [[40.0, 0.0, 10.0]], [[0.0, 0.0, 1.0]], [[0.0, 0.0, -1.0]])
    # S (W 0.04) <= (F - S W) 0.010  ->  F >= S W (1 + 4) = 10 W
    for force, holds in ((10 * W * 0.99, False), (10 * W * 1.01, True)):
        verdict = statics.vacuum_holds(loads, force, 0.5, 2.0, edge_mm=10.0, twist_mm=5.0)
        assert bool(verdict.ok[0, 0]) is holds
    verdict = statics.vacuum_holds(loads, 10 * W * 0.99, 0.5, 2.0, edge_mm=10.0, twist_mm=5.0)
    assert verdict.limit[0, 0] == statics.PEEL
    # Rated for torque T: S W 0.04 <= T (1 - S W / F); with F = 4 S W that is T >= 4/3 S W 0.04.
    t = 4.0 / 3.0 * 2.0 * W * 0.04
    for rating, holds in ((t * 0.99, False), (t * 1.01, True)):
        verdict = statics.vacuum_holds(loads, 8 * W, 0.5, 2.0, 10.0, 5.0, rated_torque_nm=rating)
        assert bool(verdict.ok[0, 0]) is holds
    # Less force than S times the pull fails on the pull first.
    verdict = statics.vacuum_holds(loads, 1.9 * W, 0.5, 2.0, 10.0, 5.0)
    assert verdict.limit[0, 0] == statics.PULL and verdict.need[0, 0] / verdict.have[0, 0] == pytest.approx(2.0 / 1.9)
    assert np.isinf(verdict.utilisation[0, 0])  # nothing is left to press the lip: it peels at any moment


def test_gripper_on_a_bar_tilted_45_degrees_holds_by_the_friction_its_pads_have_left():
    # Closing axis 45 deg from horizontal, centre of mass on the contact line: the load splits
    # W / sqrt 2 along the pads and W / sqrt 2 along the closing axis, which unloads one pad:
    # S W / sqrt 2 <= mu (2 F - S W / sqrt 2)  ->  F >= S W (1 + mu) / (2 sqrt 2 mu).
    closing = np.array([[1.0, 0.0, 1.0]]) / np.sqrt(2.0)
    loads = statics.grasp_loads(MASS_G, np.zeros(3), [[0.0, 0.0, 0.0]], closing, [[0.0, 0.0, -1.0]])
    assert loads.lateral_n[0, 0] == pytest.approx(W / np.sqrt(2)) and abs(loads.axial_n[0, 0]) == pytest.approx(W / np.sqrt(2))
    mu, s = 0.5, 2.0
    grip = s * W * (1 + mu) / (2 * np.sqrt(2) * mu)
    for force, holds in ((grip * 0.99, False), (grip * 1.01, True)):
        verdict = statics.grip_holds(loads, force, mu, s, twist_mm=10.0)
        assert bool(verdict.ok[0, 0]) is holds
    # A grip below S x the closing-axis share lets the part push a finger open.
    verdict = statics.grip_holds(loads, 0.9 * s * W / np.sqrt(2), mu, s, twist_mm=10.0)
    assert verdict.limit[0, 0] == statics.CLOSING


def test_twist_about_the_contact_line_shares_the_pads_friction():
    # Horizontal closing axis along X through the origin, centre of mass 50 mm out along Y: the
    # weight (down -Z) twists about X by W * 0.05 N*m and pulls W along the pads.
    loads = statics.grasp_loads(MASS_G, [0.0, 50.0, 0.0], [[0.0, 0.0, 0.0]], [[1.0, 0.0, 0.0]], [[0.0, 0.0, -1.0]])
    assert loads.twist_nm[0, 0] == pytest.approx(W * 0.05) and loads.axial_n[0, 0] == pytest.approx(0.0)
    mu, s, r = 0.5, 2.0, 10.0
    # (S W / (2 mu F))^2 + (S W 0.05 / (2 mu F 0.01))^2 <= 1  ->  F >= S W sqrt(1 + 25) / (2 mu)
    grip = s * W * np.sqrt(26.0) / (2 * mu)
    for force, holds in ((grip * 0.99, False), (grip * 1.01, True)):
        verdict = statics.grip_holds(loads, force, mu, s, twist_mm=r)
        assert bool(verdict.ok[0, 0]) is holds
    assert statics.grip_holds(loads, grip * 0.99, mu, s, twist_mm=r).limit[0, 0] == statics.TWIST
