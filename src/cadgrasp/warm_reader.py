"""A reader that stays warm: OpenCASCADE imported once, then one fork per part.

Importing OpenCASCADE takes 0.6-0.9 s of every ``plan`` process, more than reading most parts. So
the first ``plan`` leaves a *warm reader* behind: a process forked from its early reader
(``read_ahead``) once OpenCASCADE is imported and before anything is read, so it holds no
OpenCASCADE thread and forks safely. A later ``plan`` connects to it, and it forks a reader for
that connection, which reads the part exactly as an early reader does (the same ``read_ahead``
code) and answers through the socket. The warm reader itself never reads a file.

The socket lives in Linux's abstract namespace under a name made of what the reading depends on:
this user, the interpreter, cadgrasp's files (their sizes and modification times), OpenCASCADE's
build, the mount namespace the paths are opened in and the ``CADGRASP_`` settings of the
environment. Another version of the code makes another
name, so a plan never talks to a reader of other code; each side also checks that the other runs
as the same user. A plan that finds no warm reader, or one that does not answer within
``GREETING_S``, reads the part itself.

The warm reader ends ``CADGRASP_WARM_READER_S`` seconds (default ``DEFAULT_IDLE_S``) after its last
plan; 0 keeps none. On SIGTERM it takes no new plans and ends when the ones it serves are done.
Its process name is ``cadgrasp-reader``.
"""
from __future__ import annotations

import ctypes
import hashlib
import importlib.util
import math
import os
import select
import signal
import socket
import struct
import sys
import time

from . import forked

#: Environment variable: seconds the warm reader waits for the next plan; 0 (or not a number) = none.
IDLE_ENV = "CADGRASP_WARM_READER_S"
DEFAULT_IDLE_S = 600.0
#: Seconds a plan waits for a warm reader's fork to greet it before it reads the part itself.
GREETING_S = 2.0
#: What a warm reader's fork tells first, before it is asked for a part.
GREETING = "cadgrasp warm reader"
#: The request that ends the warm reader (``stop``).
STOP = "stop"
PROCESS_NAME = b"cadgrasp-reader"
_PR_SET_NAME = 15
_BACKLOG = 16


def idle_seconds() -> float:
    """Seconds a warm reader outlives its last plan (``IDLE_ENV``); 0 when there is to be none."""
    value = os.environ.get(IDLE_ENV)
    if value is None:
        return DEFAULT_IDLE_S
    try:
        seconds = float(value)
    except ValueError:
        return 0.0
    return seconds if seconds > 0 else 0.0  # NaN compares false: none


def address() -> bytes:
    """The abstract socket name of the warm reader of this code, interpreter, user and mount namespace."""
    package = os.path.dirname(os.path.abspath(__file__))
    digest = hashlib.sha256()
    settings = sorted(f"{k}={v}" for k, v in os.environ.items() if k.startswith("CADGRASP_") and k != IDLE_ENV)
    for fact in (str(os.getuid()), os.path.realpath(sys.executable), sys.version, package,
                 _mount_namespace(), _opencascade_build(), *settings):
        digest.update(fact.encode() + b"\0")
    for folder, subfolders, files in os.walk(package):
        subfolders[:] = sorted(name for name in subfolders if name != "__pycache__")
        for name in sorted(files):
            stat = os.stat(os.path.join(folder, name))
            digest.update(f"{os.path.relpath(folder, package)}/{name} {stat.st_size} {stat.st_mtime_ns}\0".encode())
    return b"\0cadgrasp-reader-" + digest.hexdigest()[:32].encode()


def _mount_namespace() -> str:
    try:
        return os.readlink("/proc/self/ns/mnt")
    except OSError:
        return ""


def _opencascade_build() -> str:
    """Where OpenCASCADE's bindings are and when they were built, without importing them."""
    spec = importlib.util.find_spec("OCP")
    if spec is None or not spec.submodule_search_locations:
        return ""
    folder = list(spec.submodule_search_locations)[0]
    facts = []
    for name in sorted(os.listdir(folder)):
        if name.endswith(".so"):
            stat = os.stat(os.path.join(folder, name))
            facts.append(f"{name} {stat.st_size} {stat.st_mtime_ns}")
    return folder + "|" + "|".join(facts)


def _same_user(connection: socket.socket) -> bool:
    credentials = connection.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i"))
    _, uid, _ = struct.unpack("3i", credentials)
    return uid == os.getuid()


def connect() -> int | None:
    """A connection (a file descriptor) to the warm reader, whose fork for it greets and then reads
    what it is asked (``read_ahead``); None when there is none to be had."""
    if not idle_seconds() or not sys.platform.startswith("linux"):
        return None
    connection = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        connection.connect(address())
        if not _same_user(connection):
            raise ConnectionRefusedError
    except OSError:
        connection.close()
        return None
    return connection.detach()


def greeted(reader: "forked.Forked") -> bool:
    """True when the warm reader's fork behind ``reader`` greets within ``GREETING_S``."""
    ready, _, _ = select.select([reader.read_end], [], [], GREETING_S)
    return bool(ready) and reader.told() == GREETING


def stop(timeout_s: float = 10.0) -> bool:
    """End the warm reader of this code (it finishes the plans it serves first); True when one was
    running and is gone within ``timeout_s``."""
    fd = connect()
    if fd is None:
        return False
    forked.send(fd, STOP)
    while os.read(fd, 1 << 16):  # until the fork that took it has ended (a hang-up first would end it unheard)
        pass
    os.close(fd)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            probe.connect(address())
        except OSError:
            return True
        finally:
            probe.close()
        time.sleep(0.02)
    return False


def leave_behind(serve_request) -> None:
    """Fork the warm reader from this process: an early reader that has imported OpenCASCADE and
    read nothing. ``serve_request(fd)`` is what each of its forks runs on its connection. The warm
    reader leaves this process's session and streams, and quits at once when another holds the
    name already."""
    idle_s = idle_seconds()
    if not idle_s:
        return
    if os.fork():
        return
    try:
        os.setsid()  # Ctrl-C and hang-ups of the plan's terminal are not its
        os.chdir("/")
        # The plan's pipes and files stay open here otherwise: a caller waiting for the end of
        # the plan's output would wait for this process too.
        os.closerange(3, _open_file_limit())
        null = os.open(os.devnull, os.O_RDWR)
        for fd in (0, 1, 2):
            os.dup2(null, fd)
        if null > 2:
            os.close(null)
        listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            listener.bind(address())
        except OSError:  # another plan left one a moment ago
            os._exit(0)
        listener.listen(_BACKLOG)
        ctypes.CDLL(None).prctl(_PR_SET_NAME, PROCESS_NAME, 0, 0, 0)
        _serve(listener, idle_s, serve_request)
    finally:
        os._exit(0)


def _open_file_limit() -> int:
    import resource

    soft, _ = resource.getrlimit(resource.RLIMIT_NOFILE)
    return soft if soft != resource.RLIM_INFINITY and soft < 1 << 20 else 1 << 16


def _serve(listener: socket.socket, idle_s: float, serve_request) -> None:
    """Fork a reader for every connection; end one whose plan hung up (a plan stopped by its time
    limit, or killed, must not leave a reader reading); quit after ``idle_s`` without plans, or
    once SIGTERM came and the plans it serves are done."""
    wake_read, wake_write = os.pipe2(os.O_NONBLOCK | os.O_CLOEXEC)
    signal.set_wakeup_fd(wake_write)  # the signal's byte lands here and wakes the poll below
    for signum in (signal.SIGTERM, signal.SIGCHLD):
        signal.signal(signum, lambda signum, frame: None)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    poller = select.poll()
    poller.register(listener, select.POLLIN)
    poller.register(wake_read, select.POLLIN)
    serving: dict[int, tuple[socket.socket, int]] = {}  # connection fd -> (connection, its reader's pid)
    accepting, last_plan = True, time.monotonic()
    while accepting or serving:
        wait_s = None if serving or math.isinf(idle_s) else last_plan + idle_s - time.monotonic()
        if wait_s is not None and wait_s <= 0:
            break
        events = [fd for fd, _ in poller.poll(None if wait_s is None else math.ceil(wait_s * 1000))]
        # Hang-ups and ended readers first, new plans last: a connection accepted now may reuse the
        # number of one that an event of this same poll is about.
        for fd in events:
            if fd == wake_read:
                signals = os.read(wake_read, 64)
                if signal.SIGTERM in signals and accepting:
                    accepting = False
                    poller.unregister(listener)
                    listener.close()
                if signal.SIGCHLD in signals:
                    # A reader that ended (or crashed) leaves: the plan then meets the end of what it
                    # sent, which this process's copy of the connection would otherwise hold open.
                    for done in [number for number, (_, pid) in serving.items() if _ended(pid)]:
                        _let_go(serving, poller, done)
                        last_plan = time.monotonic()
            elif fd in serving:
                _end(serving[fd][1])
                _let_go(serving, poller, fd)
                last_plan = time.monotonic()
        if accepting and listener.fileno() in events:
            connection, _ = listener.accept()
            if not _same_user(connection):
                connection.close()
                continue
            pid = _fork_reader(connection, (listener, wake_read, wake_write), serving, serve_request)
            serving[connection.fileno()] = (connection, pid)
            poller.register(connection, select.POLLRDHUP)


def _let_go(serving: dict, poller, fd: int) -> None:
    connection, _ = serving.pop(fd)
    poller.unregister(fd)
    connection.close()


def _fork_reader(connection: socket.socket, own: tuple, serving: dict, serve_request) -> int:
    """Fork the reader of one connection; it keeps none of the warm reader's other files."""
    pid = os.fork()
    if pid:
        return pid
    try:
        signal.set_wakeup_fd(-1)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        listener, *pipe_ends = own
        listener.close()
        for fd in pipe_ends:
            os.close(fd)
        for other, _ in serving.values():
            other.close()
        serve_request(connection.detach())
    finally:
        os._exit(0)


def _ended(pid: int) -> bool:
    """True (and the reader reaped) when it has ended. Readers are reaped only here and in ``_end``,
    while their connection is served, so a pid asked about cannot have passed to another process."""
    try:
        done, _ = os.waitpid(pid, os.WNOHANG)
    except ChildProcessError:
        return True
    return bool(done)


def _end(pid: int) -> None:
    """Kill a reader unless it has ended already; reap it."""
    if not _ended(pid):
        forked.kill(pid)
