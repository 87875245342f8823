"""The cell: a part picked in a robot cell, among bins, boxes, cylinders, fixtures and other parts.

``scene`` reads a scene file (``scene.schema.json``), ``grasps`` a grasp file with its part,
``picking`` chooses among the planned grasps in a part pose (``api.pick``), ``answer`` writes the
result; the distance bounds behind the collision rules are in ``fields``, ``trees`` and ``bounds``.
See docs/pick.md.
"""
