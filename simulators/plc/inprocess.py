"""The PLC program reached without a network: a register client for the cell's PlcLink that calls the
program in the same process, for the in-process test tier. The line's logic, the heartbeat, the
interlocks and the program's faults are the simulator's own; what only a wire does (silence, late
answers, dropped connections, wrong transaction ids) is the Modbus tier's to test.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from simulators.plc.program import PlcProgram


@dataclass(frozen=True)
class Answer:
    """A reply shaped like pymodbus's: the registers read, or the exception code of a refusal."""

    registers: list[int] = field(default_factory=list)
    exception_code: int | None = None

    def isError(self) -> bool:  # noqa: N802  (pymodbus's name)
        return self.exception_code is not None


class ProgramClient:
    def __init__(self, program: PlcProgram, base: int = 0) -> None:
        self.program = program
        self.base = base

    def connect(self) -> bool:
        return True

    def close(self) -> None:
        pass

    def read_holding_registers(self, address: int, *, count: int = 1, device_id: int = 1) -> Answer:
        offset = address - self.base
        refusal = self.program.answer(offset, None)
        if refusal is not None:
            return Answer(exception_code=refusal.value)
        with self.program.lock:
            return Answer(list(self.program.image[offset : offset + count]))

    def write_registers(self, address: int, values: Sequence[int], *, device_id: int = 1) -> Answer:
        refusal = self.program.answer(address - self.base, [int(v) for v in values])
        return Answer() if refusal is None else Answer(exception_code=refusal.value)
