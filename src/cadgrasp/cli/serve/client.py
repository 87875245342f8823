"""``cadgrasp plan --server URL``: the plan sent to a grasp service (``cadgrasp serve``).

URL is ``unix:/path/to/socket`` or ``http://127.0.0.1:PORT``. The request carries the STEP file
(an upload, named as the command was given it), the tool files' contents (or none: the service
uses its built-in catalogue, the same as ``plan``'s) and the plan options by name; the answer is
the grasp file's text, which the command writes as ``plan`` does. Standard library only: the
client needs no extra.
"""
from __future__ import annotations

import http.client
import json
import os
import socket
import uuid
from urllib.parse import urlsplit

from cadgrasp.core.errors import EXIT_INTERNAL, CadGraspError, InputError

#: Answers that are the input's (exit 2, as ``plan`` exits for bad input); the others are the service's.
INPUT_STATUSES = {400, 403, 404, 408, 413, 422, 504}


class ServiceError(CadGraspError):
    """The service could not plan (busy, crashed): not the input's fault."""

    exit_code = EXIT_INTERNAL


class _UnixConnection(http.client.HTTPConnection):
    def __init__(self, path: str, timeout: float | None):
        super().__init__("localhost", timeout=timeout)
        self._path = path

    def connect(self) -> None:
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        if self.timeout is not None:
            self.sock.settimeout(self.timeout)
        self.sock.connect(self._path)


def connection(url: str, timeout: float | None = None) -> http.client.HTTPConnection:
    """An HTTP connection to the service at ``url`` (``unix:PATH`` or ``http://HOST:PORT``)."""
    if url.startswith("unix:"):
        return _UnixConnection(url[len("unix:"):].removeprefix("//"), timeout)
    parts = urlsplit(url)
    if parts.scheme != "http" or not parts.hostname:
        raise InputError(f"--server expects unix:/path/to/socket or http://host:port, got {url!r}")
    return http.client.HTTPConnection(parts.hostname, parts.port or 80, timeout=timeout)


def request(url: str, method: str, target: str, body: bytes | None = None, headers: dict | None = None,
            timeout: float | None = None) -> tuple[int, bytes]:
    """(status, body) of one request to the service; InputError when it cannot be reached."""
    conn = connection(url, timeout)
    try:
        conn.request(method, target, body=body, headers=headers or {})
        answer = conn.getresponse()
        return answer.status, answer.read()
    except OSError as error:
        raise InputError(f"cannot reach the grasp service at {url}: {error.strerror or error}") from None
    finally:
        conn.close()


def plan_remote(url: str, args) -> str:
    """The grasp file's text for the parsed ``plan`` arguments ``args``, planned by the service."""
    from cadgrasp.cli.serve import options

    fields = [("part_name", args.part), ("options", json.dumps(options.to_request(args)))]
    files = [("part", args.part, _read(args.part, "file not found"))]
    if args.tools is not None:
        tool_files, folder = _tool_files(args.tools)
        files += [("tool_file", source, content) for source, content in tool_files]
        if folder is not None:
            fields.append(("tool_folder", folder))
    body, content_type = multipart(fields, files)
    status, answer = request(url, "POST", "/plan", body, {"Content-Type": content_type})
    if status == 200:
        return answer.decode("utf-8")
    try:
        detail = json.loads(answer)["detail"]
    except (ValueError, KeyError, TypeError):
        detail = answer.decode("utf-8", "replace").strip() or f"HTTP {status}"
    if not isinstance(detail, str):  # FastAPI's own validation answer: a list of problems
        detail = "; ".join(f"{'.'.join(map(str, p.get('loc', [])))}: {p.get('msg')}" for p in detail)
    raise (InputError if status in INPUT_STATUSES else ServiceError)(detail)


def _read(path: str, missing: str) -> bytes:
    try:
        with open(path, "rb") as handle:
            return handle.read()
    except FileNotFoundError:
        raise InputError(missing, subject=path) from None
    except IsADirectoryError:
        raise InputError("is a folder, not a STEP file", subject=path) from None


def _tool_files(path: str) -> tuple[list[tuple[str, bytes]], str | None]:
    """([(source, content)], the folder or None) of ``--tools``, named as ``load_tools`` names them."""
    if not os.path.exists(path):
        raise InputError("tool file not found", subject=path)
    if not os.path.isdir(path):
        return [(path, _read(path, "tool file not found"))], None
    names = sorted(name for name in os.listdir(path) if name.lower().endswith(".json"))
    files = [os.path.join(path, name) for name in names]
    return [(file, _read(file, "tool file not found")) for file in files], path


def multipart(fields: list[tuple[str, str]], files: list[tuple[str, str, bytes]]) -> tuple[bytes, str]:
    """A multipart/form-data body of text ``fields`` [(name, value)] and ``files`` [(name, file
    name, content)], and its content type."""
    boundary = uuid.uuid4().hex
    chunks = []
    for name, value in fields:
        chunks.append(f'--{boundary}\r\nContent-Disposition: form-data; name="{name}"\r\n\r\n'.encode()
                      + value.encode("utf-8") + b"\r\n")
    for name, filename, content in files:
        quoted = filename.replace("\\", "\\\\").replace('"', '\\"')
        chunks.append(f'--{boundary}\r\nContent-Disposition: form-data; name="{name}"; filename="{quoted}"\r\n'
                      "Content-Type: application/octet-stream\r\n\r\n".encode("utf-8") + content + b"\r\n")
    chunks.append(f"--{boundary}--\r\n".encode())
    return b"".join(chunks), f"multipart/form-data; boundary={boundary}"
