"""The cell's side of the PLC interface (docs/plc-interface.md), over Modbus TCP with pymodbus.

One thread polls: each cycle reads the PLC's nine words (FC3) and writes the cell's fourteen (FC16), one
request after the other on one sync client, so there are never two requests in flight. It beats the cell
heartbeat every cycle, turns what changed into events (a new command, a pallet, the conveyor, a
stale PLC heartbeat, a lost connection) and reconnects with backoff. The cell takes events from
`events` and answers commands with `acknowledge`; what it sets with `set_status` goes out on the
next cycle.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import structlog
from pymodbus.client import ModbusTcpClient
from pymodbus.exceptions import ModbusException

from drivers.plc_interface import (
    CELL_AREA,
    CELL_WORDS,
    COUNTER_MODULUS,
    PLC_AREA,
    PLC_WORDS,
    CellWords,
    Command,
    CommandResult,
    PlcWords,
    advanced,
    cell_words,
    plc_words,
    words,
)

log = structlog.get_logger("drivers.plc")


@dataclass(frozen=True)
class PlcSettings:
    host: str
    port: int = 502
    device_id: int = 1
    base: int = 0  # address of holding register 0 of the interface
    poll_hz: float = 10.0
    timeout_s: float = 0.5  # one request
    heartbeat_timeout_s: float = 3.0  # the PLC's heartbeat unchanged this long is an event
    backoff_s: float = 0.2  # first wait before reconnecting, doubled up to backoff_max_s
    backoff_max_s: float = 5.0

    def __post_init__(self) -> None:
        if self.poll_hz < 10.0:
            raise ValueError(f"poll_hz {self.poll_hz}: the interface needs 10 Hz or faster")


@dataclass(frozen=True)
class PlcEvent:
    """Something the cell must know: kind (connected, connection_lost, request_failed, heartbeat_lost,
    heartbeat_restored, command, unknown_command, pallet, conveyor, mode_request, recipe_request)."""

    kind: str
    detail: dict[str, Any] = field(default_factory=dict)
    at: float = field(default_factory=time.monotonic)


class RequestFailed(Exception):
    """A Modbus request not answered, not in time, or out of step (a wrong transaction id)."""


class ExceptionAnswer(RequestFailed):
    """The PLC answered with a Modbus exception: it is there, the connection stays."""


class RegisterClient(Protocol):
    """What the link needs of a Modbus client: pymodbus's ModbusTcpClient, or a PLC program in the same
    process (the simulators' in-process tier)."""

    def connect(self) -> bool: ...

    def close(self) -> None: ...

    # Answers like pymodbus's: `registers`, and `isError()` true for an exception response (`exception_code`).
    def read_holding_registers(self, address: int, *, count: int = 1, device_id: int = 1) -> Any: ...

    def write_registers(self, address: int, values: Sequence[int], *, device_id: int = 1) -> Any: ...


class PlcLink:
    def __init__(self, settings: PlcSettings, client: RegisterClient | None = None) -> None:
        """`client`: how the registers are reached; by default Modbus TCP to settings.host:port."""
        self.settings = settings
        self.device = f"PLC at {settings.host}:{settings.port}"
        self.events: queue.Queue[PlcEvent] = queue.Queue()
        self._lock = threading.Lock()
        self._cell = CellWords()
        self._confirmed = CellWords()  # the cell's words as the PLC last acknowledged them
        self._plc: PlcWords | None = None
        self._connected = False
        self._heartbeat_seen = (0, time.monotonic())
        self._heartbeat_stale = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="plc-link", daemon=True)
        self._client: RegisterClient = client or ModbusTcpClient(
            settings.host,
            port=settings.port,
            timeout=settings.timeout_s,
            retries=0,
            reconnect_delay=0,
            reconnect_delay_max=0,
        )
        self.cycles = 0
        self.failures = 0

    # ------------------------------------------------------------------ what the cell uses
    def start(self) -> None:
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self._client.close()

    def set_status(self, **changes: int) -> None:
        """State, mode, alarm, counters, zones: written on the next cycle."""
        with self._lock:
            self._cell = replace(self._cell, **changes)

    def acknowledge(self, command_seq: int, result: CommandResult) -> None:
        """Answer a command: the PLC sees its command_seq echoed with the result."""
        self.set_status(command_ack_seq=command_seq, command_result=int(result))

    def wicket_placed(self) -> None:
        """A wicket is released on the conveyor: placed_seq steps on (the PLC indexes the conveyor)."""
        with self._lock:
            self._cell = replace(
                self._cell,
                placed_seq=(self._cell.placed_seq + 1) % COUNTER_MODULUS,
                wickets_placed=self._cell.wickets_placed + 1,
            )

    @property
    def confirmed(self) -> CellWords:
        """The cell's words as the PLC holds them: those of the last write it acknowledged."""
        return self._confirmed

    @property
    def plc(self) -> PlcWords | None:
        """The PLC's words as last read, or None before the first read."""
        return self._plc

    @property
    def cell(self) -> CellWords:
        return self._cell

    @property
    def connected(self) -> bool:
        return self._connected

    def heartbeat_age_s(self) -> float:
        return time.monotonic() - self._heartbeat_seen[1]

    def next_event(self, timeout_s: float) -> PlcEvent | None:
        try:
            return self.events.get(timeout=timeout_s)
        except queue.Empty:
            return None

    # ------------------------------------------------------------------ the poll thread
    def _emit(self, kind: str, **detail: Any) -> None:
        self.events.put(PlcEvent(kind, detail))
        log.info("plc_" + kind, **detail)

    def _run(self) -> None:
        period = 1.0 / self.settings.poll_hz
        delay = self.settings.backoff_s
        next_cycle = time.monotonic()
        while not self._stop.is_set():
            if not self._connected:
                if self._connect():
                    delay = self.settings.backoff_s
                else:
                    self._check_heartbeat()  # a PLC that stays unreachable is one whose heartbeat is not seen
                    self._stop.wait(delay)
                    delay = min(delay * 2, self.settings.backoff_max_s)
                    continue
            try:
                self._cycle()
            except ExceptionAnswer as answer:
                self.failures += 1
                self._emit("request_failed", reason=str(answer))
            except RequestFailed as failure:  # the stream may be out of step: start a clean connection
                self.failures += 1
                self._lose(str(failure))
            self._check_heartbeat()
            next_cycle = max(next_cycle + period, time.monotonic())
            self._stop.wait(max(next_cycle - time.monotonic(), 0.0))

    def _connect(self) -> bool:
        self._client.close()
        try:
            if not self._client.connect():
                return False
        except OSError:
            return False
        try:
            first = self._read()
            counters = self._counters_at_plc() if self._plc is None else {}
        except RequestFailed as failure:
            self._client.close()
            log.warning("plc_connect_failed", reason=str(failure))
            return False
        if self._plc is None:
            # Commands given before the cell was there are history, not orders: start from the PLC's seq.
            self.set_status(command_ack_seq=first.command_seq, **counters)
        self._connected = True
        previous, self._plc = self._plc, first
        self._heartbeat_seen = (first.plc_heartbeat, time.monotonic())
        self._emit("connected", host=self.settings.host, port=self.settings.port)
        if previous is not None:
            self._changes(previous, first)
        return True

    def _counters_at_plc(self) -> dict[str, int]:
        """placed_seq and wickets_placed as the PLC holds them from the cell's last write: a cell started
        again goes on from there, so that its restart is not taken for a placement."""
        try:
            response = self._request(
                "read cell words",
                lambda: self._client.read_holding_registers(
                    self.settings.base + CELL_AREA, count=CELL_WORDS, device_id=self.settings.device_id
                ),
            )
        except ExceptionAnswer as answer:  # a PLC that will not show them: count from zero
            log.warning("plc_cell_words_unread", reason=str(answer))
            return {}
        back = cell_words(response.registers)
        return {"placed_seq": back.placed_seq, "wickets_placed": back.wickets_placed}

    def _lose(self, reason: str) -> None:
        self._connected = False
        self._client.close()
        self._emit("connection_lost", reason=reason)

    def _request(self, what: str, call: Any) -> Any:
        try:
            response = call()
        except (ModbusException, OSError) as error:  # no answer, late, a wrong transaction id, a reset socket
            raise RequestFailed(f"{what}: {error}") from error
        if response.isError():
            raise ExceptionAnswer(f"{what}: exception response, code {getattr(response, 'exception_code', '?')}")
        return response

    def _read(self) -> PlcWords:
        response = self._request(
            "read PLC words",
            lambda: self._client.read_holding_registers(
                self.settings.base + PLC_AREA, count=PLC_WORDS, device_id=self.settings.device_id
            ),
        )
        if len(response.registers) != PLC_WORDS:
            raise RequestFailed(f"read PLC words: {len(response.registers)} registers, expected {PLC_WORDS}")
        return plc_words(response.registers)

    def _cycle(self) -> None:
        current = self._read()
        previous, self._plc = self._plc, current
        if previous is not None:
            self._changes(previous, current)
        with self._lock:
            self._cell = replace(self._cell, cell_heartbeat=(self._cell.cell_heartbeat + 1) % COUNTER_MODULUS)
            outgoing = words(self._cell)
        self._request(
            "write cell words",
            lambda: self._client.write_registers(
                self.settings.base + CELL_AREA, outgoing, device_id=self.settings.device_id
            ),
        )
        assert len(outgoing) == CELL_WORDS
        self._confirmed = cell_words(outgoing)
        self.cycles += 1

    def _changes(self, old: PlcWords, new: PlcWords) -> None:
        if new.plc_heartbeat != self._heartbeat_seen[0]:
            self._heartbeat_seen = (new.plc_heartbeat, time.monotonic())
        if advanced(new.command_seq, old.command_seq):
            if new.command in {c.value for c in Command} - {Command.NONE}:
                self._emit("command", command=Command(new.command).name, seq=new.command_seq)
            else:  # the driver answers what no cell could take
                self.acknowledge(new.command_seq, CommandResult.UNKNOWN)
                self._emit("unknown_command", command=new.command, seq=new.command_seq)
        if new.pallet_present != old.pallet_present or new.pallet_seq != old.pallet_seq:
            self._emit("pallet", present=bool(new.pallet_present), seq=new.pallet_seq)
        if new.conveyor_ready != old.conveyor_ready:
            self._emit("conveyor", ready=bool(new.conveyor_ready))
        if new.mode_request != old.mode_request:
            self._emit("mode_request", mode=new.mode_request)
        if new.recipe_request != old.recipe_request:
            self._emit("recipe_request", recipe=new.recipe_request)

    def _check_heartbeat(self) -> None:
        stale = self.heartbeat_age_s() > self.settings.heartbeat_timeout_s
        if stale != self._heartbeat_stale:
            self._heartbeat_stale = stale
            self._emit("heartbeat_lost" if stale else "heartbeat_restored", age_s=round(self.heartbeat_age_s(), 2))
