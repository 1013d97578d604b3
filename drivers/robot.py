"""What the cell needs from a robot arm, whatever its make: the `Robot` Protocol and its values.

Poses are `T_base_tool` (4 x 4, mm); joints in radians. Every method raises a DeviceError kind
(drivers/errors.py) when the arm cannot do what was asked, never returns a silent failure.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

from drivers.errors import CommandRefused, EmergencyStop, ProtectiveStop, SafetyFault
from drivers.ur_interface import (
    EMERGENCY_STOPS,
    SAFE_TO_RUN,
    SAFETY_FAULTS,
    RobotMode,
    SafetyMode,
    robot_mode_name,
    safety_name,
)
from vision.geometry import Array


@dataclass(frozen=True)
class SafetyState:
    """The controller's safety and program state, as a person reads it off the pendant."""

    safety_mode: int
    robot_mode: int
    program_running: bool

    @property
    def safety(self) -> str:
        return safety_name(self.safety_mode)

    @property
    def robot(self) -> str:
        return robot_mode_name(self.robot_mode)

    @property
    def protective_stop(self) -> bool:
        return self.safety_mode == SafetyMode.PROTECTIVE_STOP

    @property
    def emergency_stop(self) -> bool:
        return self.safety_mode in EMERGENCY_STOPS

    @property
    def fault(self) -> bool:
        return self.safety_mode in SAFETY_FAULTS

    @property
    def ready(self) -> bool:
        """Safe, powered, brakes released and the control program running: it can take commands."""
        return self.safety_mode in SAFE_TO_RUN and self.robot_mode == RobotMode.RUNNING and self.program_running

    def __str__(self) -> str:
        program = "running" if self.program_running else "stopped"
        return f"safety {self.safety}, robot {self.robot}, program {program}"


def raise_for_safety(device: str, state: SafetyState, what: str) -> None:
    """The error a command meets in this state, if any: an arm stopped by its safety or not running."""
    if state.emergency_stop:
        raise EmergencyStop(device, f"{what}: emergency stop ({state})")
    if state.protective_stop:
        raise ProtectiveStop(device, f"{what}: protective stop ({state})")
    if state.fault:
        raise SafetyFault(device, f"{what}: safety {state.safety} ({state})")
    if state.robot_mode != RobotMode.RUNNING:
        raise CommandRefused(device, f"{what}: the arm is not running ({state})")


@dataclass(frozen=True)
class SteadyPose:
    """The pose read at the moment the arm was confirmed at rest: what a capture is taken with."""

    T_base_tool: Array
    joints: Array
    timestamp_s: float  # the controller's clock


class Robot(Protocol):
    device: str  # how errors name the arm

    def connect(self) -> None: ...

    def close(self) -> None: ...

    @property
    def connected(self) -> bool: ...

    def tcp_pose(self) -> Array: ...

    def joints(self) -> Array: ...

    def move_joints(self, joints: Sequence[float] | Array, speed_rad_s: float, acceleration_rad_s2: float) -> None: ...

    def move_linear(self, T_base_tool: Array, speed_mm_s: float, acceleration_mm_s2: float) -> None: ...

    def stop(self) -> None: ...

    def set_payload(self, mass_kg: float, cog_mm: Sequence[float] | Array) -> None: ...

    def inverse_kinematics(self, T_base_tool: Array, near: Sequence[float] | None = None) -> Array | None: ...

    def forward_kinematics(self, joints: Sequence[float]) -> Array: ...

    def wait_steady(self, timeout_s: float) -> SteadyPose: ...

    def set_digital_output(self, index: int, value: bool) -> None: ...

    def digital_output(self, index: int) -> bool: ...

    def set_tool_output(self, index: int, value: bool) -> None: ...

    def tool_inputs(self, fresh: bool = False) -> tuple[bool, bool]: ...

    def safety(self) -> SafetyState: ...

    def recover(self) -> None: ...
