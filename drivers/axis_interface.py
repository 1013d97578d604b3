"""The contract between the cell and the gripper's pitch axis: a servo drive with the CiA 402 drive
profile, reached over Modbus TCP (docs/pitch-axis.md).

The drive's objects are mapped onto holding registers of device id 1, as drives with a Modbus TCP
interface do; a 32-bit object takes two registers, high word first. Positions are the finger
spacing (the distance between the two fingers' axes) in hundredths of a millimetre. The driver
(drivers/pitch_axis.py) and the drive simulator (simulators/axis/) both read the map from here.
"""

from __future__ import annotations

from enum import IntEnum, IntFlag

POSITION_UNIT_MM = 0.01  # one count of target_position, position_actual and following_error


class Register(IntEnum):
    """Holding register addresses (the CiA 402 object each stands for)."""

    CONTROLWORD = 0  # 0x6040, written
    STATUSWORD = 1  # 0x6041
    MODES_OF_OPERATION = 2  # 0x6060, written
    MODES_OF_OPERATION_DISPLAY = 3  # 0x6061
    TARGET_POSITION = 4  # 0x607A, int32 (4-5), written
    POSITION_ACTUAL = 6  # 0x6064, int32 (6-7)
    PROFILE_VELOCITY = 8  # 0x6081, mm/s, written
    PROFILE_ACCELERATION = 9  # 0x6083, mm/s^2, written
    FOLLOWING_ERROR_ACTUAL = 10  # 0x60F4, int32 (10-11)
    FOLLOWING_ERROR_WINDOW = 12  # 0x6065, counts, written
    ERROR_CODE = 13  # 0x603F
    HOMING_METHOD = 14  # 0x6098, written
    HOMING_SPEED = 15  # 0x6099, mm/s, written


REGISTER_COUNT = 16
WRITABLE = frozenset(
    {
        Register.CONTROLWORD,
        Register.MODES_OF_OPERATION,
        Register.TARGET_POSITION,
        Register.TARGET_POSITION + 1,
        Register.PROFILE_VELOCITY,
        Register.PROFILE_ACCELERATION,
        Register.FOLLOWING_ERROR_WINDOW,
        Register.HOMING_METHOD,
        Register.HOMING_SPEED,
    }
)


class Control(IntFlag):
    """Controlword bits (0x6040)."""

    SWITCH_ON = 0x0001
    ENABLE_VOLTAGE = 0x0002
    QUICK_STOP = 0x0004  # low active: 0 commands a quick stop
    ENABLE_OPERATION = 0x0008
    NEW_SETPOINT = 0x0010  # profile position: a rising edge takes the target; homing: start
    CHANGE_SET_IMMEDIATELY = 0x0020
    RELATIVE = 0x0040
    FAULT_RESET = 0x0080  # a rising edge resets a fault
    HALT = 0x0100


# The device control commands (CiA 402 table of controlword patterns)
SHUTDOWN = Control.ENABLE_VOLTAGE | Control.QUICK_STOP
SWITCH_ON = SHUTDOWN | Control.SWITCH_ON
ENABLE_OPERATION = SWITCH_ON | Control.ENABLE_OPERATION
DISABLE_VOLTAGE = Control(0)


class Status(IntFlag):
    """Statusword bits (0x6041)."""

    READY_TO_SWITCH_ON = 0x0001
    SWITCHED_ON = 0x0002
    OPERATION_ENABLED = 0x0004
    FAULT = 0x0008
    VOLTAGE_ENABLED = 0x0010
    QUICK_STOP = 0x0020  # low active: 0 while a quick stop is active
    SWITCH_ON_DISABLED = 0x0040
    WARNING = 0x0080
    REMOTE = 0x0200
    TARGET_REACHED = 0x0400
    INTERNAL_LIMIT = 0x0800
    SETPOINT_ACK = 0x1000  # profile position; in homing: homing attained
    FOLLOWING_ERROR = 0x2000  # profile position; in homing: homing error


HOMING_ATTAINED, HOMING_ERROR = Status.SETPOINT_ACK, Status.FOLLOWING_ERROR


class DriveState(IntEnum):
    """The CiA 402 power state machine's states."""

    NOT_READY_TO_SWITCH_ON = 0
    SWITCH_ON_DISABLED = 1
    READY_TO_SWITCH_ON = 2
    SWITCHED_ON = 3
    OPERATION_ENABLED = 4
    QUICK_STOP_ACTIVE = 5
    FAULT_REACTION_ACTIVE = 6
    FAULT = 7


# (mask, value) of the statusword for each state, as the profile defines them
STATE_BITS: dict[DriveState, tuple[int, int]] = {
    DriveState.NOT_READY_TO_SWITCH_ON: (0x4F, 0x00),
    DriveState.SWITCH_ON_DISABLED: (0x4F, 0x40),
    DriveState.READY_TO_SWITCH_ON: (0x6F, 0x21),
    DriveState.SWITCHED_ON: (0x6F, 0x23),
    DriveState.OPERATION_ENABLED: (0x6F, 0x27),
    DriveState.QUICK_STOP_ACTIVE: (0x6F, 0x07),
    DriveState.FAULT_REACTION_ACTIVE: (0x4F, 0x0F),
    DriveState.FAULT: (0x4F, 0x08),
}


def drive_state(statusword: int) -> DriveState:
    """The state a statusword reports."""
    for state, (mask, value) in STATE_BITS.items():
        if statusword & mask == value:
            return state
    raise ValueError(f"statusword 0x{statusword:04X} matches no CiA 402 state")


class OperationMode(IntEnum):
    """Modes of operation (0x6060) the drive offers."""

    PROFILE_POSITION = 1
    HOMING = 6


HOME_ON_NEGATIVE_LIMIT = 17  # homing method: to the closed end's limit switch, which is the home


class ErrorCode(IntEnum):
    """Error codes (0x603F) the drive reports in Fault (CiA 402's ranges)."""

    NONE = 0x0000
    OVERCURRENT = 0x2310  # the motor drew more than its limit: a jammed finger carriage
    DC_LINK_UNDERVOLTAGE = 0x3220
    MOTOR_OVERTEMPERATURE = 0x4310
    FOLLOWING_ERROR = 0x8611  # the carriage lagged its profile by more than the window
    SOFTWARE_LIMIT = 0xFF01  # a target outside the axis' travel (vendor range)


ERROR_TEXT = {
    ErrorCode.NONE: "no error",
    ErrorCode.OVERCURRENT: "overcurrent (the finger carriage jammed?)",
    ErrorCode.DC_LINK_UNDERVOLTAGE: "DC link undervoltage (the drive's supply)",
    ErrorCode.MOTOR_OVERTEMPERATURE: "motor overtemperature",
    ErrorCode.FOLLOWING_ERROR: "following error beyond the window (the carriage lagged its profile)",
    ErrorCode.SOFTWARE_LIMIT: "target beyond the axis' travel",
}


def error_text(code: int) -> str:
    try:
        return ERROR_TEXT[ErrorCode(code)]
    except ValueError:
        return f"error code 0x{code:04X}"


def split32(value: int) -> list[int]:
    """A signed 32-bit value as two registers, high word first."""
    value &= 0xFFFFFFFF
    return [value >> 16, value & 0xFFFF]


def join32(high: int, low: int) -> int:
    value = (high << 16) | low
    return value - (1 << 32) if value & 0x80000000 else value
