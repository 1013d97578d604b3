"""The cell controller: the devices of cell.yaml, the PackML unit and the pick cycle as its work.

Reset recovers the arm if it needs it, sets the camera up, checks the calibration on the reference
marker (refusing Production when it is off) and starts a new pallet. Execute runs the cycle over
it: passes of overview shots, layer by layer from the top, each wicket topmost first, until a pass
delivers nothing and no lower layer came into view, or the pass worked the bottom layer (the
pallet is empty of what a gripper pose can take): Completing, then Complete. A pallet that ends
with wickets the cell skipped tells the PLC so (pallet_status 4 and their count in wickets_left)
and shows alarm 80 until the next Reset; each one's reason is in its result, and its last capture
is kept (docs/controller.md, "Wickets left on a pallet"). Maintenance picks one wicket per Start;
Manual moves nothing.
Before the tool enters the pallet zone or the conveyor, the line is asked (pallet_present,
conveyor_ready) and the zone bits are cleared; once out, they are set again, and a released wicket
steps placed_seq on. A line that stays not ready suspends the cell, which unsuspends by itself
once it is ready (or on the PLC's Unsuspend, as cell.yaml says).

With a journal, every capture, pick phase, state and pallet is written before the cell acts on it,
and a restart resumes: Reset with the PLC's pallet unchanged goes on with the pallet the journal
has open (what it settled is not picked again); a wicket found in the gripper at start-up holds
the cell (alarm 51) and Unhold hangs it on the conveyor, when the journal knows how it was gripped.
"""

from __future__ import annotations

import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from enum import Enum

import numpy as np
import structlog

from cell.alarms import (
    ConveyorNotReady,
    DiskFull,
    JournalError,
    LineNotReady,
    PalletGone,
    PalletPulled,
    PalletRejected,
    WicketInGripper,
    WicketsLeft,
)
from cell.calibration import ReferenceCheck, check_reference
from cell.captures import Keep, Shot, configure_camera
from cell.config import CellConfig, ConveyorNotReadyPolicy, UnsuspendPolicy
from cell.devices import Devices
from cell.images import ImageFolder
from cell.journal import Journal, OpenPallet, PickPhase, pick_result
from cell.overview import Found, Settled
from cell.packml import UnitController, Work, feed_from_plc
from cell.pick import PickCycle
from cell.results import DELIVERED, OutcomeKind, PickResult, delivered_on, failed, left_behind, skipped
from drivers.errors import DeviceTimeout
from drivers.plc import PlcLink
from drivers.plc_interface import (
    COUNTER_MODULUS,
    ZONE_CONVEYOR_CLEAR,
    ZONE_PALLET_CLEAR,
    Mode,
    PalletStatus,
    State,
    holder_spacing_ds,
)
from vision.errors import CalibrationError, RecipeError
from vision.recipes import Recipe

log = structlog.get_logger("cell.controller")
LINE_WAIT_S = 0.05
LAYER_DROP_MM = 50.0  # a pass whose topmost marker lies this much lower has a new layer in view
RESULTS_KEPT = 1000  # the latest results, for reports and tests; a cell running for years keeps its memory flat
HOLDER_MATCH_DS = 10  # the holders within 1 mm of the pin spacing take both pins (their capture is 10 mm)
BOTTOM_LAYERS = 1.5  # markers lower than this many layer heights above the floor are on the bottom layer


class PalletExchanged(Exception):
    """The PLC has another pallet in place than the one the cell works: not a fault, the cell starts it."""

    def __init__(self, seq: int) -> None:
        self.seq = seq
        super().__init__(f"the PLC has pallet {seq} in place")


class Pass(Enum):
    """How a pass of the cycle over the pallet ended."""

    AGAIN = "again"  # it delivered, or a lower layer came into view: another pass
    ENDED = "ended"  # the pallet is done
    STOPPED = "stopped"  # the cell left Execute, or Maintenance delivered its one wicket


OTHER_TYPE = "a wicket of another type:"  # how the skip of a wicket the line did not ask for reads


class LineZones:
    """The pick cycle's zones on the PLC's interlock words. A line not ready within `wait_s` raises
    (the cell suspends); with `wait_s` None the cell waits as long as it stays in its state."""

    def __init__(self, plc: PlcLink, wait_s: float | None) -> None:
        self.plc = plc
        self.wait_s = wait_s
        self.leaving = threading.Event()  # the state whose work waits; set by the controller for each Execute
        self.pallet_seq: int | None = None  # the pallet the cell works, as the PLC numbers it (None: any)
        # The tool may be in the pallet zone: bit 0 cleared, and a read of the PLC's words since showed the
        # pallet worked in place. The pallet going now is the line breaking its interlock.
        self.in_pallet = False

    def _wait(self, not_ready: type[LineNotReady], what: str, ready: Callable[[], bool]) -> None:
        deadline = time.monotonic() + self.wait_s if self.wait_s is not None else None
        while not ready():
            if self.leaving.is_set():
                raise DeviceTimeout(self.plc.device, f"left the state while waiting for {what}")
            if deadline is not None and time.monotonic() > deadline:
                raise not_ready(f"waited {self.wait_s:g} s for {what}")
            time.sleep(LINE_WAIT_S)

    def _zones(self, bit: int, clear: bool) -> None:
        """Tell the PLC; on the way in, only once it holds the bit: the line must know before the tool moves."""
        zones = self.plc.cell.zones
        told = zones | bit if clear else zones & ~bit
        self.plc.set_status(zones=told)
        if not clear:
            self._wait(LineNotReady, "the PLC to take the zone bits", lambda: self.plc.confirmed.zones == told)

    def holders_set_for(self, recipe: Recipe) -> bool:
        """Whether the line's holders are set for this recipe's pin spacing (the PLC's holder_spacing word)."""
        words = self.plc.plc
        return (
            self.plc.connected
            and words is not None
            and self.plc.confirmed.placing_recipe == recipe.number
            and abs(words.holder_spacing_ds - holder_spacing_ds(recipe.pin_spacing_mm)) <= HOLDER_MATCH_DS
        )

    def holder_spacing_mm(self, recipe: Recipe) -> float:
        """The spacing a release of this recipe is planned against: the holders' as the PLC reports it once
        they are set for it (the line's table may hold a type's spacing a few tenths of a mm off the
        recipe's: a taught recipe's a against the drawing's), else the recipe's pin spacing, which they
        will be set to."""
        words = self.plc.plc
        if words is not None and self.holders_set_for(recipe):
            return words.holder_spacing_ds / 10
        return recipe.pin_spacing_mm

    def pallet_present(self) -> bool:
        """As the PLC says now: words from before a lost connection let the tool into no zone."""
        return self.plc.connected and self.plc.plc is not None and self.plc.plc.pallet_present == 1

    def conveyor_ready(self) -> bool:
        return self.plc.connected and self.plc.plc is not None and self.plc.plc.conveyor_ready == 1

    def enter_pallet(self) -> None:
        """Bit 0 cleared once a pallet is in place; then, on the first read of the PLC's words after the PLC
        took the bit (an exchange it began just before is seen only there), the pallet must still be the
        one worked: another raises PalletExchanged, none is waited for again. Either way the bit is set
        again first: the tool has not moved."""
        while True:
            self._wait(PalletGone, "a pallet in place", self.pallet_present)
            self._zones(ZONE_PALLET_CLEAR, clear=False)
            self._read_after(self.plc.cycles)
            seq = self.plc.plc.pallet_seq if self.plc.plc is not None else None
            if self.pallet_present() and self.pallet_seq in (None, seq):
                self.in_pallet = True
                return
            self._zones(ZONE_PALLET_CLEAR, clear=True)
            if self.pallet_present() and seq is not None:
                raise PalletExchanged(seq)

    def _read_after(self, cycles: int) -> None:
        self._wait(LineNotReady, "a read of the PLC's words after the zone bits", lambda: self.plc.cycles > cycles)

    def leave_pallet(self) -> None:
        self.in_pallet = False
        self._zones(ZONE_PALLET_CLEAR, clear=True)

    def broken_by(self, present: bool, seq: int) -> bool:
        """Whether these pallet words, read with the tool in the pallet zone, break the interlock."""
        return self.in_pallet and (not present or (self.pallet_seq is not None and seq != self.pallet_seq))

    def enter_conveyor(self, recipe: Recipe) -> None:
        self.plc.set_status(placing_recipe=recipe.number or 0)  # a recipe without a number gets no holders
        self._wait(
            ConveyorNotReady,
            f"the conveyor to be ready, its holders set {recipe.pin_spacing_mm:g} mm apart for {recipe.name}",
            lambda: self.conveyor_ready() and self.holders_set_for(recipe),
        )
        self._zones(ZONE_CONVEYOR_CLEAR, clear=False)

    def leave_conveyor(self) -> None:
        self._zones(ZONE_CONVEYOR_CLEAR, clear=True)
        self.plc.wicket_placed()


def _unknown_in_gripper(held: tuple[bool, bool]) -> WicketInGripper:
    return WicketInGripper(
        "gripper",
        f"something the cell does not carry is in the gripper (fingers {held}): take it out with the "
        "gripper's manual valve, then Unhold or Reset",
    )


class CellController:
    def __init__(
        self,
        config: CellConfig,
        devices: Devices,
        keep: Keep | None = None,
        journal: Journal | None = None,
        images: ImageFolder | None = None,
    ) -> None:
        """`devices` (cell/devices.py: devices_of(config) for cell.yaml's) are connected by `open`.
        `journal`, when given, records the pallets, the wickets, every capture, pick and state entered,
        each before the cell acts; `images` keeps the failed captures as annotated PNG files."""
        self.config = config
        self.keep = keep
        self.journal = journal
        self.images = images
        self._pallet_id: int | None = None
        self._pick_id: int | None = None  # the journal's pick under way
        self._wicket_id: int | None = None  # and its wicket, for the captures
        self._carried_pick: int | None = None  # the journal's pick of a wicket carried when the cell stopped
        self.plc, self.robot, self.camera, self.axis = devices.plc, devices.robot, devices.camera, devices.axis
        policies = config.file.policies
        self.zones = LineZones(
            self.plc,
            config.file.tolerances.line_wait_s
            if policies.conveyor_not_ready == ConveyorNotReadyPolicy.SUSPEND
            else None,
        )
        work: dict[State, Work] = {
            State.RESETTING: self._reset,
            State.EXECUTE: self._execute,
            State.STOPPING: self._halt,
            State.ABORTING: self._halt,
            State.HOLDING: self._halt,
            State.UNHOLDING: self._recover,
            State.CLEARING: self._recover,
        }
        if policies.unsuspend == UnsuspendPolicy.AUTOMATIC:
            work[State.SUSPENDED] = self._until_line_ready
        self.unit = UnitController(
            self.plc, work, on_state=self._journal_state if journal else None, on_pallet=self._pallet_changed
        )
        self.cycle = self._new_cycle()
        self.results: deque[PickResult] = deque(maxlen=RESULTS_KEPT)
        self.on_result: Callable[[PickResult], None] | None = None  # hears of every result recorded (the metrics)
        self.reference: ReferenceCheck | None = None  # the last calibration check
        self._surface_mm: float | None = None  # top of the layer being worked, pallet frame
        self._settled = Settled()  # the wickets skipped on this pallet
        self._pallet_results: list[PickResult] = []  # this pallet's, from its Reset on: what it leaves on it
        self.pallet_found: list[Found] = []  # the last pass's wickets to pick: the operator's page maps those not done
        self.left_on_pallets = 0  # the wickets left on the pallets this controller ended (OPC UA's defective)
        self._shots: dict[str, Shot] = {}  # this pass's overview shots and this pick's: a skip's last is saved
        self._stop = threading.Event()
        self._feeder = threading.Thread(target=feed_from_plc, args=(self.plc, self.unit, self._stop), daemon=True)

    @property
    def pallet_results(self) -> list[PickResult]:
        """This pallet's results so far, a copy: the operator's page reads them from the HTTP threads."""
        return list(self._pallet_results)

    def _new_cycle(self) -> PickCycle:
        return PickCycle(
            self.config,
            self.robot,
            self.camera,
            self.zones,
            self._shot,
            self._phase if self.journal else None,
            self.axis,
        )

    def open(self, timeout_s: float = 30.0) -> None:
        """Connect the devices, look into the gripper and the journal (a restart resumes), start the unit."""
        self.plc.start()
        deadline = time.monotonic() + timeout_s
        while not self.plc.connected:  # commands sent before the link is up are history
            if time.monotonic() > deadline:
                raise DeviceTimeout(self.plc.device, "no connection")
            time.sleep(LINE_WAIT_S)
        self.plc.set_status(zones=ZONE_PALLET_CLEAR | ZONE_CONVEYOR_CLEAR)
        self.robot.connect()
        if self.axis is not None:
            self.axis.connect()
        self.camera.open()
        configure_camera(self.camera, self.config)
        self.unit.launch(held_by=self._look_at_start())
        self._feeder.start()

    def _look_at_start(self) -> WicketInGripper | None:
        """What the cell finds at start-up: the journal's pick under way ends by what the gripper holds
        (a wicket released on the conveyor was delivered; one not taken is tried again); a wicket in the
        gripper holds the cell, to be hung on Unhold if the journal knows how it was gripped."""
        open_pallet = self.journal.open_pallet() if self.journal is not None else None
        under_way = open_pallet.pick_under_way if open_pallet is not None else None
        held = self.cycle.gripper.holding()
        if any(held):
            if open_pallet is not None and under_way is not None and under_way["phase"] != PickPhase.MEASURING:
                self._resume(open_pallet)
                self._carried_pick = under_way["id"]
                self.cycle.carry(
                    PickResult(
                        under_way["recipe"],
                        None,
                        0,
                        grip_mm=under_way["grip_mm"],
                        marker_mm=under_way["marker_mm"],
                        release_spacing_mm=under_way["release_mm"],
                    ),
                    bool(under_way["turned"]),
                )
                return WicketInGripper(
                    "gripper",
                    f"a wicket ({under_way['recipe']}) was in the gripper at start-up, fingers {held}: "
                    "Unhold hangs it on the conveyor",
                )
            return _unknown_in_gripper(held)
        if under_way is not None and self.journal is not None:
            released = under_way["phase"] == PickPhase.PLACING
            outcome = DELIVERED if released else failed("the cell stopped during this pick")
            if released and under_way["placed_seq"] == self.plc.cell.placed_seq:  # the PLC was not told yet
                self.plc.wicket_placed()
                log.warning("placed_at_start", pick=under_way["id"])
            self.journal.pick_ended(under_way["id"], str(outcome), None, 0)
            log.warning("pick_ended_at_start", pick=under_way["id"], outcome=str(outcome))
        return None

    def _resume(self, open_pallet: OpenPallet) -> None:
        self._pallet_id = open_pallet.id
        self._settled = Settled([np.asarray(m, dtype=float) for m in open_pallet.settled_markers_mm])
        if self.journal is not None:
            self._pallet_results = [pick_result(row) for row in self.journal.ended_picks(open_pallet.id)]
        log.info(
            "pallet_resumed", pallet=open_pallet.id, plc_seq=open_pallet.plc_seq, settled=len(self._settled.markers_mm)
        )

    def close(self) -> None:
        self._stop.set()
        self._feeder.join(timeout=2)
        self.unit.close()
        self.camera.close()
        if self.axis is not None:
            self.axis.close()
        self.robot.close()
        self.plc.close()

    # ------------------------------------------------------------------ the states' work
    def _reset(self, leaving: threading.Event) -> None:
        self.plc.set_status(wickets_placed=0, pallet_status=int(PalletStatus.NONE))
        carried = self.cycle.carrying  # a wicket kept in the gripper through a Stop is hung first
        if carried is None and any(held := self.cycle.gripper.holding()):
            raise _unknown_in_gripper(held)
        self.cycle = self._new_cycle()
        self.cycle.carrying = carried
        self._surface_mm, self._settled, self._pallet_results, self.pallet_found = None, Settled(), [], []
        self.plc.set_status(wickets_left=0)
        self.zones.pallet_seq = self.plc.plc.pallet_seq if self.plc.plc is not None else None
        if self.journal is not None:
            self._start_pallet(self.journal)
        if self.unit.mode == Mode.MANUAL:
            return  # no motion in Manual
        if not self.robot.safety().ready:
            self.robot.recover()
        self.cycle.back_out()
        self.cycle.fingers.ready()
        if carried is None:
            self.cycle.carry_nothing()
        configure_camera(self.camera, self.config)
        self.reference = reference = check_reference(self.cycle.station)
        if not reference.ok:
            if self.unit.mode == Mode.PRODUCTION:
                raise CalibrationError(f"{self.reference}: Production refused; calibrate in Maintenance")
            log.warning("calibration_off", check=str(self.reference), mode=self.unit.mode.name)

    def _start_pallet(self, journal: Journal) -> None:
        """The journal's open pallet goes on if the PLC still has it in place; else a new one starts."""
        seq = self.zones.pallet_seq or 0
        open_pallet = journal.open_pallet()
        if open_pallet is not None and open_pallet.plc_seq == seq:
            self._resume(open_pallet)
            return
        if open_pallet is not None:  # the PLC has a new pallet in place
            ended = [pick_result(row) for row in journal.ended_picks(open_pallet.id)]
            journal.pallet_ended(open_pallet.id, "abandoned", len(left_behind(ended)), delivered_on(ended))
        self._pallet_id = journal.pallet_started(seq)

    def _next_pallet(self, seq: int) -> None:
        """The line exchanged the pallet while the tool was out of its zone: the old one ends abandoned, with
        what the cell delivered from it and what it left; the new one starts with nothing known of it."""
        left, delivered = left_behind(self._pallet_results), delivered_on(self._pallet_results)
        log.warning("pallet_exchanged", seq=seq, was=self.zones.pallet_seq, delivered=delivered, left=len(left))
        if self.journal is not None and self._pallet_id is not None:
            self.journal.pallet_ended(self._pallet_id, "abandoned", len(left), delivered)
        self._surface_mm, self._settled, self._pallet_results, self.pallet_found = None, Settled(), [], []
        self.zones.pallet_seq = seq
        self.plc.set_status(wickets_placed=0, wickets_left=0, pallet_status=int(PalletStatus.WORKING))
        if self.journal is not None:
            self._pallet_id = self.journal.pallet_started(seq)

    def _pallet_changed(self, present: bool, seq: int) -> PalletPulled | None:
        """The PLC's pallet words changed (on the unit's event thread). With the tool out of the pallet zone
        that is the line's to do: a new pallet is started at the tool's next entry. With the tool in it, the
        arm is stopped at once, and the error is the unit's to hold on."""
        if not self.zones.broken_by(present, seq):
            log.info("pallet_changed", present=present, seq=seq, working=self.zones.pallet_seq)
            return None
        what = "went" if not present else f"was exchanged for pallet {seq}"
        why = f"the pallet {what} while the tool was in the pallet zone (zone bit 0 cleared)"
        log.error("pallet_pulled", present=present, seq=seq, working=self.zones.pallet_seq)
        try:
            self.cycle.motion.halt(why)
        except Exception as error:  # a stop that cannot reach the arm: the controller's watchdog stops it
            log.warning("robot_stop_failed", error=str(error))
        return PalletPulled(f"{why}: the arm was stopped; look at the tool and the pallet, then Unhold")

    def _execute(self, leaving: threading.Event) -> None:
        if self.unit.mode == Mode.MANUAL:
            return
        self.zones.leaving = leaving
        self.cycle.motion.resume()
        self.plc.set_status(pallet_status=int(PalletStatus.WORKING))
        self.cycle.back_out()
        if self.cycle.carrying is not None:  # taken before the cell was suspended, held or restarted: its pick ends now
            self._pick_id = self._carried_pick
            self._journal_ended(self._carried_pick, self._record(self.cycle.deliver()))
        elif any(held := self.cycle.gripper.holding()):
            raise _unknown_in_gripper(held)
        passed = Pass.AGAIN
        while passed == Pass.AGAIN and not leaving.is_set():
            try:
                passed = self._pass(leaving)
            except PalletExchanged as exchanged:
                self._next_pallet(exchanged.seq)
        if passed == Pass.ENDED and not leaving.is_set():
            self.cycle.back_out()  # a skip may have left the tool down at its last close-up
            self._pallet_done()

    def _pass(self, leaving: threading.Event) -> Pass:
        """One pass of overview shots over the layer on top, and a pick of each wicket of the type the line
        asks for; the pallet ends when a pass delivers nothing and no lower layer came into view, or worked
        the bottom layer. Maintenance stops after one wicket delivered."""
        surface = self._surface_mm if self._surface_mm is not None else self.config.file.pallet.wall_height_mm
        self._shots = {}
        overview = self.cycle.overview(surface, self._settled.markers_mm)
        for left in overview.skipped:
            self._journal_pick(left.recipe, left.marker_mm, self._record(left))
        self._surface_mm = overview.surface_z_mm
        to_pick, other_types = self._requested(overview.found)
        self.pallet_found = to_pick
        for other in other_types:
            self._journal_pick(other.recipe, other.marker_mm, self._record(other))
        delivered = 0
        for found in to_pick:
            if leaving.is_set():
                return Pass.STOPPED
            pick = self._journal_pick(found.recipe.name, found.marker_mm.tolist())
            self._shots = {name: shot for name, shot in self._shots.items() if name == found.shot}
            try:
                result = self.cycle.pick(found)
                result.last_shot = next(reversed(self._shots), None)  # its last close-up, or the shot that found it
                result = self._record(result)
            except PalletExchanged:  # found on the pallet before: the pick never moved in
                self._journal_ended(pick, self._record(self._stopped(found, "the line exchanged the pallet")))
                raise
            except Exception as error:  # the cell holds, suspends or aborts (an unexpected failure holds it too)
                if self.cycle.carrying is not None:  # taken, not yet hung: its pick ends when it is
                    self._carried_pick = pick
                else:  # this try failed; the wicket is tried again afterwards
                    self._journal_ended(pick, self._record(self._stopped(found, error)))
                raise
            self._journal_ended(pick, result)
            delivered += result.outcome == DELIVERED
            if self.unit.mode == Mode.MAINTENANCE and delivered:
                return Pass.STOPPED
        new_layer = overview.surface_z_mm is not None and overview.surface_z_mm < surface - LAYER_DROP_MM
        if (not delivered and not new_layer) or self._bottom_layer(overview.surface_z_mm):
            return Pass.ENDED
        return Pass.AGAIN

    @staticmethod
    def _stopped(found: Found, why: object) -> PickResult:
        return PickResult(
            found.recipe.name, failed(why), 0, marker_mm=found.marker_mm.tolist(), ended_s=time.monotonic()
        )

    def _requested(self, found: list[Found]) -> tuple[list[Found], list[PickResult]]:
        """The wickets of the type the line asks for (`recipe_request`; 0: any the markers name), and the
        others, skipped: a wicket of another type is not fed to the line."""
        number = self.plc.plc.recipe_request if self.plc.plc is not None else 0
        if not number:
            return found, []
        asked = self._asked(number)
        wanted = [f for f in found if f.recipe.number == number]
        others = [
            PickResult(
                f.recipe.name,
                skipped(f"{OTHER_TYPE} {f.recipe.name} ({f.recipe.number}); the line asks for {asked.name} ({number})"),
                0,
                marker_mm=f.marker_mm.tolist(),
                ended_s=time.monotonic(),
                last_shot=f.shot,
            )
            for f in found
            if f.recipe.number != number
        ]
        return wanted, others

    def _asked(self, number: int) -> Recipe:
        """The recipe the line asks for by number; one the cell does not have holds it (the line and the cell
        disagree on the recipe table, which a person must settle)."""
        recipe = self.config.recipes.by_number(number)
        if recipe is None:
            known = ", ".join(f"{r.number} {r.name}" for r in self.config.recipes.recipes if r.number is not None)
            raise RecipeError(
                "the PLC's recipe_request (word 7)", str(number), f"a number of a recipe the cell has ({known})"
            )
        return recipe

    def _pallet_done(self) -> None:
        """The pallet ended: empty, with the wickets the cell skipped on it, or rejected (none of the type the
        line asks for was on it), told to the PLC and the operator."""
        left = left_behind(self._pallet_results)
        delivered = delivered_on(self._pallet_results)
        number = self.plc.plc.recipe_request if self.plc.plc is not None else 0
        asked = self._asked(number) if number else None
        other_types = Counter(
            r.recipe for r in left if r.outcome is not None and r.outcome.reason.startswith(OTHER_TYPE)
        )
        rejected = (
            asked is not None and bool(other_types) and not any(r.recipe == asked.name for r in self._pallet_results)
        )
        status = (
            PalletStatus.REJECTED
            if rejected
            else PalletStatus.COMPLETE_WICKETS_LEFT
            if left
            else PalletStatus.COMPLETE_EMPTY
        )
        self.plc.set_status(pallet_status=int(status), wickets_left=len(left))
        self.left_on_pallets += len(left)
        if rejected and asked is not None:
            log.warning("pallet_rejected", asked=number, found=dict(other_types))
            found = ", ".join(f"{count} x {recipe}" for recipe, count in sorted(other_types.items()))
            self.unit.advise(
                PalletRejected(
                    f"pallet {self.zones.pallet_seq} rejected: the line asks for {asked.name} (recipe {number}), the "
                    f"cell found {found} and fed none: send the pallet back, or ask for the type it holds"
                )
            )
        elif left:
            log.warning("wickets_left", count=len(left), reasons=[str(r.outcome) for r in left])
            self.unit.advise(
                WicketsLeft(
                    f"{len(left)} wicket(s) left on the pallet: take them off (`wicket-cell journal left` lists each "
                    "with its reason and last capture)"
                )
            )
        if self.journal is not None and self._pallet_id is not None:
            self.journal.pallet_ended(self._pallet_id, "rejected" if rejected else "complete", len(left), delivered)

    # ------------------------------------------------------------------ the journal
    def _journal_state(self, state: State, mode: Mode, alarm: int) -> None:
        """On the state machine's thread: a journal that cannot be written must not stop the machine
        (the work that needs the journal raises, and holds the cell)."""
        assert self.journal is not None
        try:
            self.journal.event("state", state=state.name, mode=mode.name, alarm=alarm)
        except DiskFull as error:
            (log.warning if error.written else log.error)("journal_disk_full", state=state.name, written=error.written)
        except JournalError as error:
            log.error("journal_write_failed", state=state.name, error=str(error))

    def _shot(self, shot: Shot) -> None:
        """Every capture: its failed ones kept as PNG, then its record, before the cell acts on it. A PNG
        the disk will not take (or that the journal's reserve must not be spent on) leaves the record
        without it, and the cell holds."""
        unsaved: JournalError | None = None
        image = None
        if shot.failed and self.images is not None:
            if self.journal is not None and self.journal.on_reserve:
                unsaved = JournalError(f"failed capture {shot.name}: not saved: the disk is full")
            else:
                try:
                    image = self.images.save(shot.name, shot.annotate())
                except JournalError as error:
                    unsaved = error
        if self.journal is not None:
            capture = self.config.file.capture
            self.journal.capture(
                self._pallet_id,
                shot.name,
                shot.T_pallet_camera,
                {"exposure_us": capture.exposure_us, "gain": capture.gain},
                shot.result,
                wicket_id=self._wicket_id,
                image=image,
            )
        self._shots[shot.name] = shot
        if unsaved is not None:
            raise unsaved
        if self.keep is not None:
            self.keep(shot)

    def _phase(self, phase: PickPhase, result: PickResult, turned: bool | None) -> None:
        if self.journal is not None and self._pick_id is not None:
            self.journal.pick_phase(
                self._pick_id,
                phase,
                result.grip_mm,
                turned,
                self.plc.cell.placed_seq if phase == PickPhase.PLACING else None,
                result.release_spacing_mm,
            )

    def _journal_pick(self, recipe: str, marker_mm: list[float] | None, done: PickResult | None = None) -> int | None:
        """The wicket found and its pick started (before the arm moves for it); ended at once when `done`."""
        if self.journal is None or self._pallet_id is None:
            return None
        self._wicket_id = self.journal.wicket_found(self._pallet_id, recipe, marker_mm or [])
        self._pick_id = pick = self.journal.pick_started(self._pallet_id, self._wicket_id)
        if done is not None:
            self._journal_ended(pick, done)
        return pick

    def _journal_ended(self, pick: int | None, result: PickResult) -> None:
        if self.journal is not None and pick is not None:
            outcome = result.outcome or failed("the pick ended without an outcome")
            self.journal.pick_ended(
                pick,
                str(outcome),
                result.ended_s - result.started_s if outcome == DELIVERED else None,
                result.captures,
                result.grip_mm,
                outcome.reason if outcome.kind == OutcomeKind.FAILED else None,
                result.image,
                result.pushes,
            )

    def _saved_last_shot(self, result: PickResult) -> str | None:
        """A skipped wicket's last capture saved for the person who takes it off (None when it cannot be)."""
        shot = self._shots.get(result.last_shot or "")
        if shot is None or self.images is None or (self.journal is not None and self.journal.on_reserve):
            return None
        try:
            return self.images.save(shot.name, shot.annotate())
        except JournalError as error:  # the skip is recorded all the same
            log.warning("left_image_not_saved", shot=shot.name, error=str(error))
            return None

    def _bottom_layer(self, surface_z_mm: float | None) -> bool:
        """Whether the pass just done worked the bottom layer (nothing lies under it to uncover)."""
        layer = self.config.file.pallet.layer_height_mm
        return layer is not None and surface_z_mm is not None and surface_z_mm < BOTTOM_LAYERS * layer

    def _record(self, result: PickResult) -> PickResult:
        self.results.append(result)
        if self.on_result is not None:
            self.on_result(result)
        log.info("wicket_done", recipe=result.recipe, outcome=str(result.outcome), captures=result.captures)
        if result.outcome == DELIVERED:
            self.plc.set_status(
                last_cycle_ds=int((result.ended_s - result.started_s) * 10) % COUNTER_MODULUS,
                captures_last=result.captures,
            )
            again = self._settled.delivered(np.asarray(result.marker_mm)) if result.marker_mm is not None else 0
            if again:
                log.info("looking_again", wickets=again, near_mm=np.round(np.asarray(result.marker_mm)).tolist())
        elif result.outcome is not None and result.outcome.kind == OutcomeKind.SKIPPED:  # not measured again here
            self._settled.skipped(np.asarray(result.marker_mm), result.outcome.reason)
            result.image = self._saved_last_shot(result)
        if result.outcome is not None:
            self._pallet_results.append(result)
        return result

    def _until_line_ready(self, leaving: threading.Event) -> None:
        """Suspended: wait for the pallet and the conveyor; done (the cell unsuspends) once both are ready."""
        while not (self.zones.pallet_present() and self.zones.conveyor_ready()):
            if leaving.wait(LINE_WAIT_S):
                return

    def _halt(self, leaving: threading.Event) -> None:
        try:
            self.robot.stop()
        except Exception as error:  # a stop that cannot reach the arm: the controller's watchdog stops it
            log.warning("robot_stop_failed", error=str(error))

    def _recover(self, leaving: threading.Event) -> None:
        self.robot.recover()
        self.cycle.fingers.ready(holding=self.cycle.carrying is not None)  # a restart left the axis disabled
