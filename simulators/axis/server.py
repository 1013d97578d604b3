"""The pitch axis' drive on the wire: its CiA 402 registers over Modbus TCP (device id 1) and a JSON-lines
control socket for its state and faults.

A write to a register the drive keeps to itself (statusword, actual position, following error,
error code) answers ILLEGAL_ADDRESS, as a drive's read-only objects do.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from functools import partial
from typing import Any

from pymodbus.constants import ExcCodes

from drivers.axis_interface import REGISTER_COUNT, WRITABLE, ErrorCode
from simulators.axis.drive import Drive
from simulators.control import ControlServer
from simulators.modbus import ModbusServer

DEVICE_ID = 1
DEFAULT_PORT, DEFAULT_CONTROL_PORT = 1502, 5700


class AxisSimulator:
    def __init__(self, host: str, port: int, control_port: int, drive: Drive) -> None:
        self.drive = drive
        self.modbus = ModbusServer(
            (host, port),
            DEVICE_ID,
            0,
            REGISTER_COUNT,
            partial(answer, drive),
            drive.registers,
            self._wire,
            "axis-modbus",
        )
        self.answers = AxisControl(drive)
        self.control = ControlServer((host, control_port), self.answers.handle)

    def _wire(self, sending: bool, packet: bytes) -> bytes:
        return b"" if sending and self.drive.faults.silent else packet

    def start(self) -> None:
        self.modbus.start()
        self.control.start()

    def close(self) -> None:
        self.control.close()
        self.modbus.close()


def answer(drive: Drive, address: int, written: list[int] | None) -> ExcCodes | None:
    """A request's effect on the drive: a write of registers it keeps to itself is refused (ILLEGAL_ADDRESS)."""
    if written is not None:
        if any(address + k not in WRITABLE for k in range(len(written))):
            return ExcCodes.ILLEGAL_ADDRESS
        drive.write(address, written)
    return None


class AxisControl:
    """The drive's control requests: `state`, and `fault` with a name (jam, drive_fault with a `code`,
    lose_home, silent, clear; `on: false` ends jam and silent)."""

    def __init__(self, drive: Drive) -> None:
        self.drive = drive

    def handle(self, request: dict[str, Any]) -> dict[str, Any]:
        handlers: dict[str, Callable[[], dict[str, Any]]] = {
            "state": self.drive.snapshot,
            "fault": lambda: self._fault(request),
        }
        cmd = request["cmd"]
        if cmd not in handlers:
            raise KeyError(f"unknown cmd {cmd!r}; expected one of {sorted(handlers)}")
        return handlers[cmd]()

    def _fault(self, request: dict[str, Any]) -> dict[str, Any]:
        drive, name, on = self.drive, request["name"], bool(request.get("on", True))
        if name == "jam":
            drive.set_jammed(on)
        elif name == "drive_fault":
            drive.raise_fault(ErrorCode(int(request.get("code", ErrorCode.OVERCURRENT))))
        elif name == "lose_home":
            drive.lose_home()
        elif name == "silent":
            drive.faults.silent = on
        elif name == "clear":
            drive.set_jammed(False)
            drive.faults.silent = False
        else:
            raise KeyError(f"unknown fault {name!r}; expected jam, drive_fault, lose_home, silent or clear")
        return {}


def wall_clock(speedup: float = 1.0) -> Callable[[], float]:
    """The drive's clock: seconds since now, `speedup` times faster than the wall."""
    started = time.monotonic()
    return lambda: (time.monotonic() - started) * speedup
