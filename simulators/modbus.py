"""A pymodbus Modbus TCP server on a thread of its own, for the simulators of Modbus devices (the
line's PLC, the gripper's pitch axis): holding registers of one device id, every request passed
to the device's `access`, every packet to its `wire` (where faults act on the bytes)."""

from __future__ import annotations

import asyncio
import threading
from collections.abc import Callable

from pymodbus.constants import ExcCodes
from pymodbus.server import ModbusTcpServer
from pymodbus.simulator import DataType, SimData, SimDevice

WRITE_CODES = frozenset({6, 16, 22, 23})
# a request's effect on the device: (the address from the device's first register, the values written or
# None for a read) -> the exception to answer, or None
Answer = Callable[[int, "list[int] | None"], "ExcCodes | None"]


class ModbusServer:
    def __init__(
        self,
        address: tuple[str, int],
        device_id: int,
        base: int,
        count: int,
        answer: Answer,
        image: Callable[[], list[int]],
        wire: Callable[[bool, bytes], bytes],
        name: str,
    ) -> None:
        """`answer` acts on each request, `image` gives the registers every answer is read from, `wire`
        sees every packet (where faults act on the bytes)."""
        self.address, self.device_id, self.base, self.count = address, device_id, base, count
        self._answer, self._image, self._wire = answer, image, wire
        self.server: ModbusTcpServer | None = None
        self._loop = asyncio.new_event_loop()
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._serve, name=name, daemon=True)

    def start(self) -> None:
        self._thread.start()
        if not self._ready.wait(10):
            raise RuntimeError(f"the Modbus server on {self.address[0]}:{self.address[1]} did not start")

    def close(self) -> None:
        if self.server is not None:
            asyncio.run_coroutine_threadsafe(self.server.shutdown(), self._loop).result(timeout=5)
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=5)

    def drop_connections(self) -> int:
        """Close every client's connection, as a device that restarts its interface does."""
        assert self.server is not None
        connections = list(self.server.active_connections.values())
        for connection in connections:
            self._loop.call_soon_threadsafe(connection.close)
        return len(connections)

    def _serve(self) -> None:
        asyncio.set_event_loop(self._loop)
        self._loop.run_until_complete(self._listen())
        self._ready.set()
        self._loop.run_forever()

    async def _access(
        self,
        function_code: int,
        start: int,
        address: int,
        count: int,
        registers: list[int],
        values: list[int] | list[bool] | None,
    ) -> ExcCodes | None:
        """pymodbus's hook for every request: the device acts on it, then the registers are its image."""
        written = [int(v) for v in values] if function_code in WRITE_CODES and values is not None else None
        refusal = self._answer(address - self.base, written)
        if refusal is None:
            registers[: self.count] = self._image()
        return refusal

    async def _listen(self) -> None:
        """pymodbus builds its server inside a running event loop: this thread's."""
        device = SimDevice(
            id=self.device_id,
            simdata=[SimData(address=self.base, count=self.count, values=0, datatype=DataType.REGISTERS)],
            action=self._access,
        )
        self.server = ModbusTcpServer(device, address=self.address, trace_packet=self._wire)
        await self.server.serve_forever(background=True)
