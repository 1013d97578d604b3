"""The simulators' own control sockets: JSON lines, one request and one reply per line.

Every simulator serves one (state, faults, what a test or the twin needs to set); `SimulatorControl`
is the client of any of them.
"""

from __future__ import annotations

import json
import socket
import socketserver
import threading
from collections.abc import Callable
from typing import Any, BinaryIO

Handle = Callable[[dict[str, Any]], dict[str, Any]]


def answer(handle: Handle, line: str | bytes) -> str:
    """The reply line to a request line: `{"ok": true, ...}`, or `{"ok": false, "error": ...}` if it is bad."""
    try:
        reply = {"ok": True, **handle(json.loads(line))}
    except (ValueError, KeyError, TypeError) as error:
        reply = {"ok": False, "error": str(error)}
    return json.dumps(reply)


def answer_json_lines(stream: BinaryIO, handle: Handle) -> None:
    """Answer each request line on the stream."""
    try:
        for raw in stream:
            stream.write(answer(handle, raw).encode() + b"\n")
    except OSError:
        pass


class ControlServer(socketserver.ThreadingTCPServer):
    """A simulator's control socket: each connection's request lines answered by `handle`."""

    allow_reuse_address = True
    daemon_threads = True

    def __init__(self, address: tuple[str, int], handle: Handle) -> None:
        self.handle = handle
        super().__init__(address, _ControlHandler)
        self._thread = threading.Thread(target=self.serve_forever, kwargs={"poll_interval": 0.1}, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def close(self) -> None:
        self.shutdown()
        self.server_close()


class _ControlHandler(socketserver.StreamRequestHandler):
    server: ControlServer

    def handle(self) -> None:
        self.request.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        answer_json_lines(self.request.makefile("rwb", buffering=0), self.server.handle)


class SimulatorControl:
    def __init__(self, host: str, port: int, timeout_s: float = 5.0) -> None:
        self._socket = socket.create_connection((host, port), timeout=timeout_s)
        self._reader = self._socket.makefile("rb")

    def request(self, cmd: str, **fields: Any) -> dict[str, Any]:
        self._socket.sendall(json.dumps({"cmd": cmd, **fields}).encode() + b"\n")
        return _reply(cmd, json.loads(self._reader.readline()))

    def state(self) -> dict[str, Any]:
        return self.request("state")

    def fault(self, name: str, **fields: Any) -> dict[str, Any]:
        return self.request("fault", name=name, **fields)

    def close(self) -> None:
        self._reader.close()
        self._socket.close()


class DirectControl(SimulatorControl):
    """A simulator's control requests answered in the same process: the same handler, the same replies
    (through JSON, as on the socket), no socket."""

    def __init__(self, handle: Handle) -> None:
        self.handle = handle

    def request(self, cmd: str, **fields: Any) -> dict[str, Any]:
        return _reply(cmd, json.loads(answer(self.handle, json.dumps({"cmd": cmd, **fields}))))

    def close(self) -> None:
        pass


def _reply(cmd: str, reply: dict[str, Any]) -> dict[str, Any]:
    if not reply.pop("ok"):
        raise RuntimeError(f"simulator refused {cmd}: {reply['error']}")
    return reply
