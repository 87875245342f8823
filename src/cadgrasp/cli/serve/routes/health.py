"""``GET /health``: the service is up; its workers, queue and cache."""
from __future__ import annotations

from fastapi import APIRouter, Request

from cadgrasp import __version__

router = APIRouter()


@router.get("/health", summary="Whether the service is up, and how busy")
def health(request: Request) -> dict:
    planner = request.app.state.service.planner
    return {"status": "ok", "version": __version__, "workers": planner.jobs, "running": planner.running,
            "waiting": planner.waiting, "queue": planner.queue, "cached_parts": len(planner.cache)}
