"""The pitch axis' drive reached without a network: a register client for the cell's Cia402Axis that calls
the drive model in the same process, for the in-process test tier. What only a wire does (silence) is the
Modbus tier's to test."""

from __future__ import annotations

from collections.abc import Sequence

from pymodbus.constants import ExcCodes

from drivers.axis_interface import REGISTER_COUNT
from simulators.axis.drive import Drive
from simulators.axis.server import answer
from simulators.plc.inprocess import Answer


class DriveClient:
    def __init__(self, drive: Drive) -> None:
        self.drive = drive

    def connect(self) -> bool:
        return True

    def close(self) -> None:
        pass

    def read_holding_registers(self, address: int, *, count: int = 1, device_id: int = 1) -> Answer:
        if address + count > REGISTER_COUNT:
            return Answer(exception_code=int(ExcCodes.ILLEGAL_ADDRESS.value))
        return Answer(self.drive.registers()[address : address + count])

    def write_registers(self, address: int, values: Sequence[int], *, device_id: int = 1) -> Answer:
        refusal = answer(self.drive, address, [int(v) for v in values])
        return Answer() if refusal is None else Answer(exception_code=int(refusal.value))
