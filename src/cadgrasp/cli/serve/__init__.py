"""``cadgrasp serve``: the grasp service, an HTTP JSON API for repeated plans (docs/service.md).

It listens on a Unix socket (default: ``cadgrasp.sock`` in ``$XDG_RUNTIME_DIR``, else in a private
temporary folder), mode 0700 so only its user can connect, or on loopback TCP (``--port``); it
has no authentication, so it never listens beyond the machine. It keeps OpenCASCADE and the
planners imported (in a fork server its plans' children come from) and a cache of the parts it
read, and runs until SIGTERM or Ctrl-C, which stop it once the plans in flight are answered.
It prints one line when it is ready to serve: ``cadgrasp serve: listening on URL ...``.
"""
from __future__ import annotations

import os
import signal
import socket
import tempfile

from cadgrasp.cli.common import positive_seconds
from cadgrasp.core.errors import InputError

SOCKET_NAME = "cadgrasp.sock"
DEFAULT_QUEUE = 32
DEFAULT_CACHE_PARTS = 32
DEFAULT_TIME_LIMIT_S = 300.0
DEFAULT_MAX_UPLOAD_MB = 200.0
_LOOPBACK = ("127.0.0.1", "::1", "localhost")


def register(subparsers) -> None:
    parser = subparsers.add_parser("serve", help="run the grasp service (HTTP JSON API on a Unix socket or "
                                                 "loopback) for repeated plans; see docs/service.md")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--socket", metavar="PATH", help="Unix socket to listen on (default: "
                                                        f"$XDG_RUNTIME_DIR/{SOCKET_NAME}, else in a private "
                                                        "temporary folder); created with mode 0700")
    where.add_argument("--port", type=int, help="listen on TCP port N of --host instead (0: any free port)")
    parser.add_argument("--host", default="127.0.0.1", help="with --port: the loopback address (default 127.0.0.1)")
    parser.add_argument("--jobs", type=int, help="plans at once (default: the usable cores)")
    parser.add_argument("--queue", type=int, default=DEFAULT_QUEUE,
                        help=f"plans that may wait for a worker; more are answered 503 (default {DEFAULT_QUEUE})")
    parser.add_argument("--cache-parts", type=int, default=DEFAULT_CACHE_PARTS,
                        help=f"parts kept read, by content and load options (default {DEFAULT_CACHE_PARTS})")
    parser.add_argument("--time-limit", type=positive_seconds, default=DEFAULT_TIME_LIMIT_S, metavar="S",
                        help=f"most seconds one plan may take; a request may ask for less "
                             f"(default {DEFAULT_TIME_LIMIT_S:g})")
    parser.add_argument("--max-upload-mb", type=float, default=DEFAULT_MAX_UPLOAD_MB,
                        help=f"largest STEP upload in MB (default {DEFAULT_MAX_UPLOAD_MB:g})")
    parser.add_argument("--read-root", action="append", default=[], metavar="DIR",
                        help="a folder whose files a request may name by path (repeatable; default: none, "
                             "uploads only)")
    parser.set_defaults(run=run)


def run(args) -> int:
    try:
        import uvicorn

        from cadgrasp.cli.serve.app import Service, create_app
        from cadgrasp.cli.serve.planner import Planner
    except ImportError as error:
        raise InputError(f'cadgrasp serve needs the serve extra ({error.name} is missing): '
                         'pip install "cadgrasp[serve]"') from None
    import shutil

    from cadgrasp.runtime.forked import usable_cores

    jobs = args.jobs or usable_cores()
    if jobs < 1 or args.queue < 0 or args.cache_parts < 0 or not args.max_upload_mb > 0:
        raise InputError("--jobs must be >= 1, --queue and --cache-parts >= 0, --max-upload-mb > 0")
    roots = [_read_root(folder) for folder in args.read_root]
    listener, url, made = _listen(args)
    scratch = tempfile.mkdtemp(prefix="cadgrasp-serve-")
    try:
        planner = Planner(jobs, args.queue, args.cache_parts)
        seconds = planner.start()
        service = Service(planner=planner, read_roots=roots, time_limit_s=args.time_limit,
                          max_upload_bytes=int(args.max_upload_mb * 1e6), scratch=scratch)
        server = uvicorn.Server(uvicorn.Config(create_app(service), log_level="warning", access_log=False))
        stopped = _stop_signals()
        print(f"cadgrasp serve: listening on {url} ({jobs} workers, queue {args.queue}; "
              f"ready in {seconds:.1f} s)", flush=True)
        server.run(sockets=[listener])
        print(f"cadgrasp serve: stopped{' by ' + stopped[0] if stopped else ''}", flush=True)
    finally:
        listener.close()
        for made_path in made:  # the socket file, then the private folder made for it
            _remove(made_path)
        shutil.rmtree(scratch, ignore_errors=True)
    return 0


def _stop_signals() -> list[str]:
    """SIGTERM and SIGINT stop the server (uvicorn handles them while it runs and passes them on
    once it has stopped, to the handlers set here): the names of those that came."""
    came: list[str] = []
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda number, frame: came.append(signal.Signals(number).name))
    return came


def _read_root(folder: str) -> str:
    real = os.path.realpath(folder)
    if not os.path.isdir(real):
        raise InputError("--read-root is not a folder", subject=folder)
    return real


def _listen(args) -> tuple[socket.socket, str, list[str]]:
    """(the listening socket, its URL for ``plan --server``, the files and folders made for it,
    to remove at the end)."""
    if args.port is not None:
        if args.host not in _LOOPBACK:
            raise InputError(f"--host {args.host}: the service has no authentication and listens on "
                             "loopback only (127.0.0.1 or ::1)")
        family = socket.AF_INET6 if ":" in args.host else socket.AF_INET
        listener = socket.socket(family, socket.SOCK_STREAM)
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            listener.bind((args.host, args.port))
        except OSError as error:
            listener.close()
            raise InputError(f"cannot listen on {args.host}:{args.port}: {error.strerror}") from None
        listener.listen(128)
        host, port = listener.getsockname()[:2]
        return listener, f"http://{'[' + host + ']' if ':' in host else host}:{port}", []
    folders = []
    if args.socket is not None:
        path = os.path.abspath(args.socket)
    else:
        runtime = os.environ.get("XDG_RUNTIME_DIR")
        if runtime and os.path.isdir(runtime) and os.stat(runtime).st_uid == os.getuid():
            path = os.path.join(runtime, SOCKET_NAME)
        else:  # a new private (0700) folder
            folders.append(tempfile.mkdtemp(prefix="cadgrasp-"))
            path = os.path.join(folders[0], SOCKET_NAME)
    return _unix_listener(path), f"unix:{path}", [path, *folders]


def _unix_listener(path: str) -> socket.socket:
    """A listening Unix socket at ``path``, mode 0700; a stale socket file there (nobody listens)
    is replaced, a live one is an error."""
    if os.path.exists(path):
        probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            probe.connect(path)
            raise InputError("a server listens there already; give another --socket", subject=path)
        except (ConnectionRefusedError, FileNotFoundError):
            _remove(path)
        finally:
            probe.close()
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    old = os.umask(0o077)  # no moment in which the socket file is open to others
    try:
        listener.bind(path)
    except OSError as error:
        listener.close()
        raise InputError(f"cannot listen there: {error.strerror}", subject=path) from None
    finally:
        os.umask(old)
    os.chmod(path, 0o700)
    listener.listen(128)
    return listener


def _remove(path: str) -> None:
    try:
        os.rmdir(path) if os.path.isdir(path) else os.unlink(path)
    except FileNotFoundError:
        pass
