"""cadgrasp: grasp poses for suction cups, foam pads and parallel grippers from a part's STEP model.

    import cadgrasp
    result = cadgrasp.plan("part.step")              # built-in tool catalogue
    for grasp_set in result.grasp_sets:
        print(grasp_set.tool.name, len(grasp_set))
"""
__version__ = "0.1.0"

from .part import Part, load_part  # noqa: E402
from .pipeline import PlanResult, plan, plan_part  # noqa: E402
from .planners.base import PlanOptions  # noqa: E402
from .tools import load_tools  # noqa: E402

__all__ = ["Part", "PlanOptions", "PlanResult", "__version__", "load_part", "load_tools", "plan", "plan_part"]
