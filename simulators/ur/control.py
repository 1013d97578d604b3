"""The UR simulator's control requests beyond the generic ones, over its socket or in the same process."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from simulators.control import DirectControl, SimulatorControl
from simulators.ur.servers import CONTROL_PORT


class _URRequests:
    request: Callable[..., dict[str, Any]]  # the control class's

    def moves(self) -> list[dict[str, Any]]:
        return self.request("moves")["moves"]

    def timing(self, restart: bool = False) -> dict[str, Any]:
        """The worst controller cycle gap and RTDE packet gap so far; `restart` starts a new measurement."""
        return self.request("timing", restart=restart)


class URControl(SimulatorControl, _URRequests):
    def __init__(self, host: str, port: int = CONTROL_PORT, timeout_s: float = 5.0) -> None:
        super().__init__(host, port, timeout_s)


class DirectURControl(DirectControl, _URRequests):
    """The same requests answered by a controller model in this process (simulators/inprocess/)."""
