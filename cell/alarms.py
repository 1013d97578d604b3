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
