"""The contract between the cell and its PLC: PackML codes and the Modbus register image.

A PLC programmer implements this (docs/plc-interface.md); the cell's PLC driver and the PLC
simulator both read it from here, so the two sides cannot drift apart. Addresses are offsets from
the configured base address of the holding registers (device id 1).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from enum import IntEnum


class State(IntEnum):
    UNDEFINED = 0
    CLEARING = 1
    STOPPED = 2
    STARTING = 3
    IDLE = 4
    SUSPENDED = 5
    EXECUTE = 6
    STOPPING = 7
    ABORTING = 8
    ABORTED = 9
    HOLDING = 10
    HELD = 11
    UNHOLDING = 12
    SUSPENDING = 13
    UNSUSPENDING = 14
    RESETTING = 15
    COMPLETING = 16
    COMPLETE = 17


class Command(IntEnum):
    NONE = 0
    RESET = 1
    START = 2
    STOP = 3
    HOLD = 4
    UNHOLD = 5
    SUSPEND = 6
    UNSUSPEND = 7
    ABORT = 8
    CLEAR = 9


class Mode(IntEnum):
    PRODUCTION = 1
    MAINTENANCE = 2
    MANUAL = 3


class CommandResult(IntEnum):
    ACCEPTED = 0
    REFUSED = 1  # not allowed in the current state
    UNKNOWN = 2  # no such command code


class PalletStatus(IntEnum):
    NONE = 0
    WORKING = 1
    COMPLETE_EMPTY = 2  # the cell ended the pallet with no wicket left on it
    REJECTED = 3
    COMPLETE_WICKETS_LEFT = 4  # ended with wickets on it it could not take: `wickets_left` says how many


ZONE_PALLET_CLEAR = 1  # bit 0 of `zones`: the robot is clear of the pallet zone
ZONE_CONVEYOR_CLEAR = 2  # bit 1: the robot is clear of the conveyor
COUNTER_MODULUS = 65536  # the 16-bit words wrap: counters and the cycle time in deciseconds
PLC_AREA = 0  # offset of the PLC's words
CELL_AREA = 100  # offset of the cell's words


@dataclass(frozen=True)
class PlcWords:
    """Holding registers 0-8, written by the PLC."""

    plc_heartbeat: int = 0
    command: int = 0
    command_seq: int = 0
    mode_request: int = 0
    pallet_present: int = 0
    pallet_seq: int = 0
    conveyor_ready: int = 0
    recipe_request: int = 0
    holder_spacing_ds: int = 0  # the conveyor's holders are set this far apart (0.1 mm); 0 while not set


@dataclass(frozen=True)
class CellWords:
    """Holding registers 100-113, written by the cell."""

    cell_heartbeat: int = 0
    state: int = 0
    command_ack_seq: int = 0
    command_result: int = 0
    mode: int = 0
    alarm: int = 0
    wickets_placed: int = 0
    placed_seq: int = 0
    pallet_status: int = 0
    last_cycle_ds: int = 0
    captures_last: int = 0
    zones: int = 0
    placing_recipe: int = 0  # the recipe number of the wicket the cell brings next: the line sets its holders
    wickets_left: int = 0  # on the pallet the cell ended, wickets it could not take (0 while it works one)


def holder_spacing_ds(spacing_mm: float) -> int:
    """A holder spacing as the PLC word carries it, in tenths of a millimetre."""
    return int(round(spacing_mm * 10))


PLC_WORDS = len(fields(PlcWords))
CELL_WORDS = len(fields(CellWords))


def words(block: PlcWords | CellWords) -> list[int]:
    """The registers of a block in address order, each in 0-65535."""
    return [int(getattr(block, f.name)) % COUNTER_MODULUS for f in fields(block)]


def plc_words(registers: list[int]) -> PlcWords:
    return PlcWords(*registers[:PLC_WORDS])


def cell_words(registers: list[int]) -> CellWords:
    return CellWords(*registers[:CELL_WORDS])


def address(name: str) -> int:
    """The offset of a register by its name in the image."""
    for area, block in ((PLC_AREA, PlcWords), (CELL_AREA, CellWords)):
        names = [f.name for f in fields(block)]
        if name in names:
            return area + names.index(name)
    raise KeyError(f"no register {name!r} in the PLC interface")


def advanced(new: int, old: int) -> int:
    """How far a 16-bit counter moved from `old` to `new`, across the wrap at 65536 (0 if not at all)."""
    return (new - old) % COUNTER_MODULUS
