"""The emulated PLC program: the line around the cell, acting on the register image.

It beats its heartbeat, writes operator commands (command and command_seq together), brings and
takes pallets, indexes the conveyor after each placed wicket, watches the cell's heartbeat, and
enforces the interlocks: a pallet is exchanged only while the robot is clear of the pallet zone,
the conveyor indexes only while it is clear of the conveyor. What it cannot do yet waits, with
an alarm of its own, as a PLC does.
"""

from __future__ import annotations

import bisect
import threading
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

from drivers.plc_interface import (
    CELL_AREA,
    CELL_WORDS,
    COUNTER_MODULUS,
    PLC_AREA,
    PLC_WORDS,
    ZONE_CONVEYOR_CLEAR,
    ZONE_PALLET_CLEAR,
    Command,
    Mode,
    address,
    advanced,
    cell_words,
    holder_spacing_ds,
    plc_words,
)
from simulators.events import EventLog
from vision.recipes import Recipe

IMAGE_SIZE = CELL_AREA + CELL_WORDS
STEP_S = 0.02


@dataclass(frozen=True)
class LineSettings:
    """How the simulated line behaves; seconds of wall-clock time."""

    heartbeat_period_s: float = 0.5
    cell_watchdog_s: float = 3.0  # the cell's heartbeat unchanged this long is an alarm
    index_time_s: float = 2.0  # the conveyor is not ready again for this long after a placed wicket
    exchange_time_s: float = 3.0  # a pallet exchange, from the old one leaving to the new one in place
    changeover_s: float = 1.0  # the holders' servo moving them to another recipe's spacing


@dataclass
class Step:
    """One scenario step: at `at_s` after start, a command, a pallet movement, a mode or a recipe."""

    at_s: float
    action: str  # command | pallet | mode | recipe
    value: Any
    done: bool = False


def parse_scenario(entries: list[dict[str, Any]], source: str) -> list[Step]:
    """Scenario entries like {"at_s": 1, "command": "Reset"}; errors name the source and the entry."""
    steps = []
    for i, entry in enumerate(entries):
        actions = [k for k in ("command", "pallet", "mode", "recipe") if k in entry]
        if "at_s" not in entry or len(actions) != 1:
            raise ValueError(f"{source}: step {i}: expected at_s and one of command, pallet, mode, recipe")
        steps.append(Step(float(entry["at_s"]), actions[0], entry[actions[0]]))
    return sorted(steps, key=lambda s: s.at_s)


@dataclass
class _Pending:
    kind: str  # "arrive" | "leave" | "index"
    since: float
    started: float | None = None  # when the interlock let it start


class Refusal(Enum):
    """What a PLC answers a request it will not serve (Modbus exception responses)."""

    ILLEGAL_ADDRESS = 2  # a write to the PLC's own words
    DEVICE_FAILURE = 4  # an injected fault


@dataclass
class Faults:
    silent: bool = False  # no answers at all
    late_s: float = 0.0  # each answer this late
    exceptions: int = 0  # this many requests answered with a device-failure exception
    frozen_heartbeat: bool = False
    wrong_transaction_ids: int = 0  # this many answers carry another request's transaction id
    conveyor_stopped: bool = False  # the conveyor is stopped downstream: not ready, and no index completes


def holder_spacings(types: Sequence[Recipe] = ()) -> dict[int, float]:
    """The line's holder setting per recipe number, as a plant's PLC recipe table holds it: the pin spacing
    of each shipped recipe and of the twin's wicket `types` (a plant adds a new type to the line's table
    as the cell's recipe is taught)."""
    from vision.config import SHIPPED_RECIPES, load_recipes

    every = [*load_recipes(SHIPPED_RECIPES).recipes, *types]
    return {r.number: r.pin_spacing_mm for r in every if r.number is not None}


ZONE_HISTORY = 4096  # zone-bit changes kept, with when each arrived, for the twin to judge the arm against


@dataclass
class PlcProgram:
    settings: LineSettings = field(default_factory=LineSettings)
    scenario: list[Step] = field(default_factory=list)
    holder_spacings: dict[int, float] = field(default_factory=holder_spacings)

    def __post_init__(self) -> None:
        self.lock = threading.Lock()
        self.image = [0] * IMAGE_SIZE
        self.faults = Faults()
        self.alarms: set[str] = set()
        self.events = EventLog(lambda: time.monotonic() - self._started)
        self.delivered = 0
        self._pending: list[_Pending] = []
        self._started = time.monotonic()
        self._last_beat = self._started
        self._cell_beat = (0, self._started)
        self.cell_beats = 0  # changes of the cell's heartbeat seen, and the longest wait between two of them
        self.cell_beat_gap_max_s = 0.0
        self._placed_seq = 0
        self._holders_for = 0  # the recipe the holders are set (or being set) for
        self.zone_history: deque[tuple[float, int]] = deque([(self._started, 0)], maxlen=ZONE_HISTORY)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="plc-program", daemon=True)
        self._set("mode_request", Mode.PRODUCTION)
        self._set("pallet_present", 1)
        self._set("pallet_seq", 1)
        self._set("conveyor_ready", 1)

    # ------------------------------------------------------------------ image
    def _get(self, name: str) -> int:
        return self.image[address(name)]

    def _set(self, name: str, value: int) -> None:
        self.image[address(name)] = int(value) % COUNTER_MODULUS

    def _bump(self, name: str) -> None:
        self._set(name, self._get(name) + 1)

    def written_by_cell(self, offset: int, values: list[int]) -> bool:
        """Apply a client's write; False (refused) when it touches words the PLC owns."""
        if offset < CELL_AREA or offset + len(values) > IMAGE_SIZE:
            return False
        with self.lock:
            self.image[offset : offset + len(values)] = values
            zones = self._get("zones")
            if zones != self.zone_history[-1][1]:
                self.zone_history.append((time.monotonic(), zones))
        return True

    def zones_at(self, wall: float) -> int:
        """The zone bits the cell had told the PLC at this wall-clock time (time.monotonic())."""
        with self.lock:
            k = bisect.bisect_right(self.zone_history, (wall, COUNTER_MODULUS))
            return self.zone_history[max(k - 1, 0)][1]

    def answer(self, offset: int, written: list[int] | None) -> Refusal | None:
        """One request of a client, whatever carries it (Modbus TCP, or a call in the same process): a write
        applied, or why the PLC refuses it. A refused request changes nothing."""
        if self.faults.exceptions > 0:
            self.faults.exceptions -= 1
            return Refusal.DEVICE_FAILURE
        if written is not None and not self.written_by_cell(offset, written):
            return Refusal.ILLEGAL_ADDRESS
        return None

    def snapshot(self) -> dict[str, Any]:
        with self.lock:
            plc = plc_words(self.image[PLC_AREA : PLC_AREA + PLC_WORDS])
            cell = cell_words(self.image[CELL_AREA : CELL_AREA + CELL_WORDS])
            return {
                "plc": plc.__dict__,
                "cell": cell.__dict__,
                "alarms": sorted(self.alarms),
                "delivered": self.delivered,
                "pending": [p.kind for p in self._pending],
                "events": self.events.recent(),
                "faults": self.faults.__dict__,
                "cell_heartbeat": {"beats": self.cell_beats, "gap_max_s": self.cell_beat_gap_max_s},
            }

    def log(self, event: str) -> None:
        self.events.add(event)

    def _alarm(self, name: str, active: bool) -> None:
        if active and name not in self.alarms:
            self.alarms.add(name)
            self.log(f"alarm: {name}")
        elif not active and name in self.alarms:
            self.alarms.discard(name)
            self.log(f"alarm cleared: {name}")

    def _set_holders(self) -> None:
        """The holders reach the setting of the recipe the cell brings; a recipe the table lacks leaves them
        unset (0), with an alarm, and the cell waits."""
        spacing = self.holder_spacings.get(self._holders_for)
        self._alarm(f"no holder setting for recipe {self._holders_for}", spacing is None)
        self._set("holder_spacing_ds", 0 if spacing is None else holder_spacing_ds(spacing))
        if spacing is not None:
            self.log(f"holders set for recipe {self._holders_for}: {spacing:g} mm apart")

    # ------------------------------------------------------------------ operator
    def command(self, name: str) -> int:
        """An operator command: command and command_seq written together, as one request would."""
        code = Command[name.upper()] if isinstance(name, str) and not name.isdigit() else int(name)
        with self.lock:
            self._set("command", code)
            self._bump("command_seq")
            self.log(f"command {code} seq {self._get('command_seq')}")
            return self._get("command_seq")

    def mode(self, name: str) -> None:
        with self.lock:
            self._set("mode_request", Mode[name.upper()])

    def recipe(self, number: int) -> None:
        with self.lock:
            self._set("recipe_request", int(number))

    def pallet(self, action: str) -> None:
        """`arrive` (exchange for a new pallet) or `leave` (take the pallet away), each once the robot is clear
        of the pallet zone; `pull`: the pallet gone at once, whatever the zone bits say (a forklift driver
        who pulls it out under the robot, a line program that ignores its interlock)."""
        if action not in ("arrive", "leave", "pull"):
            raise ValueError(f"pallet action {action!r}: expected arrive, leave or pull")
        with self.lock:
            if action == "pull":
                self._set("pallet_present", 0)
                self.log(f"pallet pulled out, zone bits {self._get('zones')}")
            else:
                self._pending.append(_Pending(action, time.monotonic()))

    def preset(self, name: str, value: int) -> None:
        """Set a PLC word directly (counters near their wrap, for tests)."""
        if address(name) >= CELL_AREA:
            raise KeyError(f"{name} is written by the cell, not the PLC")
        with self.lock:
            self._set(name, value)

    # ------------------------------------------------------------------ cycle
    def start(self) -> None:
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)

    def _run(self) -> None:
        while not self._stop.wait(STEP_S):
            with self.lock:
                due = self.step(time.monotonic())
            for step in due:  # the operator's actions take the lock themselves
                getattr(self, step.action)(step.value)

    def step(self, now: float) -> list[Step]:
        """One PLC scan; the scenario steps now due."""
        if now - self._last_beat >= self.settings.heartbeat_period_s:
            self._last_beat = now
            if not self.faults.frozen_heartbeat:
                self._bump("plc_heartbeat")
        beat = self._get("cell_heartbeat")
        if beat != self._cell_beat[0]:
            if self.cell_beats:
                self.cell_beat_gap_max_s = max(self.cell_beat_gap_max_s, now - self._cell_beat[1])
            self.cell_beats += 1
            self._cell_beat = (beat, now)
        self._alarm("cell heartbeat lost", now - self._cell_beat[1] > self.settings.cell_watchdog_s)
        placed = self._get("placed_seq")
        if advanced(placed, self._placed_seq):
            self._placed_seq = placed
            self._set("conveyor_ready", 0)
            self._pending.append(_Pending("index", now))
        recipe = self._get("placing_recipe")
        if recipe and recipe != self._holders_for:  # the cell brings another wicket type: set the holders for it
            self._holders_for = recipe
            self._set("conveyor_ready", 0)
            self._pending.append(_Pending("changeover", now))
        if self.faults.conveyor_stopped:
            self._set("conveyor_ready", 0)
        self._run_pending(now)
        due = [step for step in self.scenario if not step.done and now - self._started >= step.at_s]
        for step in due:
            step.done = True
        return due

    def _run_pending(self, now: float) -> None:
        zones = self._get("zones")
        for pending in list(self._pending):
            conveyor = pending.kind in ("index", "changeover")
            where = "the conveyor" if conveyor else "the pallet zone"
            clear = bool(zones & (ZONE_CONVEYOR_CLEAR if conveyor else ZONE_PALLET_CLEAR))
            what = {"index": "conveyor index", "changeover": "holder changeover"}.get(pending.kind, "pallet exchange")
            waiting = f"interlock: {what} waits for the robot to clear {where}"
            entered = f"interlock: the robot entered {where} while it moved"
            if pending.started is None:
                if not conveyor and any(
                    p.started is not None and p.kind not in ("index", "changeover") for p in self._pending
                ):
                    continue  # one pallet movement at a time: the next waits for the one under way
                self._alarm(waiting, not clear)
                if not clear:
                    continue
                pending.started = now
                if not conveyor:
                    self._set("pallet_present", 0)
            elif not clear:
                self._alarm(entered, True)
                continue  # the line stops until the robot is out again
            duration = {"index": self.settings.index_time_s, "changeover": self.settings.changeover_s}.get(
                pending.kind, self.settings.exchange_time_s
            )
            if now - pending.started < duration or (conveyor and self.faults.conveyor_stopped):
                continue
            self._pending.remove(pending)
            self._alarm(entered, False)
            if pending.kind == "changeover":
                self._set_holders()
            elif conveyor:
                self.delivered += 1
                self.log("conveyor indexed")
            if conveyor and not any(p.kind in ("index", "changeover") for p in self._pending):
                self._set("conveyor_ready", 1)
            elif pending.kind == "arrive":
                self._set("pallet_present", 1)
                self._bump("pallet_seq")
                self.log(f"pallet {self._get('pallet_seq')} in place")
            else:
                self.log("pallet taken away")
