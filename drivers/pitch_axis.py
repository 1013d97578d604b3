"""The gripper's pitch axis: a servo drive with the CiA 402 profile over Modbus TCP (pymodbus), which
sets the spacing of the two fingers (docs/pitch-axis.md).

The cell enables the drive through the power state machine, homes it once after power-up (and
whenever the drive says its position is lost), starts a move to each grip's spacing while the
arm approaches, and waits for it to stand there before the fingers close. A drive in Fault raises
`AxisFault` with its error code and what it means; `reset()` acknowledges it.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Any, Protocol

import structlog
from pymodbus.client import ModbusTcpClient
from pymodbus.exceptions import ModbusException

from drivers.axis_interface import (
    DISABLE_VOLTAGE,
    ENABLE_OPERATION,
    HOME_ON_NEGATIVE_LIMIT,
    HOMING_ATTAINED,
    POSITION_UNIT_MM,
    REGISTER_COUNT,
    SHUTDOWN,
    SWITCH_ON,
    Control,
    DriveState,
    OperationMode,
    Register,
    Status,
    drive_state,
    error_text,
    join32,
    split32,
)
from drivers.errors import CommandRefused, DeviceConnectionError, DeviceError, DeviceTimeout

log = structlog.get_logger("drivers.pitch_axis")


class AxisFault(DeviceError):
    """The drive is in Fault (or went there during a move): its error code says why."""

    def __init__(self, device: str, code: int, doing: str) -> None:
        self.code = code
        super().__init__(device, f"drive fault 0x{code:04X} while {doing}: {error_text(code)}")


class AxisNotHomed(CommandRefused):
    """The drive does not know where the carriages are (never homed, or its count was lost): home it."""


@dataclass(frozen=True)
class AxisSettings:
    host: str
    port: int = 502
    device_id: int = 1
    travel_mm: tuple[float, float] = (100.0, 700.0)  # the spacings the axis can set
    speed_mm_s: float = 500.0
    acceleration_mm_s2: float = 2500.0
    homing_speed_mm_s: float = 50.0
    following_window_mm: float = 2.0
    position_tolerance_mm: float = 0.2  # standing within this of the target is there
    timeout_s: float = 0.5  # one request
    state_timeout_s: float = 2.0  # the power state machine's transitions
    move_timeout_s: float = 5.0  # a move across the whole travel takes about 1.5 s
    home_timeout_s: float = 20.0  # 600 mm at the homing speed: 12 s
    poll_s: float = 0.005


@dataclass(frozen=True)
class AxisStatus:
    state: DriveState
    position_mm: float
    moving: bool
    error_code: int
    following_error_mm: float
    warning: bool


class PitchAxis(Protocol):
    """What the cell needs from the axis that sets the finger spacing, whatever drives it."""

    homed: bool  # as the drive said when last enabled or homed
    device: str  # how its errors name it

    def connect(self) -> None: ...

    def close(self) -> None: ...

    def status(self) -> AxisStatus: ...

    def enable(self) -> None: ...

    def reset(self) -> None: ...

    def home(self) -> None: ...

    def start_move(self, spacing_mm: float) -> None: ...

    def wait_until_there(self, spacing_mm: float) -> float: ...


class Cia402Axis:
    def __init__(self, settings: AxisSettings, client: Any | None = None) -> None:
        self.settings = settings
        self.device = f"pitch axis at {settings.host}:{settings.port}"
        self._client = client or ModbusTcpClient(
            settings.host, port=settings.port, timeout=settings.timeout_s, retries=0
        )
        self._lock = threading.Lock()
        self._control = int(DISABLE_VOLTAGE)
        self.homed = False

    # ------------------------------------------------------------------ registers
    def connect(self) -> None:
        if not self._client.connect():
            raise DeviceConnectionError(self.device, "cannot connect")

    def close(self) -> None:
        self._client.close()

    def _read(self) -> list[int]:
        with self._lock:
            try:
                answer = self._client.read_holding_registers(0, count=REGISTER_COUNT, device_id=self.settings.device_id)
            except ModbusException as error:
                raise DeviceTimeout(self.device, f"no answer: {error}") from error
        if answer.isError():
            raise DeviceError(self.device, f"the drive refused a read: {answer}")
        return list(answer.registers)

    def _write(self, register: Register, values: list[int]) -> None:
        with self._lock:
            try:
                answer = self._client.write_registers(int(register), values, device_id=self.settings.device_id)
            except ModbusException as error:
                raise DeviceTimeout(self.device, f"no answer: {error}") from error
        if answer.isError():
            raise DeviceError(self.device, f"the drive refused a write of {register.name}: {answer}")

    def _command(self, word: int) -> None:
        self._control = word
        self._write(Register.CONTROLWORD, [word])

    def status(self) -> AxisStatus:
        image = self._read()
        word = image[Register.STATUSWORD]
        return AxisStatus(
            drive_state(word),
            join32(*image[Register.POSITION_ACTUAL : Register.POSITION_ACTUAL + 2]) * POSITION_UNIT_MM,
            not word & Status.TARGET_REACHED,
            image[Register.ERROR_CODE],
            join32(*image[Register.FOLLOWING_ERROR_ACTUAL : Register.FOLLOWING_ERROR_ACTUAL + 2]) * POSITION_UNIT_MM,
            bool(word & Status.WARNING),
        )

    def _statusword(self) -> int:
        return self._read()[Register.STATUSWORD]

    def _wait(self, what: str, done: Any, timeout_s: float, faults_raise: bool = True) -> int:
        """Poll the statusword until `done(word)`; a Fault on the way raises it (unless `faults_raise` is off)."""
        deadline = time.monotonic() + timeout_s
        while True:
            image = self._read()
            word = image[Register.STATUSWORD]
            if faults_raise and drive_state(word) in (DriveState.FAULT, DriveState.FAULT_REACTION_ACTIVE):
                raise AxisFault(self.device, image[Register.ERROR_CODE], what)
            if done(word):
                return word
            if time.monotonic() > deadline:
                raise DeviceTimeout(self.device, f"{what}: not done after {timeout_s:g} s (statusword 0x{word:04X})")
            time.sleep(self.settings.poll_s)

    # ------------------------------------------------------------------ the power state machine
    def enable(self) -> None:
        """Through Ready to switch on and Switched on to Operation enabled, with the profile's limits set."""
        s = self.settings
        state = drive_state(self._statusword())
        if state in (DriveState.FAULT, DriveState.FAULT_REACTION_ACTIVE):
            raise AxisFault(self.device, self.status().error_code, "enabling")
        if state != DriveState.OPERATION_ENABLED:
            self._write(Register.PROFILE_VELOCITY, [round(s.speed_mm_s), round(s.acceleration_mm_s2)])
            self._write(Register.FOLLOWING_ERROR_WINDOW, [round(s.following_window_mm / POSITION_UNIT_MM)])
            for word, reached in (
                (SHUTDOWN, DriveState.READY_TO_SWITCH_ON),
                (SWITCH_ON, DriveState.SWITCHED_ON),
                (ENABLE_OPERATION, DriveState.OPERATION_ENABLED),
            ):
                self._command(int(word))
                self._wait(
                    f"enabling ({reached.name.lower()})", lambda w, r=reached: drive_state(w) == r, s.state_timeout_s
                )
        self.homed = self._homing_attained()
        log.info("axis_enabled", device=self.device, homed=self.homed)

    def _homing_attained(self) -> bool:
        """Whether the drive still knows its position: in homing mode, statusword bit 12 says so."""
        self._write(Register.MODES_OF_OPERATION, [int(OperationMode.HOMING)])
        attained = bool(self._statusword() & HOMING_ATTAINED)
        self._write(Register.MODES_OF_OPERATION, [int(OperationMode.PROFILE_POSITION)])
        return attained

    def reset(self) -> None:
        """Acknowledge a fault (the rising edge of fault reset) once its reaction is over, then enable again."""
        self._wait(
            "the fault reaction",
            lambda w: drive_state(w) != DriveState.FAULT_REACTION_ACTIVE,
            self.settings.state_timeout_s,
            faults_raise=False,
        )
        self._command(int(DISABLE_VOLTAGE))
        self._command(int(Control.FAULT_RESET))
        self._wait(
            "resetting the fault",
            lambda w: drive_state(w) == DriveState.SWITCH_ON_DISABLED,
            self.settings.state_timeout_s,
            faults_raise=False,
        )
        self._command(int(DISABLE_VOLTAGE))
        self.enable()

    # ------------------------------------------------------------------ motion
    def home(self) -> None:
        """Homing method 17: to the closed end's limit switch, which the drive then counts from."""
        s = self.settings
        self.enable()
        self._write(Register.MODES_OF_OPERATION, [int(OperationMode.HOMING)])
        self._write(Register.HOMING_METHOD, [HOME_ON_NEGATIVE_LIMIT, round(s.homing_speed_mm_s)])
        self._command(int(ENABLE_OPERATION))
        self._command(int(ENABLE_OPERATION | Control.NEW_SETPOINT))
        started = time.monotonic()
        self._wait(
            "homing",
            lambda w: bool(w & Status.SETPOINT_ACK) and bool(w & Status.TARGET_REACHED),
            s.home_timeout_s,
        )
        self._command(int(ENABLE_OPERATION))
        self._write(Register.MODES_OF_OPERATION, [int(OperationMode.PROFILE_POSITION)])
        self.homed = True
        log.info("axis_homed", device=self.device, seconds=round(time.monotonic() - started, 2))

    def start_move(self, spacing_mm: float) -> None:
        """Send the axis to this spacing and return once the drive took the set-point (it moves on its own)."""
        s = self.settings
        low, high = s.travel_mm
        if not low <= spacing_mm <= high:
            raise CommandRefused(
                self.device, f"a spacing of {spacing_mm:.1f} mm is beyond the travel {low:g}-{high:g} mm"
            )
        if not self.homed:
            raise AxisNotHomed(self.device, "not homed since it was enabled")
        self._wait("a move", lambda w: bool(w & Status.TARGET_REACHED), s.move_timeout_s)  # single set-point
        self._write(Register.TARGET_POSITION, split32(round(spacing_mm / POSITION_UNIT_MM)))
        self._command(int(ENABLE_OPERATION))
        self._command(int(ENABLE_OPERATION | Control.NEW_SETPOINT))
        deadline = time.monotonic() + s.state_timeout_s
        while True:
            image = self._read()
            word = image[Register.STATUSWORD]
            if drive_state(word) in (DriveState.FAULT, DriveState.FAULT_REACTION_ACTIVE):
                raise AxisFault(self.device, image[Register.ERROR_CODE], f"starting a move to {spacing_mm:.1f} mm")
            if word & Status.SETPOINT_ACK:
                break
            if word & Status.WARNING:
                self.homed = False
                self._command(int(ENABLE_OPERATION))
                raise AxisNotHomed(self.device, "the drive refused the set-point: its position is lost, home it")
            if word & Status.INTERNAL_LIMIT:
                self._command(int(ENABLE_OPERATION))
                raise CommandRefused(self.device, f"{spacing_mm:.1f} mm is beyond the drive's software limits")
            if drive_state(word) != DriveState.OPERATION_ENABLED:
                self.homed = False
                raise AxisNotHomed(
                    self.device, f"the drive left Operation enabled ({drive_state(word).name}): enable and home it"
                )
            if time.monotonic() > deadline:
                raise DeviceTimeout(self.device, f"the set-point to {spacing_mm:.1f} mm was not acknowledged")
            time.sleep(s.poll_s)
        self._command(int(ENABLE_OPERATION))

    def wait_until_there(self, spacing_mm: float) -> float:
        """Wait until the axis stands at this spacing; the spacing it reports."""
        s = self.settings
        self._wait("a move", lambda w: bool(w & Status.TARGET_REACHED), s.move_timeout_s)
        position = self.status().position_mm
        if abs(position - spacing_mm) > s.position_tolerance_mm:
            raise CommandRefused(
                self.device, f"stands at {position:.2f} mm, not at {spacing_mm:.2f} mm (a move halted or replaced?)"
            )
        return position
