"""Warm processes that outlive a plan: OpenCASCADE and the planning libraries imported once, then
one fork per plan.

A ``plan`` process spends most of its time importing: OpenCASCADE takes 0.6-0.9 s, the mesh,
ray-casting and planning libraries about 0.5 s more, and reading, sampling and planning a typical
part take less than either. So the first ``plan`` leaves two warm processes behind:

- a *warm reader* (``READER``), forked from its early reader (``read_ahead``) once OpenCASCADE is
  imported and before anything is read, so it holds no OpenCASCADE thread and forks safely; its
  fork for a plan reads the part exactly as an early reader does and sends it through the socket;
- a *warm planner* (``PLANNER``), forked from the plan's child (``isolate``) once the planners are
  imported and before any native work (no Embree scene, no thread pool); its fork for a plan runs
  the plan's child (``isolate._child``) with the plan's environment, folder and standard streams,
  and talks to the plan through a pipe the plan passes along, as a child forked by the plan would.

Neither warm process reads a file or plans a part itself: every plan gets a fresh fork, so no state
passes from one plan to the next.

Each listens on a Unix socket in Linux's abstract namespace under a name made of what the work
depends on: the kind, this user, the interpreter, the folders it imports from (with the
modification times of the package folders, which installing or upgrading a package changes),
cadgrasp's files (their sizes and modification times), OpenCASCADE's build, the mount namespace
the paths are opened in and the ``CADGRASP_`` settings of the environment. Other code or other
libraries make another name, so a plan never talks to a warm process of other code; each side also
checks that the other runs as the same user. A plan that finds none, or one whose fork does not
answer within ``GREETING_S``, does the work itself.

A warm process ends ``CADGRASP_WARM_S`` seconds (default ``DEFAULT_IDLE_S``) after its last plan;
0 keeps none. It ends the fork of a plan that hung up (time limit, Ctrl-C, kill). On SIGTERM it
takes no new plans and ends when the ones it serves are done. The process names are
``cadgrasp-reader`` and ``cadgrasp-plan``.
"""
from __future__ import annotations

import array
import ctypes
import gc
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

from cadgrasp.runtime import forked

#: Environment variable: seconds a warm process waits for the next plan; 0 (or not a number) = none.
IDLE_ENV = "CADGRASP_WARM_S"
DEFAULT_IDLE_S = 600.0
#: Seconds a plan waits for a warm process's fork to answer before it does the work itself.
GREETING_S = 2.0
READER, PLANNER = "reader", "planner"
KINDS = (READER, PLANNER)
PROCESS_NAMES = {READER: b"cadgrasp-reader", PLANNER: b"cadgrasp-plan"}
#: The request that ends a warm process (``stop``); its fork that receives it passes it on.
STOP = "stop"
_PR_SET_NAME = 15
_BACKLOG = 16


def idle_seconds() -> float:
    """Seconds a warm process outlives its last plan (``IDLE_ENV``); 0 when there is to be none."""
    value = os.environ.get(IDLE_ENV)
    if value is None:
        return DEFAULT_IDLE_S
    try:
        seconds = float(value)
    except ValueError:
        return 0.0
    return seconds if seconds > 0 else 0.0  # NaN compares false: none


def address(kind: str) -> bytes:
    """The abstract socket name of the warm process ``kind`` of this code, interpreter, user, mount
    namespace and settings."""
    package = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # cadgrasp/, above runtime/
    digest = hashlib.sha256()
    settings = sorted(f"{k}={v}" for k, v in os.environ.items() if k.startswith("CADGRASP_") and k != IDLE_ENV)
    for fact in (kind, str(os.getuid()), os.path.realpath(sys.executable), sys.version, package,
                 _mount_namespace(), _opencascade_build(), *settings, *_import_folders()):
        digest.update(fact.encode() + b"\0")
    for folder, subfolders, files in os.walk(package):
        subfolders[:] = sorted(name for name in subfolders if name != "__pycache__")
        for name in sorted(files):
            stat = os.stat(os.path.join(folder, name))
            digest.update(f"{os.path.relpath(folder, package)}/{name} {stat.st_size} {stat.st_mtime_ns}\0".encode())
    return b"\0cadgrasp-" + kind.encode() + b"-" + digest.hexdigest()[:32].encode()


def _import_folders() -> list[str]:
    """The folders Python imports from, and the modification times of those packages are installed
    in: installing, upgrading or removing one (NumPy, trimesh...) changes its folder's entries, and
    so the name. The folder a ``python -m`` runs from is left out: a plan's output written there
    changes it too, and cadgrasp's own files are in the name already."""
    facts = []
    for i, folder in enumerate(sys.path):
        if i == 0 and folder in ("", os.getcwd()):
            continue
        fact = folder
        if os.path.basename(folder.rstrip(os.sep)) in ("site-packages", "dist-packages"):
            try:
                fact += f" {os.stat(folder).st_mtime_ns}"
            except OSError:
                pass
        facts.append(fact)
    return facts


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


def connect(kind: str) -> int | None:
    """A connection (a file descriptor) to the warm process ``kind``, which forks for it; None when
    there is none to be had."""
    if not idle_seconds() or not sys.platform.startswith("linux"):
        return None
    connection = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        connection.connect(address(kind))
        if not _same_user(connection):
            raise ConnectionRefusedError
    except OSError:
        connection.close()
        return None
    return connection.detach()


def answered(fd: int) -> bool:
    """True when the fork behind connection ``fd`` has sent something within ``GREETING_S``."""
    ready, _, _ = select.select([fd], [], [], GREETING_S)
    return bool(ready)


def send_with_files(fd: int, value, files: list[int]) -> None:
    """``forked.send`` over a connection, with open files passed along (``receive_with_files``
    gives the receiver its own numbers for them)."""
    frame = forked.framed(value)
    with socket.socket(fileno=os.dup(fd)) as connection:
        sent = connection.sendmsg([frame], [(socket.SOL_SOCKET, socket.SCM_RIGHTS, array.array("i", files))])
    forked.write_all(fd, frame[sent:])


def receive_with_files(fd: int, most: int = 8) -> tuple:
    """(value, files) of what ``send_with_files`` (or ``forked.send``: no files) sent; value None
    when the connection ended first."""
    with socket.socket(fileno=os.dup(fd)) as connection:
        header, files, _, _ = socket.recv_fds(connection, forked.LENGTH_BYTES, most)
    return (forked.receive(fd, header) if header else None), files


def obey_stop(request) -> None:
    """In a warm process's fork: when ``request`` is ``STOP``, pass it on to the warm process and end."""
    if request == STOP:
        os.kill(os.getppid(), signal.SIGTERM)
        os._exit(0)


def stop(timeout_s: float = 10.0) -> list[str]:
    """End the warm processes of this code (each finishes the plans it serves first); the kinds
    that were running and are gone within ``timeout_s``."""
    stopped = []
    for kind in KINDS:
        fd = connect(kind)
        if fd is None:
            continue
        forked.send(fd, STOP)
        while os.read(fd, 1 << 16):  # until the fork that took it has ended (a hang-up first would end it unheard)
            pass
        os.close(fd)
        name, deadline = address(kind), time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            try:
                probe.connect(name)
            except OSError:
                stopped.append(kind)
                break
            finally:
                probe.close()
            time.sleep(0.02)
    return stopped


def leave_behind(kind: str, serve_request, ready=None) -> None:
    """Fork the warm process ``kind`` from this one, which must hold no native thread. In the fork,
    ``ready()`` first lets go of what belongs to this process's work and imports what later forks
    need; then ``serve_request(fd)`` is what each fork of it runs on its connection. The warm
    process leaves this process's session and streams, and quits at once when another holds the
    name already."""
    idle_s = idle_seconds()
    if not idle_s:
        return
    if os.fork():
        return
    try:
        name = address(kind)  # from the plan's folder, as the plans to come name it
        if ready is not None:
            ready()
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
            listener.bind(name)
        except OSError:  # another plan left one a moment ago
            os._exit(0)
        listener.listen(_BACKLOG)
        ctypes.CDLL(None).prctl(_PR_SET_NAME, PROCESS_NAMES[kind], 0, 0, 0)
        gc.freeze()  # its forks then leave the imported objects' pages shared
        _serve(listener, idle_s, serve_request, reports_exit=kind == PLANNER)
    finally:
        os._exit(0)


def _open_file_limit() -> int:
    import resource

    soft, _ = resource.getrlimit(resource.RLIMIT_NOFILE)
    return soft if soft != resource.RLIM_INFINITY and soft < 1 << 20 else 1 << 16


def _serve(listener: socket.socket, idle_s: float, serve_request, reports_exit: bool) -> None:
    """Fork for every connection; end a fork whose plan hung up (a plan stopped by its time limit,
    or killed, must not leave a fork at work); quit after ``idle_s`` without plans, or once SIGTERM
    came and the plans it serves are done. With ``reports_exit``, a fork's wait status is sent to
    its plan (``forked.send``: ("exit", status)) when it ends."""
    wake_read, wake_write = os.pipe2(os.O_NONBLOCK | os.O_CLOEXEC)
    signal.set_wakeup_fd(wake_write)  # the signal's byte lands here and wakes the poll below
    for signum in (signal.SIGTERM, signal.SIGCHLD):
        signal.signal(signum, lambda signum, frame: None)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    poller = select.poll()
    poller.register(listener, select.POLLIN)
    poller.register(wake_read, select.POLLIN)
    serving: dict[int, tuple[socket.socket, int]] = {}  # connection fd -> (connection, its fork's pid)
    accepting, last_plan = True, time.monotonic()
    while accepting or serving:
        wait_s = None if serving or math.isinf(idle_s) else last_plan + idle_s - time.monotonic()
        if wait_s is not None and wait_s <= 0:
            break
        events = [fd for fd, _ in poller.poll(None if wait_s is None else math.ceil(wait_s * 1000))]
        # Hang-ups and ended forks first, new plans last: a connection accepted now may reuse the
        # number of one that an event of this same poll is about.
        for fd in events:
            if fd == wake_read:
                signals = os.read(wake_read, 64)
                if signal.SIGTERM in signals and accepting:
                    accepting = False
                    poller.unregister(listener)
                    listener.close()
                if signal.SIGCHLD in signals:
                    # A fork that ended (or crashed) lets go of its plan: the plan then meets the end of
                    # what it sent, which this process's copy of the connection would otherwise hold open.
                    for number, (connection, pid) in list(serving.items()):
                        status = _ended(pid)
                        if status is None:
                            continue
                        if reports_exit:
                            _report(connection, status)
                        _let_go(serving, poller, number)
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
            pid = _fork_for(connection, (listener, wake_read, wake_write), serving, serve_request)
            serving[connection.fileno()] = (connection, pid)
            poller.register(connection, select.POLLRDHUP)


def _let_go(serving: dict, poller, fd: int) -> None:
    connection, _ = serving.pop(fd)
    poller.unregister(fd)
    connection.close()


def _fork_for(connection: socket.socket, own: tuple, serving: dict, serve_request) -> int:
    """Fork for one connection; the fork keeps none of the warm process's other files."""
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


def _ended(pid: int) -> int | None:
    """The wait status of a fork that has ended (and is reaped now), None while it runs. Forks are
    reaped only here and in ``_end``, while their connection is served, so a pid asked about cannot
    have passed to another process."""
    try:
        done, status = os.waitpid(pid, os.WNOHANG)
    except ChildProcessError:
        return 0
    return status if done else None


def _end(pid: int) -> None:
    """Kill a fork unless it has ended already; reap it."""
    if _ended(pid) is None:
        forked.kill(pid)


def _report(connection: socket.socket, status: int) -> None:
    try:
        connection.setblocking(False)
        forked.send(connection.fileno(), ("exit", status))
    except OSError:  # the plan has gone, or stopped reading: it has no use for the status
        pass
