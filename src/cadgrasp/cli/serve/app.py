"""The grasp service's web application: FastAPI, one router per endpoint group (``ROUTERS``).

``create_app(service)`` gives the application for a ``Service`` (its planner, limits and read
roots); FastAPI adds the OpenAPI description (``/openapi.json``) and its page (``/docs``). A new
endpoint group is a module under ``routes/`` with a ``router``, named in ``ROUTERS``.
"""
from __future__ import annotations

import dataclasses
import importlib
import os
from contextlib import asynccontextmanager

from cadgrasp import __version__
from cadgrasp.cli.serve.planner import Planner
from cadgrasp.core.errors import InputError

#: The endpoint groups, modules of ``cadgrasp.cli.serve.routes`` each with a ``router``.
ROUTERS = ["plan", "pick", "tools", "health"]


@dataclasses.dataclass
class Service:
    """What the endpoints share: the planner, the limits and where paths may be read.

    ``read_roots``: folders under which ``part_path`` may name a file (empty: uploads only);
    ``time_limit_s``: the most seconds one plan may take; ``max_upload_bytes``: the largest STEP
    upload; ``scratch``: a private folder for the uploads being planned."""

    planner: Planner
    read_roots: list[str]
    time_limit_s: float
    max_upload_bytes: int
    scratch: str

    def readable(self, path: str) -> str:
        """``path`` resolved, when it is a file under a read root; else the one-line refusal."""
        from cadgrasp.cli.serve.routes.plan import Refused

        if not self.read_roots:
            raise Refused(403, f"{path}: this server reads no paths (it was started without --read-root); "
                               "upload the file instead")
        real = os.path.realpath(path)
        if not any(os.path.commonpath([real, root]) == root for root in self.read_roots):
            raise Refused(403, f"{path}: outside the folders this server may read ({', '.join(self.read_roots)})")
        if not os.path.isfile(real):
            raise InputError("part file not found", subject=path)
        return real


def create_app(service: Service):
    from fastapi import FastAPI

    @asynccontextmanager
    async def lifespan(app):
        import anyio.to_thread

        # Every admitted request holds a thread while it waits for a worker: room for all of them.
        limiter = anyio.to_thread.current_default_thread_limiter()
        limiter.total_tokens = max(limiter.total_tokens, service.planner.jobs + service.planner.queue + 8)
        yield

    app = FastAPI(title="cadgrasp", version=__version__, lifespan=lifespan,
                  description="Grasp poses for suction cups, foam pads and parallel grippers from a part's "
                              "STEP model: the `cadgrasp plan` command as a service (docs/service.md).")
    app.state.service = service
    for name in ROUTERS:
        app.include_router(importlib.import_module(f"cadgrasp.cli.serve.routes.{name}").router)
    return app
