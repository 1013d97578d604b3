"""The contract between the cell and its PLC: PackML codes and the Modbus register image.

A PLC programmer implements this (docs/plc-interface.md); the cell's PLC driver and the PLC
simulator both read it from here, so the two sides cannot drift apart. Addresses are offsets from
the configured base address of the holding registers (device id 1).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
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
class Word:
    """What a PLC programmer needs of one register besides its address: the register map
    (docs/plc-registers.csv) is built from these, so it says what the code does."""

    meaning: str
    data_type: str = "UINT16"
    units: str = "—"
    value_range: str = ""  # "": the span of its codes, or all 16 bits wrapping (a counter)
    packtags: str = "—"  # the ISA-TR88.00.02 PackTags name that fits the word, "—" where it is this cell's own
    codes: type[IntEnum] | None = None  # the word carries one of these codes
    bits: tuple[tuple[int, str], ...] = ()  # a bit field: (mask, what the bit says while set); other bits are 0


WORD = "word"  # the key of a field's Word in its metadata


def register(spec: Word) -> int:
    """A register of a word block: 0 until written, with its Word in the field's metadata."""
    return field(default=0, metadata={WORD: spec})


@dataclass(frozen=True)
class PlcWords:
    """Holding registers 0-8, written by the PLC."""

    plc_heartbeat: int = register(
        Word(
            "the PLC's heartbeat: incremented at least once a second; unchanged for devices.plc.heartbeat_timeout_s "
            "(default 3 s), the cell takes the PLC as lost and aborts (alarm 48)",
            units="count",
        )
    )
    command: int = register(
        Word(
            "the PackML command the line gives; written together with command_seq in one request",
            codes=Command,
            packtags="Command.CntrlCmd",
        )
    )
    command_seq: int = register(
        Word(
            "incremented with every new command (a counter where PackTags has a BOOL: each new value is one "
            "request); the cell answers it in command_ack_seq",
            units="count",
            packtags="Command.CmdChangeRequest",
        )
    )
    mode_request: int = register(
        Word(
            "the unit mode the line asks for: taken on a change, in Stopped, Idle, Aborted or Complete only "
            "(a cell process starts in Production)",
            codes=Mode,
            packtags="Command.UnitMode",
        )
    )
    pallet_present: int = register(
        Word("1 while a pallet is in place and the cell may enter the pallet zone", value_range="0, 1")
    )
    pallet_seq: int = register(Word("incremented when a new pallet is in place", units="count"))
    conveyor_ready: int = register(
        Word("1 while a wicket may be placed on the conveyor (the holders in front of the cell)", value_range="0, 1")
    )
    recipe_request: int = register(
        Word(
            "the wicket type the line asks for: 0 any (identified by its marker), else a recipe number; read at each "
            "pass of overview shots",
            units="recipe number",
            value_range="0-65535",
            packtags="Command.Product[0].ProductID",
        )
    )
    holder_spacing_ds: int = register(
        Word(
            "how far apart the conveyor's holders are set; 0 while not set",
            units="0.1 mm",
            value_range="0-65535 (0-6553.5 mm)",
        )
    )


@dataclass(frozen=True)
class CellWords:
    """Holding registers 100-113, written by the cell."""

    cell_heartbeat: int = register(
        Word("the cell's heartbeat: incremented every poll cycle (devices.plc.poll_hz, 10 Hz or faster)", units="count")
    )
    state: int = register(Word("the PackML state of the cell", codes=State, packtags="Status.StateCurrent"))
    command_ack_seq: int = register(Word("command_seq once the command was taken or refused", units="count"))
    command_result: int = register(
        Word("the answer to the command acknowledged in command_ack_seq", codes=CommandResult)
    )
    mode: int = register(Word("the cell's current unit mode", codes=Mode, packtags="Status.UnitModeCurrent"))
    alarm: int = register(
        Word(
            "the code of the error that held, suspended or aborted the cell, or of an advice (80, 81); 0 none",
            units="alarm code",
            value_range="0-65535 (alarm table)",
            packtags="Admin.Alarm[0].ID",
        )
    )
    wickets_placed: int = register(
        Word(
            "wickets placed on the conveyor from the current pallet; 0 at Reset and at a new pallet",
            units="count",
            packtags="Admin.ProdProcessedCount[0].Count",
        )
    )
    placed_seq: int = register(
        Word("incremented after each wicket is released on the conveyor and the robot has left it", units="count")
    )
    pallet_status: int = register(Word("how the cell stands with the pallet", codes=PalletStatus))
    last_cycle_ds: int = register(
        Word(
            "the last delivered wicket's cycle, from the start of its pick until the robot left the conveyor",
            units="0.1 s",
        )
    )
    captures_last: int = register(
        Word("captures taken in the last delivered wicket's cycle", units="count", value_range="0-65535")
    )
    zones: int = register(
        Word(
            "the interlock zones the robot is clear of",
            data_type="WORD (bit field)",
            value_range="0-3",
            bits=(
                (ZONE_PALLET_CLEAR, "the robot is clear of the pallet zone"),
                (ZONE_CONVEYOR_CLEAR, "the robot is clear of the conveyor"),
            ),
        )
    )
    placing_recipe: int = register(
        Word(
            "the recipe number of the wicket the cell brings next: the line sets its holders for it",
            units="recipe number",
            value_range="0-65535",
            packtags="Status.Product[0].ProductID",
        )
    )
    wickets_left: int = register(
        Word(
            "on the pallet the cell ended, the wickets it could not take; 0 from Reset on, while it works one",
            units="count",
            value_range="0-65535",
            packtags="Admin.ProdDefectiveCount[0].Count",
        )
    )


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


@dataclass(frozen=True)
class Block:
    """A word block as the cell's driver (drivers/plc.py) reaches it: where, who writes it, by which requests."""

    name: str
    words: type[PlcWords] | type[CellWords]
    area: int
    direction: str
    function_codes: str


BLOCKS = (
    Block("PLC", PlcWords, PLC_AREA, "PLC->cell", "FC3"),  # read, all in one request, every poll cycle
    # written, all in one request, every poll cycle; read once when a cell process first connects (its counters)
    Block("cell", CellWords, CELL_AREA, "cell->PLC", "FC16; FC3 at start-up"),
)


def address(name: str) -> int:
    """The offset of a register by its name in the image."""
    for block in BLOCKS:
        names = [f.name for f in fields(block.words)]
        if name in names:
            return block.area + names.index(name)
    raise KeyError(f"no register {name!r} in the PLC interface")


def advanced(new: int, old: int) -> int:
    """How far a 16-bit counter moved from `old` to `new`, across the wrap at 65536 (0 if not at all)."""
    return (new - old) % COUNTER_MODULUS
