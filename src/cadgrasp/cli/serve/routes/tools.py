"""``GET /tools``: the built-in tool catalogue, as ``cadgrasp tools --json`` prints it."""
from __future__ import annotations

from fastapi import APIRouter

router = APIRouter()


@router.get("/tools", summary="The built-in tool catalogue (native tool-file format)")
def tools() -> list[dict]:
    from cadgrasp.tools import builtin_catalogue

    return [tool.model_dump(mode="json", exclude_none=True) for tool in builtin_catalogue()]
