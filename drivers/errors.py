"""What a device driver raises when a device fails, refuses or cannot be reached.

Shared by every driver; the cell's alarm table (cell/alarms.py) gives each its alarm code.
"""

from __future__ import annotations


class DeviceError(Exception):
    """A device (robot, gripper, PLC, camera) failed, refused a command or cannot be reached."""

    def __init__(self, device: str, message: str) -> None:
        self.device = device
        super().__init__(f"{device}: {message}")


class DeviceConnectionError(DeviceError):
    """The connection to a device is lost or cannot be made."""


class DeviceTimeout(DeviceError):
    """A device did not answer, or did not finish, within its time."""


class CommandRefused(DeviceError):
    """A device answered no: a target out of reach or limits, a program it would not run."""


class MotionInterrupted(DeviceError):
    """A move ended before its target, stopped on request or by the controller's program ending; or the
    program had already stopped under the cell (its RTDE watchdog) when a command came."""


class ProtectiveStop(DeviceError):
    """The robot is in a protective stop; it is unlocked only when the cell is told to recover."""


class EmergencyStop(DeviceError):
    """An emergency stop is pressed or not yet reset; a person must release it."""


class SafetyFault(DeviceError):
    """The robot's safety system reports a violation or fault; recovery restarts the safety system."""


class PlcHeartbeatLost(DeviceError):
    """The PLC's heartbeat has not changed for its timeout: the line cannot be trusted to interlock."""


class GripError(DeviceError):
    """The gripper did not close on both pins, or did not let go of them, in time."""
