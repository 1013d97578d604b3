"""The one error hierarchy of the project.

It lives in `vision` because every other package may import `vision` but `vision` imports none of
them. Each error that can reach the PLC carries an alarm code.
"""

from __future__ import annotations


class CellError(Exception):
    """Base of every error the cell raises on purpose; `alarm` is the code shown to the PLC."""

    alarm: int = 1


class ConfigError(CellError):
    """A configuration file is missing, unreadable or invalid.

    The message names the file, the key and what was expected.
    """

    alarm = 10

    def __init__(self, path: str, key: str, expected: str) -> None:
        self.path = path
        self.key = key
        self.expected = expected
        where = f"{path}: {key}" if key else path
        super().__init__(f"{where}: {expected}")


class RecipeError(ConfigError):
    """A recipe file is invalid or clashes with another recipe."""

    alarm = 11


class CalibrationError(CellError):
    """The reference marker is not where cell.yaml puts it: the camera or the hand-eye transform is off."""

    alarm = 20


class OpticsError(CellError):
    """An optics plan asked of values no lens has (a focal length of zero, an object inside the focal
    length, ...): the message names the option. Never reaches the PLC: it is a planning tool's."""


class VisionError(CellError):
    """An image cannot be analysed (empty, wrong size, nothing found where something must be)."""

    alarm = 30


class PinNotFound(VisionError):
    """A wicket's pin was not found, after the re-shoots its policy allows."""

    alarm = 31


class MarkerUnreadable(VisionError):
    """A marker was seen that names no known recipe (damaged, or a type this cell has no recipe for)."""

    alarm = 32


class DeviceError(CellError):
    """A device (robot, gripper, PLC, camera) failed, refused a command or cannot be reached."""

    alarm = 40

    def __init__(self, device: str, message: str) -> None:
        self.device = device
        super().__init__(f"{device}: {message}")


class DeviceConnectionError(DeviceError):
    """The connection to a device is lost or cannot be made."""

    alarm = 41


class DeviceTimeout(DeviceError):
    """A device did not answer, or did not finish, within its time."""

    alarm = 42


class CommandRefused(DeviceError):
    """A device answered no: a target out of reach or limits, a program it would not run."""

    alarm = 43


class MotionInterrupted(DeviceError):
    """A move ended before its target, stopped on request or by the controller's program ending; or the
    program had already stopped under the cell (its RTDE watchdog) when a command came."""

    alarm = 44


class ProtectiveStop(DeviceError):
    """The robot is in a protective stop; it is unlocked only when the cell is told to recover."""

    alarm = 45


class EmergencyStop(DeviceError):
    """An emergency stop is pressed or not yet reset; a person must release it."""

    alarm = 46


class SafetyFault(DeviceError):
    """The robot's safety system reports a violation or fault; recovery restarts the safety system."""

    alarm = 47


class PlcHeartbeatLost(DeviceError):
    """The PLC's heartbeat has not changed for its timeout: the line cannot be trusted to interlock."""

    alarm = 48


class GripError(DeviceError):
    """The gripper did not close on both pins, or did not let go of them, in time."""

    alarm = 50


class LineNotReady(CellError):
    """The line is not ready for the cell (upstream or downstream): the cell suspends until it is."""

    alarm = 60


class ConveyorNotReady(LineNotReady):
    """The conveyor did not become ready to take a wicket in time."""

    alarm = 61


class PalletGone(LineNotReady):
    """The pallet is not in place (being exchanged, or taken away)."""

    alarm = 62


class WicketInGripper(GripError):
    """A wicket was in the gripper when the cell started (it stopped with one held): the cell holds
    until a person has looked; Unhold hangs it on the conveyor when the journal knows its grip."""

    alarm = 51


class JournalError(CellError):
    """The journal cannot be written (the disk is full, or the file is not writable): the cell holds,
    since it must not act on what it cannot record."""

    alarm = 70


class DiskFull(JournalError):
    """The disk is full and the journal runs on its reserve: `written` says whether this record made it
    to disk (records of work done do; new work is refused until space is freed)."""

    def __init__(self, message: str, written: bool) -> None:
        self.written = written
        super().__init__(message)
