"""What a Universal Robots e-Series controller says and is told, defined once: modes, bits, script commands.

The values are the controller's (RTDE's robot_mode, safety_mode, runtime_state, safety_status_bits)
and ur-rtde's control script's command ids. The driver (drivers/ur.py) reads them; the controller
simulator (simulators/ur/) speaks them, so the two cannot drift apart.
"""

from __future__ import annotations

from enum import IntEnum


class SafetyMode(IntEnum):
    NORMAL = 1
    REDUCED = 2
    PROTECTIVE_STOP = 3
    RECOVERY = 4
    SAFEGUARD_STOP = 5
    SYSTEM_EMERGENCY_STOP = 6
    ROBOT_EMERGENCY_STOP = 7
    VIOLATION = 8
    FAULT = 9


class RobotMode(IntEnum):
    NO_CONTROLLER = -1
    DISCONNECTED = 0
    CONFIRM_SAFETY = 1
    BOOTING = 2
    POWER_OFF = 3
    POWER_ON = 4
    IDLE = 5
    BACKDRIVE = 6
    RUNNING = 7
    UPDATING_FIRMWARE = 8


class RuntimeState(IntEnum):
    """The program's state (RTDE runtime_state)."""

    STOPPING = 0
    STOPPED = 1
    PLAYING = 2
    PAUSING = 3
    PAUSED = 4
    RESUMING = 5


EMERGENCY_STOPS = frozenset({SafetyMode.SYSTEM_EMERGENCY_STOP, SafetyMode.ROBOT_EMERGENCY_STOP})
SAFETY_FAULTS = frozenset({SafetyMode.VIOLATION, SafetyMode.FAULT})
SAFE_TO_RUN = frozenset({SafetyMode.NORMAL, SafetyMode.REDUCED})

SAFETY_STATUS_BIT = {  # the bit of safety_status_bits set in each mode
    SafetyMode.NORMAL: 0,
    SafetyMode.REDUCED: 1,
    SafetyMode.PROTECTIVE_STOP: 2,
    SafetyMode.RECOVERY: 3,
    SafetyMode.SAFEGUARD_STOP: 4,
    SafetyMode.SYSTEM_EMERGENCY_STOP: 5,
    SafetyMode.ROBOT_EMERGENCY_STOP: 6,
    SafetyMode.VIOLATION: 8,
    SafetyMode.FAULT: 9,
}
EMERGENCY_STOPPED_BIT = 7  # safety_status_bits: set in either emergency stop
ROBOT_STATUS_POWER_ON_BIT = 0  # robot_status_bits
ROBOT_STATUS_PROGRAM_RUNNING_BIT = 1

TOOL_SHIFT = 16  # the tool's digital inputs and outputs are bits 16 and 17 of the digital bit words


def safety_name(mode: int) -> str:
    return SafetyMode(mode).name if mode in SafetyMode._value2member_map_ else f"UNKNOWN_{mode}"


def robot_mode_name(mode: int) -> str:
    return RobotMode(mode).name if mode in RobotMode._value2member_map_ else f"UNKNOWN_{mode}"


class ScriptCommand(IntEnum):
    """The command ids ur-rtde's control script reads from its first input int register."""

    NO_CMD = 0
    MOVEJ = 1
    MOVEJ_IK = 2
    MOVEL = 3
    MOVEL_FK = 4
    FORCE_MODE = 6
    SPEEDJ = 9
    SPEEDL = 10
    SERVOJ = 11
    SPEED_STOP = 15
    SET_PAYLOAD = 17
    SERVOL = 24
    TOOL_CONTACT = 25
    GET_STEPTIME = 26
    GET_ACTUAL_JOINT_POSITIONS_HISTORY = 27
    SET_TCP = 29
    GET_INVERSE_KINEMATICS_ARGS = 30
    PROTECTIVE_STOP = 31
    STOPL = 33
    STOPJ = 34
    SET_WATCHDOG = 35
    IS_POSE_WITHIN_SAFETY_LIMITS = 36
    IS_JOINTS_WITHIN_SAFETY_LIMITS = 37
    GET_JOINT_TORQUES = 38
    GET_TCP_OFFSET = 40
    GET_FORWARD_KINEMATICS_DEFAULT = 43
    GET_FORWARD_KINEMATICS_ARGS = 44
    GET_INVERSE_KINEMATICS_DEFAULT = 46
    IS_STEADY = 47
    GET_ACTUAL_TOOL_FLANGE_POSE = 58
    GET_INVERSE_KINEMATICS_HAS_SOLUTION_ARGS = 61
    DIRECT_TORQUE = 66
    GET_JACOBIAN = 70
    STOP_SCRIPT = 255


MOVE_COMMANDS: dict[int, str] = {
    ScriptCommand.MOVEJ: "moveJ",
    ScriptCommand.MOVEJ_IK: "moveJ_IK",
    ScriptCommand.MOVEL: "moveL",
    ScriptCommand.MOVEL_FK: "moveL_FK",
}
