"""cadgrasp: grasp poses for suction cups, foam pads and parallel grippers from a part's STEP model.

    import cadgrasp
    result = cadgrasp.plan("part.step")              # built-in tool catalogue
    for grasp_set in result.grasp_sets:
        print(grasp_set.tool.name, len(grasp_set))

The names below are imported on first use: ``import cadgrasp`` (and so every command, ``--help``
and ``tools`` included) does not pay for trimesh, SciPy or OpenCASCADE until a part is loaded.
"""
__version__ = "0.1.0"

_PUBLIC = {
    "Part": "part.model", "load_part": "part.model",
    "PlanResult": "planning.pipeline", "plan": "planning.pipeline", "plan_part": "planning.pipeline",
    "PlanOptions": "families.planning",
    "load_tools": "tools",
    "pick": "cell.api",
}

__all__ = sorted([*_PUBLIC, "__version__"])


def __getattr__(name: str):
    if name not in _PUBLIC:
        raise AttributeError(f"module 'cadgrasp' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f".{_PUBLIC[name]}", __name__), name)
    globals()[name] = value
    return value
