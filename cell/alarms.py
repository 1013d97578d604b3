"""The cell's alarms: the conditions the cell itself raises, and the alarm table.

The PackML unit owns the alarm shown to the PLC, so the table that gives every error its code lives
here, beside the errors of the cell's own: vision's (vision/errors.py) and the drivers'
(drivers/errors.py) carry no code. docs/plc-interface.md lists the same table for the PLC programmer.
"""

from __future__ import annotations

from drivers.errors import (
    CommandRefused,
    DeviceConnectionError,
    DeviceError,
    DeviceTimeout,
    EmergencyStop,
    GripError,
    MotionInterrupted,
    PlcHeartbeatLost,
    ProtectiveStop,
    SafetyFault,
)
from drivers.pitch_axis import AxisFault
from vision.errors import (
    CalibrationError,
    ConfigError,
    MarkerUnreadable,
    OpticsError,
    PinNotFound,
    RecipeError,
    VisionError,
)

NO_ALARM = 0


class CellError(Exception):
    """Base of the conditions the cell itself raises (the line, the journal); also what an unexpected
    failure is wrapped in, so that it too shows an alarm."""


class LineNotReady(CellError):
    """The line is not ready for the cell (upstream or downstream): the cell suspends until it is."""


class ConveyorNotReady(LineNotReady):
    """The conveyor did not become ready to take a wicket in time."""


class PalletGone(LineNotReady):
    """The pallet is not in place (being exchanged, or taken away)."""


class PalletPulled(CellError):
    """The pallet went while the tool was in the pallet zone: the line broke its interlock (a pallet is
    exchanged only while zone bit 0 says the tool is clear). The arm is stopped and the cell holds: a
    person looks at the tool and what is left of the pallet before Unhold."""


class WicketInGripper(GripError):
    """A wicket was in the gripper when the cell started (it stopped with one held): the cell holds
    until a person has looked; Unhold hangs it on the conveyor when the journal knows its grip."""


class JournalError(CellError):
    """The journal cannot be written (the disk is full, or the file is not writable): the cell holds,
    since it must not act on what it cannot record."""


class DiskFull(JournalError):
    """The disk is full and the journal runs on its reserve: `written` says whether this record made it
    to disk (records of work done do; new work is refused until space is freed)."""

    def __init__(self, message: str, written: bool) -> None:
        self.written = written
        super().__init__(message)


class WicketsLeft(CellError):
    """The pallet ended with wickets on it the cell could not take: not a fault (the cell is Complete), an
    operator's task, shown as an alarm until the next Reset; `wicket-cell journal left` lists them."""


class PalletRejected(CellError):
    """The pallet holds no wicket of the type the line asks for (`recipe_request`): none is fed, the
    pallet ends rejected (pallet_status 3), shown as an alarm until the next Reset."""


ALARM_CODES: dict[type[Exception], int] = {
    CellError: 1,
    ConfigError: 10,
    RecipeError: 11,
    CalibrationError: 20,
    VisionError: 30,
    PinNotFound: 31,
    MarkerUnreadable: 32,
    DeviceError: 40,
    DeviceConnectionError: 41,
    DeviceTimeout: 42,
    CommandRefused: 43,
    MotionInterrupted: 44,
    ProtectiveStop: 45,
    EmergencyStop: 46,
    SafetyFault: 47,
    PlcHeartbeatLost: 48,
    AxisFault: 49,
    GripError: 50,
    WicketInGripper: 51,
    LineNotReady: 60,
    ConveyorNotReady: 61,
    PalletGone: 62,
    PalletPulled: 63,
    JournalError: 70,
    WicketsLeft: 80,
    PalletRejected: 81,
}

# What a person does about each alarm (the operator's page shows it beside the alarm's own text). The
# commands named are the line's, given on the PLC's panel: the cell takes none of its own.
ALARM_ACTIONS: dict[int, str] = {
    1: "read the alarm text and the daemon's log; Unhold, or Clear and Reset",
    10: "mend the file the text names, then restart the daemon",
    11: "mend the recipe file the text names, then restart the daemon",
    20: "check the camera and the hand-eye calibration in Maintenance (docs/calibration.md), then Reset",
    30: "look at the capture that failed; Unhold",
    31: "look at the wicket: a pin bent, hidden or missing; set it right or take it off, then Unhold",
    32: "look at the wicket's marker: dirty, torn or of a type the cell does not have; then Unhold",
    40: "look at the device the text names; Unhold, or Clear and Reset",
    41: "check the device's cable and power; the cell reconnects; Unhold, or Clear and Reset",
    42: "check the device the text names (the camera's light and cable, the arm); Unhold",
    43: "the arm refused a move: check cell.yaml's geometry and the pallet's place; Unhold",
    44: "a move ended short: look at the arm and its controller's log; Unhold",
    45: "find what the arm touched and clear it; Unhold (the arm is unlocked by the cell)",
    46: "release the e-stop once the cell is safe; then Clear, Reset, Start",
    47: "read the arm's safety log on its teach pendant and mend the fault; Clear, Reset",
    48: "check the PLC and its network; Clear, Reset, Start",
    49: "read the drive's error in the text (docs/pitch-axis.md); Reset acknowledges it",
    50: "look into the gripper: take out what is half held with the manual valve; Unhold",
    51: "look at the wicket in the gripper; Unhold hangs it on the conveyor",
    60: "the line is not ready: the cell goes on by itself once it is",
    61: "start the conveyor (or set its holders): the cell goes on by itself once it is ready",
    62: "bring a pallet in place: the cell goes on by itself",
    63: "look at the tool and what is left of the pallet, then Unhold",
    70: "free space in the state folder (the failed captures, old journals), then Unhold",
    80: "take the highlighted wickets off the pallet (their close-ups are below), then Reset",
    81: "send the pallet back, or ask for the type it holds; then Reset",
}

EXPECTED_ERRORS: tuple[type[Exception], ...] = (*ALARM_CODES, OpticsError)
"""Every error the project raises on purpose: its message is meant for a person, without a traceback."""


def alarm_name(code: int) -> str:
    """The alarm table's name for a code (as docs/plc-interface.md lists it)."""
    return next((cls.__name__ for cls, c in ALARM_CODES.items() if c == code), f"unknown alarm {code}")


def alarm_code(error: BaseException | type[BaseException]) -> int:
    """The code of the most specific class in the table that the error is an instance of."""
    kind = error if isinstance(error, type) else type(error)
    for cls in kind.__mro__:
        if cls in ALARM_CODES:
            return ALARM_CODES[cls]
    return ALARM_CODES[CellError]
