"""The PLC simulator's sockets: a pymodbus Modbus TCP server over the program's image, and a control socket.

Clients read and write holding registers of device id 1 from the base address on; the cell's words
(100-113) are writable, the PLC's (0-8) answer ILLEGAL_ADDRESS to a write, as a PLC's protected
area does. Faults act on the wire: silence, late answers, dropped connections, exception
responses; a frozen heartbeat acts in the program.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from pymodbus.constants import ExcCodes

from simulators.control import ControlServer
from simulators.modbus import ModbusServer
from simulators.plc.program import IMAGE_SIZE, PlcProgram

DEVICE_ID = 1


class PlcSimulator:
    def __init__(self, host: str, port: int, control_port: int, program: PlcProgram, base: int = 0) -> None:
        self.program = program
        self.base = base
        self.modbus = ModbusServer(
            (host, port), DEVICE_ID, base, IMAGE_SIZE, self._answer, self._image, self._wire, "plc-modbus"
        )
        self.answers = PlcControl(program, self.modbus.drop_connections)
        self.control = ControlServer((host, control_port), self.answers.handle)

    # ------------------------------------------------------------------ Modbus
    def _answer(self, offset: int, written: list[int] | None) -> ExcCodes | None:
        """Every request passes here: faults first, then the program's image in (and out, by `_image`)."""
        refusal = self.program.answer(offset, written)
        return None if refusal is None else ExcCodes(refusal.value)

    def _image(self) -> list[int]:
        with self.program.lock:
            return list(self.program.image)

    def _wire(self, sending: bool, packet: bytes) -> bytes:
        faults = self.program.faults
        if sending and faults.late_s:
            time.sleep(faults.late_s)  # blocks the server's loop: every client is answered late
        if sending and faults.silent:
            return b""
        if sending and faults.wrong_transaction_ids > 0 and len(packet) >= 2:
            faults.wrong_transaction_ids -= 1
            wrong = (int.from_bytes(packet[:2], "big") + 7) % 65536  # the MBAP header's first word
            return wrong.to_bytes(2, "big") + packet[2:]
        return packet

    # ------------------------------------------------------------------ life cycle
    def start(self) -> None:
        self.program.start()
        self.modbus.start()
        self.control.start()

    def close(self) -> None:
        self.control.close()
        self.modbus.close()
        self.program.close()


def _done(act: Callable[[], None]) -> dict[str, Any]:
    """The reply of a request that only acts."""
    act()
    return {}


class PlcControl:
    """The PLC simulator's control requests over its program: state, operator commands, pallets, modes,
    presets and faults. Served on a socket by PlcSimulator, or called in the same process; `drop` cuts
    the Modbus connections, where there are any."""

    def __init__(self, program: PlcProgram, drop: Callable[[], int] | None = None) -> None:
        self.program = program
        self.drop = drop

    def handle(self, request: dict[str, Any]) -> dict[str, Any]:
        p = self.program
        cmd = request["cmd"]
        handlers: dict[str, Callable[[], dict[str, Any]]] = {
            "state": p.snapshot,
            "command": lambda: {"command_seq": p.command(str(request["name"]))},
            "pallet": lambda: _done(lambda: p.pallet(request["action"])),
            "mode": lambda: _done(lambda: p.mode(request["name"])),
            "recipe": lambda: _done(lambda: p.recipe(int(request["number"]))),
            "preset": lambda: _done(lambda: p.preset(request["name"], int(request["value"]))),
            "fault": lambda: self._fault(request),
        }
        if cmd not in handlers:
            raise KeyError(f"unknown cmd {cmd!r}; expected one of {sorted(handlers)}")
        return handlers[cmd]()

    def _fault(self, request: dict[str, Any]) -> dict[str, Any]:
        faults = self.program.faults
        name = request["name"]
        if name == "silent":
            faults.silent = bool(request.get("on", True))
        elif name == "late":
            faults.late_s = float(request.get("seconds", 1.0))
        elif name == "exceptions":
            faults.exceptions = int(request.get("count", 1))
        elif name == "frozen_heartbeat":
            faults.frozen_heartbeat = bool(request.get("on", True))
        elif name == "wrong_transaction_id":
            faults.wrong_transaction_ids = int(request.get("count", 1))
        elif name == "conveyor_stopped":
            faults.conveyor_stopped = bool(request.get("on", True))
        elif name == "drop":
            if self.drop is None:
                raise KeyError("drop: no Modbus connections to drop (the PLC program runs in the same process)")
            return {"dropped": self.drop()}
        elif name == "clear":
            faults.silent, faults.late_s, faults.exceptions, faults.frozen_heartbeat = False, 0.0, 0, False
            faults.wrong_transaction_ids, faults.conveyor_stopped = 0, False
        else:
            raise KeyError(
                f"unknown fault {name!r}; expected silent, late, exceptions, "
                "wrong_transaction_id, frozen_heartbeat, conveyor_stopped, drop or clear"
            )
        with self.program.lock:
            self.program.log(f"fault {name} {request}")
        return {}
