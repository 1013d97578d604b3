"""A client for the simulator's control socket (JSON lines): state, move log, inputs, faults."""

from __future__ import annotations

import json
import socket
from typing import Any

from simulators.ur.servers import CONTROL_PORT


class SimulatorControl:
    def __init__(self, host: str, port: int = CONTROL_PORT, timeout_s: float = 5.0) -> None:
        self._socket = socket.create_connection((host, port), timeout=timeout_s)
        self._reader = self._socket.makefile("rb")

    def request(self, cmd: str, **fields: Any) -> dict[str, Any]:
        self._socket.sendall(json.dumps({"cmd": cmd, **fields}).encode() + b"\n")
        reply = json.loads(self._reader.readline())
        if not reply.pop("ok"):
            raise RuntimeError(f"simulator refused {cmd}: {reply['error']}")
        return reply

    def state(self) -> dict[str, Any]:
        return self.request("state")

    def moves(self) -> list[dict[str, Any]]:
        return self.request("moves")["moves"]

    def fault(self, name: str, **fields: Any) -> dict[str, Any]:
        return self.request("fault", name=name, **fields)

    def close(self) -> None:
        self._reader.close()
        self._socket.close()
