"""``POST /plan``: one part's grasp file, exactly as ``cadgrasp plan`` writes it (timings aside).

The request is a multipart form (``docs/service.md``): the STEP file as ``part`` (an upload) or
``part_path`` (a file the server may read: under one of its ``--read-root`` folders),
``part_name`` (what the grasp file and the messages call the part; default: the upload's file
name or ``part_path``), the tools as ``tool_file`` uploads (tool files' JSON; with
``tool_folder``, the files of that folder) and/or ``tool`` (built-in catalogue names; neither:
the whole catalogue), and ``options`` (a JSON object of the ``plan`` command's options,
``serve/options.py``). Everything is data: nothing in a request is run.

Answers: 200 with the grasp file's JSON; 400 with the command's one-line message for bad input
(a corrupt or unreadable STEP file, a bad tool file or option); 403 for a path outside the read
roots; 413 for an upload over the limit; 503 when every worker is busy and the queue is full;
504 when the plan ran past its time limit; 500 when the planner crashed (naming the stage).
"""
from __future__ import annotations

import json
import os
import tempfile

from fastapi import APIRouter, File, Form, Request, UploadFile
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse, Response

from cadgrasp.batch.isolated import ChildCrashed, TimeLimitExceeded
from cadgrasp.cli.common import part_kwargs, plan_options
from cadgrasp.cli.serve import options as plan_request
from cadgrasp.cli.serve.planner import Busy, PlanJob
from cadgrasp.core.errors import InputError

router = APIRouter()

_ANSWERS = {400: "bad input: the command's one-line message", 403: "a path outside the read roots",
            413: "an upload over the size limit", 500: "the planner crashed (the stage is named)",
            503: "every worker busy and the queue full", 504: "the plan ran past its time limit"}


class Refused(Exception):
    """A request answered with ``status`` and the one-line ``message``."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status


@router.post("/plan", response_class=Response, summary="Plan grasps for one STEP part",
             responses={200: {"content": {"application/json": {}}, "description": "the grasp file"},
                        **{code: {"description": text} for code, text in _ANSWERS.items()}})
async def plan(request: Request,
               part: UploadFile | None = File(None, description="the STEP file"),
               part_path: str | None = Form(None, description="a STEP file the server may read, instead of part"),
               part_name: str | None = Form(None, description="what the grasp file and messages call the part"),
               tool_file: list[UploadFile] | None = File(None, description="tool files (JSON)"),
               tool_folder: str | None = Form(None, description="the folder the tool files are (a folder's tools)"),
               tool: list[str] | None = Form(None, description="built-in catalogue tool names"),
               options: str | None = Form(None, description="JSON object of plan options")) -> Response:
    service = request.app.state.service
    try:
        with tempfile.TemporaryDirectory(prefix="upload-", dir=service.scratch) as scratch:
            job, content = await _job(service, scratch, part, part_path, part_name, tool_file, tool_folder,
                                      tool, options)
            with service.planner.admitted():
                text = await run_in_threadpool(service.planner.plan, job, content)
    except Refused as refused:
        return _refusal(refused.status, str(refused))
    except Busy:
        return _refusal(503, f"busy: {service.planner.jobs} plans running and {service.planner.queue} waiting; "
                             "try again later")
    except TimeLimitExceeded as error:
        return _refusal(504, str(error))
    except InputError as error:
        return _refusal(400, str(error))
    except ChildCrashed as error:
        return _refusal(500, str(error))
    return Response(text, media_type="application/json")


def _refusal(status: int, message: str) -> JSONResponse:
    return JSONResponse({"detail": " ".join(message.split())}, status_code=status)


async def _job(service, scratch: str, part, part_path, part_name, tool_files, tool_folder, tool_names,
               options) -> tuple[PlanJob, bytes]:
    """The PlanJob of a request and the part file's bytes; Refused or InputError for a bad one."""
    args = plan_request.from_request(_json_object(options))
    tools = await _tools(tool_files, tool_folder, tool_names)
    if (part is None) == (part_path is None):
        raise InputError("give the STEP file as part (an upload) or as part_path, one of them")
    if part is not None:
        name = part_name or part.filename or "part.step"
        source = os.path.join(scratch, os.path.basename(name) or "part.step")
        content = await _upload(part, service.max_upload_bytes, name)
        with open(source, "wb") as handle:
            handle.write(content)
    else:
        name, source = part_name or part_path, service.readable(part_path)
        with open(source, "rb") as handle:
            content = handle.read()
    limit = service.time_limit_s if args.time_limit is None else min(args.time_limit, service.time_limit_s)
    job = PlanJob(source=source, name=name, load=part_kwargs(args), spacing=args.spacing,
                  options=plan_options(args), tools=tools, time_limit_s=limit)
    return job, content


def _json_object(text: str | None) -> dict:
    if text is None or not text.strip():
        return {}
    try:
        return json.loads(text)
    except json.JSONDecodeError as error:
        raise InputError(f"options are not valid JSON ({error.msg})") from None


async def _upload(upload: UploadFile, limit: int, name: str) -> bytes:
    content = await upload.read(limit + 1)
    if len(content) > limit:
        raise Refused(413, f"{name}: larger than the server's upload limit of {limit / 1e6:g} MB")
    return content


async def _tools(tool_files, folder: str | None, names) -> list:
    """The request's ToolSpecs: its tool files (as ``load_tools`` reads them) and catalogue names,
    in that order; the whole catalogue when it names none."""
    from cadgrasp.tools import builtin_catalogue
    from cadgrasp.tools.loader import tools_of_files, unique_names

    tools = []
    if tool_files:
        files = [(upload.filename or f"tool_file[{i}]", await upload.read()) for i, upload in enumerate(tool_files)]
        tools += tools_of_files(files, folder)
    if names:
        catalogue = {tool.name: tool for tool in builtin_catalogue()}
        unknown = [name for name in names if name not in catalogue]
        if unknown:
            raise InputError(f"unknown catalogue tool {', '.join(map(repr, unknown))}; "
                             f"known: {', '.join(catalogue)} (GET /tools)")
        tools += [catalogue[name] for name in names]
    return unique_names(tools, None) if tools else builtin_catalogue()
