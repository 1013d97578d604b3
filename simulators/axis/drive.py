"""A servo drive with the CiA 402 profile driving the gripper's pitch axis: the power state machine,
profile position and homing modes, trapezoidal motion, following error, and the faults a drive has.

The drive is evaluated when it is asked (each Modbus request, each look of the twin): the motion is
a trapezoid in time, so its position at any moment is exact without a thread stepping it. Its
parameters (docs/pitch-axis.md) are those of a belt-driven double carriage with a servo motor:
- travel 100-700 mm of finger spacing (every recipe's pin spacing, 120-640 mm, with room each side);
- at most 600 mm/s and 3000 mm/s^2 of spacing (each carriage moves half of that);
- the closed end's limit switch is its home, found at 50 mm/s;
- before homing the incremental encoder counts from wherever the carriages stood at power-up.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass

from drivers.axis_interface import (
    HOME_ON_NEGATIVE_LIMIT,
    POSITION_UNIT_MM,
    REGISTER_COUNT,
    STATE_BITS,
    Control,
    DriveState,
    ErrorCode,
    OperationMode,
    Register,
    Status,
    join32,
    split32,
)
from simulators.ur.motion import Trapezoid

TRAVEL_MM = (100.0, 700.0)
MAX_SPEED_MM_S, MAX_ACCELERATION_MM_S2 = 600.0, 3000.0
QUICK_STOP_DECELERATION_MM_S2 = 6000.0  # the quick stop ramp: twice the profile's best
DEFAULT_FOLLOWING_WINDOW = 200  # counts: 2 mm
FAULT_REACTION_S = 0.01  # the drive brakes and opens its power stage before it reports Fault


@dataclass
class Move:
    """A trapezoid from `start_mm` to `end_mm`, begun at `started` (drive clock)."""

    start_mm: float
    end_mm: float
    profile: Trapezoid
    started: float

    @staticmethod
    def plan(start_mm: float, end_mm: float, speed: float, acceleration: float, now: float) -> Move:
        return Move(start_mm, end_mm, Trapezoid.plan(end_mm - start_mm, speed, acceleration), now)

    @property
    def _direction(self) -> float:
        return 1.0 if self.end_mm >= self.start_mm else -1.0

    def at(self, now: float) -> float:
        return self.start_mm + self._direction * self.profile.covered(now - self.started)

    def velocity(self, now: float) -> float:
        return self._direction * self.profile.velocity(now - self.started)

    def done(self, now: float) -> bool:
        return now - self.started >= self.profile.duration


@dataclass
class Brake:
    """From `start_mm` at `speed` (signed, mm/s) to rest at `deceleration`, begun at `started`."""

    start_mm: float
    speed: float
    deceleration: float
    started: float

    @staticmethod
    def of(moving: Move | Brake, deceleration: float, now: float) -> Brake:
        return Brake(moving.at(now), moving.velocity(now), deceleration, now)

    def _t(self, now: float) -> float:
        return min(max(now - self.started, 0.0), abs(self.speed) / self.deceleration)

    def at(self, now: float) -> float:
        t = self._t(now)
        return self.start_mm + self.speed * t - math.copysign(0.5 * self.deceleration * t * t, self.speed)

    def velocity(self, now: float) -> float:
        return self.speed - math.copysign(self.deceleration * self._t(now), self.speed)

    def done(self, now: float) -> bool:
        return now - self.started >= abs(self.speed) / self.deceleration


@dataclass
class DriveFaults:
    """Injected faults: a jammed carriage (it stops where it is; the profile goes on, the following
    error grows), a fault the drive raises now (its code), an encoder that lost its count (homing
    needed again), a drive that does not answer (the server's)."""

    jammed: bool = False
    silent: bool = False


class Drive:
    def __init__(self, clock: Callable[[], float], position_mm: float = 400.0, encoder_offset_mm: float = 37.5) -> None:
        """`position_mm`: where the carriages truly stand at power-up; `encoder_offset_mm`: what the
        unhomed encoder reads off the truth by."""
        self.clock = clock
        self.lock = threading.RLock()
        self.faults = DriveFaults()
        self.state = DriveState.SWITCH_ON_DISABLED  # Not ready to switch on passes by itself at power-up
        self.controlword = 0
        self.mode = OperationMode.PROFILE_POSITION
        self.target = 0
        self.speed_mm_s, self.acceleration_mm_s2 = 200.0, 1000.0
        self.following_window = DEFAULT_FOLLOWING_WINDOW
        self.homing_method, self.homing_speed_mm_s = HOME_ON_NEGATIVE_LIMIT, 50.0
        self.error = ErrorCode.NONE
        self.homed = False
        self.encoder_offset_mm = encoder_offset_mm
        self._true_mm = position_mm  # where the carriages stand when no move runs
        self._move: Move | Brake | None = None  # the profile's demand
        self._jammed_at: float | None = None  # the true position where a jam holds the carriages
        self._homing = False
        self._setpoint_ack = False
        self._limit = False
        self._warning = False
        self._fault_at: float | None = None
        self.setpoints = 0  # set-points taken, for the twin's log

    # ------------------------------------------------------------------ what the world sees
    def true_mm(self) -> float:
        """The real finger spacing now: what the twin's fingers stand at."""
        with self.lock:
            self._advance()
            return self._actual()

    def _demand(self) -> float:
        return self._move.at(self.clock()) if self._move is not None else self._true_mm

    def _actual(self) -> float:
        return self._jammed_at if self._jammed_at is not None else self._demand()

    # ------------------------------------------------------------------ time
    def _advance(self) -> None:
        """Bring the drive to now: the jam, the following error, a move's end, the fault reaction."""
        now = self.clock()
        if self._fault_at is not None and now - self._fault_at >= FAULT_REACTION_S:
            self.state, self._fault_at = DriveState.FAULT, None
        if self.faults.jammed and self._jammed_at is None:
            self._jammed_at = self._demand()
        if self._move is not None and self._jammed_at is not None and self.state == DriveState.OPERATION_ENABLED:
            if abs(self._demand() - self._jammed_at) / POSITION_UNIT_MM > self.following_window:
                self._raise_fault(ErrorCode.FOLLOWING_ERROR)
        if self._move is not None and self._move.done(now):
            self._true_mm = self._actual()
            self._move = None
            if self._homing:
                self._homing = False
                if self._jammed_at is None:
                    self.homed, self.encoder_offset_mm = True, 0.0
        if self.state == DriveState.QUICK_STOP_ACTIVE and self._move is None:
            self.state = DriveState.SWITCH_ON_DISABLED

    def _raise_fault(self, code: ErrorCode) -> None:
        """The drive brakes at once (a jam holds where it is) and reports Fault after its reaction."""
        now = self.clock()
        self.error = code
        if self._move is not None:
            self._true_mm = self._actual()
        self._move, self._homing = None, False
        self.state, self._fault_at = DriveState.FAULT_REACTION_ACTIVE, now

    def raise_fault(self, code: ErrorCode) -> None:
        """An injected fault: the drive detects it now."""
        with self.lock:
            self._advance()
            self._raise_fault(code)

    def lose_home(self) -> None:
        """The encoder lost its count (a supply dip): the drive must be homed again."""
        with self.lock:
            self._advance()
            self.homed = False
            self.encoder_offset_mm = 23.0
            if self.state not in (DriveState.FAULT, DriveState.FAULT_REACTION_ACTIVE):
                self._move = None
                self.state = DriveState.SWITCH_ON_DISABLED

    def set_jammed(self, jammed: bool) -> None:
        with self.lock:
            self._advance()
            self.faults.jammed = jammed
            if not jammed and self._jammed_at is not None:
                self._true_mm, self._jammed_at = self._jammed_at, None
                self._move = None

    # ------------------------------------------------------------------ registers
    def registers(self) -> list[int]:
        with self.lock:
            self._advance()
            image = [0] * REGISTER_COUNT
            image[Register.CONTROLWORD] = self.controlword
            image[Register.STATUSWORD] = self._statusword()
            image[Register.MODES_OF_OPERATION] = int(self.mode)
            image[Register.MODES_OF_OPERATION_DISPLAY] = int(self.mode)
            image[Register.TARGET_POSITION : Register.TARGET_POSITION + 2] = split32(self.target)
            counts = round((self._actual() - self.encoder_offset_mm) / POSITION_UNIT_MM)
            image[Register.POSITION_ACTUAL : Register.POSITION_ACTUAL + 2] = split32(counts)
            image[Register.PROFILE_VELOCITY] = round(self.speed_mm_s)
            image[Register.PROFILE_ACCELERATION] = round(self.acceleration_mm_s2)
            lag = round((self._demand() - self._actual()) / POSITION_UNIT_MM)
            image[Register.FOLLOWING_ERROR_ACTUAL : Register.FOLLOWING_ERROR_ACTUAL + 2] = split32(lag)
            image[Register.FOLLOWING_ERROR_WINDOW] = self.following_window
            image[Register.ERROR_CODE] = int(self.error)
            image[Register.HOMING_METHOD] = self.homing_method
            image[Register.HOMING_SPEED] = round(self.homing_speed_mm_s)
            return image

    def _statusword(self) -> int:
        word = STATE_BITS[self.state][1] | Status.REMOTE
        if self.state in (DriveState.READY_TO_SWITCH_ON, DriveState.SWITCHED_ON, DriveState.OPERATION_ENABLED):
            word |= Status.VOLTAGE_ENABLED
        if self._warning:
            word |= Status.WARNING
        if self._limit:
            word |= Status.INTERNAL_LIMIT
        if self._move is None and self.state == DriveState.OPERATION_ENABLED:
            word |= Status.TARGET_REACHED
        if self.mode == OperationMode.HOMING:
            if self.homed and not self._homing:
                word |= Status.SETPOINT_ACK  # homing attained
            if self.error == ErrorCode.FOLLOWING_ERROR and self.state == DriveState.FAULT:
                word |= Status.FOLLOWING_ERROR  # homing error
        else:
            if self._setpoint_ack:
                word |= Status.SETPOINT_ACK
            if self.error == ErrorCode.FOLLOWING_ERROR:
                word |= Status.FOLLOWING_ERROR
        return word

    def write(self, address: int, values: list[int]) -> None:
        """A write of the master: the registers from `address` on (only writable ones; checked by the server)."""
        with self.lock:
            self._advance()
            for offset, value in enumerate(values):
                register = address + offset
                if register == Register.CONTROLWORD:
                    self._control(value)
                elif register == Register.MODES_OF_OPERATION:
                    self.mode = OperationMode(value) if value in OperationMode._value2member_map_ else self.mode
                elif register == Register.TARGET_POSITION:
                    self.target = join32(value, split32(self.target)[1])
                elif register == Register.TARGET_POSITION + 1:
                    self.target = join32(split32(self.target)[0], value)
                elif register == Register.PROFILE_VELOCITY:
                    self.speed_mm_s = float(value)
                elif register == Register.PROFILE_ACCELERATION:
                    self.acceleration_mm_s2 = float(value)
                elif register == Register.FOLLOWING_ERROR_WINDOW:
                    self.following_window = value
                elif register == Register.HOMING_METHOD:
                    self.homing_method = value
                elif register == Register.HOMING_SPEED:
                    self.homing_speed_mm_s = float(value)

    def _control(self, word: int) -> None:
        """The power state machine's transitions, then the operation mode's handshake bits."""
        rising = word & ~self.controlword
        self.controlword = word
        command = word & 0x8F
        state = self.state
        if state == DriveState.FAULT:
            if rising & Control.FAULT_RESET:
                self.error, self._warning = ErrorCode.NONE, False
                self.state = DriveState.SWITCH_ON_DISABLED
            return
        if state == DriveState.FAULT_REACTION_ACTIVE:
            return
        if not word & Control.ENABLE_VOLTAGE:
            self._stop_now()
            self.state = DriveState.SWITCH_ON_DISABLED
            return
        if not word & Control.QUICK_STOP:
            if state == DriveState.OPERATION_ENABLED:
                self._brake(QUICK_STOP_DECELERATION_MM_S2)
                self.state = DriveState.QUICK_STOP_ACTIVE
                self._advance()
            elif state in (DriveState.READY_TO_SWITCH_ON, DriveState.SWITCHED_ON):
                self.state = DriveState.SWITCH_ON_DISABLED
            return
        if command & 0x07 == 0x06:  # shutdown
            if state in (DriveState.SWITCH_ON_DISABLED, DriveState.SWITCHED_ON, DriveState.OPERATION_ENABLED):
                self._stop_now()
                self.state = DriveState.READY_TO_SWITCH_ON
            return
        if command == 0x07:  # switch on, or disable operation
            if state == DriveState.READY_TO_SWITCH_ON:
                self.state = DriveState.SWITCHED_ON
            elif state == DriveState.OPERATION_ENABLED:
                self._brake(self.acceleration_mm_s2)
                self.state = DriveState.SWITCHED_ON
            return
        if command == 0x0F:  # enable operation
            if state in (DriveState.SWITCHED_ON, DriveState.QUICK_STOP_ACTIVE):
                self.state = DriveState.OPERATION_ENABLED
            elif state == DriveState.READY_TO_SWITCH_ON:
                self.state = DriveState.SWITCHED_ON  # the profile goes through Switched on
            if self.state == DriveState.OPERATION_ENABLED:
                self._operate(word, rising)

    def _operate(self, word: int, rising: int) -> None:
        if not word & Control.NEW_SETPOINT:
            self._setpoint_ack = False
        if word & Control.HALT:
            if self._move is not None:
                self._brake(self.acceleration_mm_s2)
            return
        if not rising & Control.NEW_SETPOINT:
            return
        if self.mode == OperationMode.HOMING:
            self._home()
        else:
            self._setpoint(bool(word & Control.RELATIVE))

    def _setpoint(self, relative: bool) -> None:
        """Profile position: take the target, if the axis is homed and it is within the travel."""
        if not self.homed:
            self._warning = True  # an absolute move of an unhomed axis goes nowhere it knows
            return
        if self._move is not None:
            return  # single set-point: a new one is taken once the axis stands (not acknowledged before)
        goal = self.target * POSITION_UNIT_MM + (self._actual() if relative else 0.0)
        low, high = TRAVEL_MM
        self._limit = not low <= goal <= high
        if self._limit:
            return
        self._warning = False
        speed = min(max(self.speed_mm_s, 1.0), MAX_SPEED_MM_S)
        acceleration = min(max(self.acceleration_mm_s2, 1.0), MAX_ACCELERATION_MM_S2)
        self._start(goal, speed, acceleration)
        self._setpoint_ack = True
        self.setpoints += 1

    def _home(self) -> None:
        """Homing method 17: toward the closed end's limit switch; its position is the travel's low end."""
        if self.homing_method != HOME_ON_NEGATIVE_LIMIT:
            self._warning = True
            return
        self.homed, self._homing = False, True
        self._start(TRAVEL_MM[0], max(self.homing_speed_mm_s, 1.0), MAX_ACCELERATION_MM_S2)

    def _start(self, goal: float, speed: float, acceleration: float) -> None:
        if self._move is not None:
            self._true_mm = self._actual()
        start = self._true_mm if self._jammed_at is None else self._jammed_at
        self._move = Move.plan(start, goal, speed, acceleration, self.clock())

    def _brake(self, deceleration: float) -> None:
        if self._move is None:
            return
        self._move = Brake.of(self._move, deceleration, self.clock())
        self._homing = False

    def _stop_now(self) -> None:
        """The power stage opens: the carriages coast to rest where they are (a short belt axis: at once)."""
        if self._move is not None:
            self._true_mm = self._actual()
        self._move, self._homing = None, False

    def snapshot(self) -> dict:
        with self.lock:
            self._advance()
            return {
                "state": self.state.name,
                "mode": self.mode.name,
                "true_mm": round(self._actual(), 3),
                "homed": self.homed,
                "moving": self._move is not None,
                "error_code": int(self.error),
                "setpoints": self.setpoints,
                "jammed": self.faults.jammed,
                "silent": self.faults.silent,
            }
