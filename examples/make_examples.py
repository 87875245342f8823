"""Regenerate the bundled example parts with cadgrasp's own builders: python examples/make_examples.py"""
from __future__ import annotations

from pathlib import Path

from cadgrasp.cad import shapes

HERE = Path(__file__).resolve().parent


def mounting_plate():
    """160 x 100 x 8 mm plate, four 9 mm bolt holes, a 30 mm boss 20 mm high off centre, a 20 x 6 mm slot."""
    plate = shapes.box(160, 100, 8, -80, -50, 0)
    for x, y in [(-65, -35), (65, -35), (-65, 35), (65, 35)]:
        plate = shapes.cut(plate, shapes.cylinder(4.5, 10, (x, y, -1)))
    plate = shapes.fuse(plate, shapes.cylinder(15, 20, (35, 0, 8)))
    plate = shapes.cut(plate, shapes.cylinder(6, 30, (35, 0, -1)))
    return shapes.cut(plate, shapes.box(20, 6, 10, -40, 20, -1))


def fixture():
    """300 x 200 x 15 mm base plate with a 5 x 3 grid of 12 mm locating pins, 30 mm high: what
    stands beside the bin of the example cell (examples/cell/scene.json)."""
    plate = shapes.box(300, 200, 15, -150, -100, 0)
    pins = [shapes.cylinder(6, 30, (x, y, 15)) for x in (-120, -60, 0, 60, 120) for y in (-70, 0, 70)]
    return shapes.fuse_all([plate, *pins])


if __name__ == "__main__":
    print(shapes.write_step(mounting_plate(), str(HERE / "mounting_plate.step")))
    print(shapes.write_step(fixture(), str(HERE / "cell" / "fixture.step")))
