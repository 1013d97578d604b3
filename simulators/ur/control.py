"""The client of the UR simulator's control socket: the generic requests plus the move log."""

from __future__ import annotations

from typing import Any

from simulators.control import SimulatorControl
from simulators.ur.servers import CONTROL_PORT


class URControl(SimulatorControl):
    def __init__(self, host: str, port: int = CONTROL_PORT, timeout_s: float = 5.0) -> None:
        super().__init__(host, port, timeout_s)

    def moves(self) -> list[dict[str, Any]]:
        return self.request("moves")["moves"]

    def timing(self, restart: bool = False) -> dict[str, Any]:
        """The worst controller cycle gap and RTDE packet gap so far; `restart` starts a new measurement."""
        return self.request("timing", restart=restart)
