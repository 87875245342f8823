"""Draw docs/figures/robot_frames.png: the grasp file's frame and the robot targets cadgrasp derives.

    python docs/figures/robot_frames.py

A 100 x 40 mm box seen from -Y (x to the right, z up). Two grasps, both computed by
``cadgrasp.export.robot.robot_targets``: a 30 mm foam pad (10 mm compression, tcp_offset_mm 35) on
the top face, and a cup on the +X side with the retreat along the resting pose's world up (+Z).
"""
from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cadgrasp.export.robot import robot_targets  # noqa: E402
from cadgrasp.core.frames import matrices_from_quaternions  # noqa: E402
from cadgrasp.families.sponge.spec import FoamPad  # noqa: E402
from cadgrasp.families.suction.spec import SuctionCup  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))


def _arrow(ax, origin, direction, colour, label, length=14.0, offset=(2.0, 2.0)):
    o, d = np.asarray(origin)[[0, 2]], np.asarray(direction)[[0, 2]] * length
    ax.annotate("", xy=o + d, xytext=o, arrowprops=dict(arrowstyle="-|>", color=colour, lw=1.8))
    ax.text(*(o + d + np.asarray(offset)), label, color=colour, fontsize=9)


def _point(ax, p, label, colour="black", dx=3.0, dz=-1.0, marker="o"):
    ax.plot(p[0], p[2], marker, color=colour, ms=5)
    ax.text(p[0] + dx, p[2] + dz, label, fontsize=9, color=colour)


def main(path: str = os.path.join(HERE, "robot_frames.png")) -> str:
    foam = FoamPad(name="foam", width_mm=30, height_mm=30, penetration_mm=10, min_coverage=0.5, tcp_offset_mm=35)
    cup = SuctionCup(name="cup", diameter_mm=20, penetration_mm=0.5)
    top = robot_targets(foam, [[-20.0, 0.0, 20.0]], [[0.0, 0.0, 0.0, 1.0]])
    # +X face: the grasp frame's +Z is +X, its +X is -Z (a quarter turn about +Y)
    side_q = [0.0, np.sin(np.pi / 4), 0.0, np.cos(np.pi / 4)]
    side = robot_targets(cup, [[50.0, 0.0, 0.0]], [side_q], up=np.array([0.0, 0.0, 1.0]), retreat_mm=40)

    fig, ax = plt.subplots(figsize=(9, 6.4), dpi=110)
    ax.add_patch(plt.Rectangle((-50, -20), 100, 40, facecolor="#d9dee8", edgecolor="#55607a"))
    ax.text(-45, -15, "part (STEP frame, mm)", fontsize=9, color="#55607a")
    ax.plot([-70, 110], [-20, -20], color="#8a6d3b", lw=3)
    ax.text(60, -27, "support (world z = 0 of the pose)", fontsize=8, color="#8a6d3b")

    # label offsets (mm) per grasp: position, normal, TCP +Z, tcp, retreat
    labels = {"foam": ((2, 2), (-6, 2), (1, -4), (-12, -5), (3, -6)),
              "cup": ((3, 3), (2, -5), (-30, 3), (2, -5), (3, 3))}
    for targets, contact, q, name in ((top, [-20.0, 0.0, 20.0], [0, 0, 0, 1.0], "foam"),
                                      (side, [50.0, 0.0, 0.0], side_q, "cup")):
        at_position, at_normal, at_z, at_tcp, at_retreat = labels[name]
        grasp = matrices_from_quaternions(np.array([q]))[0]
        tcp = matrices_from_quaternions(targets.quaternions)[0]
        _point(ax, contact, "position", dx=at_position[0], dz=at_position[1])
        _arrow(ax, contact, grasp[:, 2], "#999999", "normal = file +Z", length=10, offset=at_normal)
        _arrow(ax, targets.tcp[0], tcp[:, 2], "#c0392b", "TCP +Z (into part)", length=12, offset=at_z)
        _arrow(ax, targets.tcp[0], tcp[:, 0], "#2471a3", "TCP +X", length=12, offset=(1, 1))
        _point(ax, targets.tcp[0], "tcp", colour="#c0392b", dx=at_tcp[0], dz=at_tcp[1])
        _point(ax, targets.pre_grasp[0], "pre_grasp", colour="#1e8449", marker="s")
        _point(ax, targets.retreat[0], "retreat", colour="#7d3c98", marker="^", dx=at_retreat[0], dz=at_retreat[1])
        ax.plot(*np.array([targets.pre_grasp[0], targets.tcp[0]])[:, [0, 2]].T, ":", color="#1e8449")
        ax.plot(*np.array([targets.tcp[0], targets.retreat[0]])[:, [0, 2]].T, "--", color="#7d3c98", lw=1)
        if targets.flange is not None:
            _point(ax, targets.flange["grasp"][0], "flange (tcp_offset_mm)", colour="#555555", marker="D")
    ax.text(-68, 93, "foam pad, top face: tcp pressed penetration_mm = 10 mm in;\n"
                     "pre_grasp and retreat 50 mm back along the approach (no pose)", fontsize=8)
    ax.text(58, 62, "cup, +X side, resting pose chosen:\nretreat 40 mm along world up", fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlim(-75, 125)
    ax.set_ylim(-32, 105)
    ax.set_xlabel("x, mm")
    ax.set_ylabel("z, mm")
    ax.set_title("Grasp file frame (+Z out of the part) and robot TCP frame (+Z into it), seen from -Y")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


if __name__ == "__main__":
    print(main())
