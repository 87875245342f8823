"""``POST /pick``: the picks of a planned part lying in a cell, as ``cadgrasp pick`` writes them.

The request is a JSON object (``docs/pick.md``): ``grasps_path`` (a grasp file), ``scene_path``
(a scene file) and, optionally, ``part_path`` (the planned STEP file, when not where the grasp
file says), each a file the server may read (under one of its ``--read-root`` folders, as are the
files the scene names), ``part_pose`` (a 4 x 4 matrix as nested lists, 7 numbers x, y, z, qx,
qy, qz, qw, or the text ``--part-pose`` takes: a resting pose id with ``at``), and the command's
options by name. The scene and the grasp file are read once and kept (``cell/api.py``: keyed by
path, size and modification time), so later picks in the same cell take milliseconds.

Answers: 200 with the answer's JSON (an empty answer is an answer); 400 with the command's
one-line message for bad input; 403 for a path outside the read roots; 422 for a request that
is not the object described.
"""
from __future__ import annotations

import json
import os
import threading
from typing import Literal

from fastapi import APIRouter, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel, Field

from cadgrasp.cli.serve.routes.plan import Refused
from cadgrasp.core.errors import InputError

router = APIRouter()
#: Reading a scene or a grasp file runs OpenCASCADE for its STEP files: one reading at a time.
_READING = threading.Lock()


class PickRequest(BaseModel):
    """The body of ``POST /pick`` (module doc); the options are ``cadgrasp pick``'s."""

    grasps_path: str = Field(description="a grasp file written by cadgrasp plan")
    scene_path: str = Field(description="a scene file (docs/pick.md)")
    part_pose: list[list[float]] | list[float] | str | int = Field(
        description="part -> scene: 4 x 4 rows, [x, y, z, qx, qy, qz, qw], or a resting pose id with at")
    at: str | None = Field(None, description="x,y,z,yaw placing a resting pose")
    part_path: str | None = Field(None, description="the planned STEP file, when not the grasp file's cad_file_path")
    tools: list[str] | None = Field(None, description="choose only among these tools (names or tool_K)")
    top: int | None = Field(None, description="keep at most this many picks")
    max_tilt_deg: float = 60.0
    clearance_mm: float = 2.0
    retreat: Literal["approach", "up"] = "approach"
    safety: float | None = Field(None, description="force safety factor (default: the plan's)")
    accel: float | None = Field(None, description="lift acceleration, m/s^2 (default: the plan's)")
    frame: str = "base"
    min_robustness: float | None = Field(None, description="share of perturbed placements a pick must pass")


def _scene_files(service, scene_path: str) -> None:
    """Every file a scene names must be one the server may read, as the scene itself."""
    try:
        with open(scene_path, encoding="utf-8") as handle:
            document = json.load(handle)
    except (OSError, ValueError):
        return  # the scene reader names the problem
    folder = os.path.dirname(scene_path)
    entries = (document.get("obstacles") or []) + (document.get("parts") or []) if isinstance(document, dict) else []
    for entry in entries:
        if isinstance(entry, dict) and isinstance(entry.get("file"), str):
            path = os.path.join(folder, entry["file"])
            if os.path.exists(path):
                service.readable(path)


def _answer(service, body: PickRequest) -> str:
    from cadgrasp.cell import api
    from cadgrasp.cell.answer import to_document

    grasps_path, scene_path = service.readable(body.grasps_path), service.readable(body.scene_path)
    part_path = service.readable(body.part_path) if body.part_path else None
    _scene_files(service, scene_path)
    with _READING:
        scene = api.load_scene(scene_path)
        grasps = api.load_grasps(grasps_path, part_path)
    if part_path is None:
        service.readable(grasps.part.path)
    answer = api.pick(grasps, scene, body.part_pose, at=body.at, tools=body.tools, top=body.top,
                      max_tilt_deg=body.max_tilt_deg, clearance_mm=body.clearance_mm, retreat=body.retreat,
                      safety_factor=body.safety, acceleration=body.accel, frame=body.frame,
                      min_robustness=body.min_robustness)
    return json.dumps(to_document(answer), allow_nan=False)


@router.post("/pick", response_class=Response, summary="Choose among a part's planned grasps as it lies in a cell",
             responses={200: {"content": {"application/json": {}}, "description": "the picks (docs/pick.md)"},
                        400: {"description": "bad input: the command's one-line message"},
                        403: {"description": "a path outside the read roots"}})
async def pick(request: Request, body: PickRequest) -> Response:
    service = request.app.state.service
    try:
        text = await run_in_threadpool(_answer, service, body)
    except Refused as refused:
        return JSONResponse({"detail": " ".join(str(refused).split())}, status_code=refused.status)
    except (InputError, ValueError, FileNotFoundError) as error:
        return JSONResponse({"detail": " ".join(str(error).split())}, status_code=400)
    return Response(text, media_type="application/json")
