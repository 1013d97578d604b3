"""What the cell needs from a robot arm, whatever its make: the `Robot` Protocol and its values.

Poses are `T_base_tool` (4 x 4, mm); joints in radians. Every method raises a DeviceError kind
(vision.errors) when the arm cannot do what was asked, never returns a silent failure.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

from vision.geometry import Array

SAFETY_MODES = {1: "NORMAL", 2: "REDUCED", 3: "PROTECTIVE_STOP", 4: "RECOVERY", 5: "SAFEGUARD_STOP",
                6: "SYSTEM_EMERGENCY_STOP", 7: "ROBOT_EMERGENCY_STOP", 8: "VIOLATION", 9: "FAULT"}
ROBOT_MODES = {-1: "NO_CONTROLLER", 0: "DISCONNECTED", 1: "CONFIRM_SAFETY", 2: "BOOTING", 3: "POWER_OFF",
               4: "POWER_ON", 5: "IDLE", 6: "BACKDRIVE", 7: "RUNNING", 8: "UPDATING_FIRMWARE"}


@dataclass(frozen=True)
class SafetyState:
    """The controller's safety and program state, as a person reads it off the pendant."""

    safety_mode: int
    robot_mode: int
    program_running: bool

    @property
    def safety(self) -> str:
        return SAFETY_MODES.get(self.safety_mode, f"UNKNOWN_{self.safety_mode}")

    @property
    def robot(self) -> str:
        return ROBOT_MODES.get(self.robot_mode, f"UNKNOWN_{self.robot_mode}")

    @property
    def protective_stop(self) -> bool:
        return self.safety_mode == 3

    @property
    def emergency_stop(self) -> bool:
        return self.safety_mode in (6, 7)

    @property
    def fault(self) -> bool:
        return self.safety_mode in (8, 9)

    @property
    def ready(self) -> bool:
        """Safe, powered, brakes released and the control program running: it can take commands."""
        return self.safety_mode in (1, 2) and self.robot_mode == 7 and self.program_running

    def __str__(self) -> str:
        program = "running" if self.program_running else "stopped"
        return f"safety {self.safety}, robot {self.robot}, program {program}"


@dataclass(frozen=True)
class SteadyPose:
    """The pose read at the moment the arm was confirmed at rest: what a capture is taken with."""

    T_base_tool: Array
    joints: Array
    timestamp_s: float  # the controller's clock


class Robot(Protocol):
    def connect(self) -> None: ...

    def close(self) -> None: ...

    @property
    def connected(self) -> bool: ...

    def tcp_pose(self) -> Array: ...

    def joints(self) -> Array: ...

    def move_joints(self, joints: Sequence[float], speed_rad_s: float, acceleration_rad_s2: float) -> None: ...

    def move_linear(self, T_base_tool: Array, speed_mm_s: float, acceleration_mm_s2: float) -> None: ...

    def stop(self) -> None: ...

    def set_tcp(self, T_flange_tcp: Array) -> None: ...

    def set_payload(self, mass_kg: float, cog_mm: Sequence[float]) -> None: ...

    def inverse_kinematics(self, T_base_tool: Array, near: Sequence[float] | None = None) -> Array | None: ...

    def forward_kinematics(self, joints: Sequence[float]) -> Array: ...

    def reachable(self, T_base_tool: Array) -> bool: ...

    def wait_steady(self, timeout_s: float) -> SteadyPose: ...

    def set_digital_output(self, index: int, value: bool) -> None: ...

    def digital_output(self, index: int) -> bool: ...

    def set_tool_output(self, index: int, value: bool) -> None: ...

    def tool_inputs(self, fresh: bool = False) -> tuple[bool, bool]: ...

    def safety(self) -> SafetyState: ...

    def recover(self) -> None: ...
