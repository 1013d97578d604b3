"""The cell controller: the devices of cell.yaml, the PackML unit and the pick cycle as its work.

Reset recovers the arm if it needs it, sets the camera up, checks the calibration on the reference
marker (refusing Production when it is off) and starts a new pallet. Execute runs the cycle over
it: passes of overview shots, layer by layer from the top, each wicket topmost first, until a pass
delivers nothing and no lower layer came into view, or the pass worked the bottom layer (the
pallet is empty of what a gripper pose can take): Completing, then Complete. Maintenance picks one wicket per Start; Manual moves nothing.
Before the tool enters the pallet zone or the conveyor, the line is asked (pallet_present,
conveyor_ready) and the zone bits are cleared; once out, they are set again, and a released wicket
steps placed_seq on. A line that stays not ready suspends the cell, which unsuspends by itself
once it is ready (or on the PLC's Unsuspend, as cell.yaml says).
"""

from __future__ import annotations

import threading
import time

import numpy as np
import structlog

from cell.calibration import check_reference
from cell.config import CellConfig
from cell.journal import Journal
from cell.packml import UnitController, feed_from_plc
from cell.pick import Keep, PickCycle, PickResult, configure_camera
from drivers.camera import Camera
from drivers.gige import GigECamera
from drivers.plc import PlcLink, PlcSettings
from drivers.ur import URRobot
from drivers.v4l2 import V4L2Camera
from vision.errors import CalibrationError, CellError, ConveyorNotReady, DeviceTimeout, LineNotReady, PalletGone
from vision.plc_interface import ZONE_CONVEYOR_CLEAR, ZONE_PALLET_CLEAR, Mode, PalletStatus, State

log = structlog.get_logger("cell.controller")
LINE_WAIT_S = 0.05
LAYER_DROP_MM = 50.0  # a pass whose topmost marker lies this much lower has a new layer in view
BOTTOM_LAYERS = 1.5  # markers lower than this many layer heights above the floor are on the bottom layer


class LineZones:
    """The pick cycle's zones on the PLC's interlock words. A line not ready within `wait_s` raises
    (the cell suspends); with `wait_s` None the cell waits as long as it stays in its state."""

    def __init__(self, plc: PlcLink, wait_s: float | None) -> None:
        self.plc = plc
        self.wait_s = wait_s
        self.leaving = threading.Event()  # the state whose work waits; set by the controller for each Execute

    def _wait(self, not_ready: type[LineNotReady], what: str, ready) -> None:  # type: ignore[no-untyped-def]
        deadline = time.monotonic() + self.wait_s if self.wait_s is not None else None
        while not ready():
            if self.leaving.is_set():
                raise DeviceTimeout(self.plc.device, f"left the state while waiting for {what}")
            if deadline is not None and time.monotonic() > deadline:
                raise not_ready(f"waited {self.wait_s:g} s for {what}")
            time.sleep(LINE_WAIT_S)

    def _zones(self, bit: int, clear: bool) -> None:
        zones = self.plc.cell.zones
        self.plc.set_status(zones=zones | bit if clear else zones & ~bit)

    def pallet_present(self) -> bool:
        return self.plc.plc is not None and self.plc.plc.pallet_present == 1

    def conveyor_ready(self) -> bool:
        return self.plc.plc is not None and self.plc.plc.conveyor_ready == 1

    def enter_pallet(self) -> None:
        self._wait(PalletGone, "a pallet in place", self.pallet_present)
        self._zones(ZONE_PALLET_CLEAR, clear=False)

    def leave_pallet(self) -> None:
        self._zones(ZONE_PALLET_CLEAR, clear=True)

    def enter_conveyor(self) -> None:
        self._wait(ConveyorNotReady, "the conveyor to be ready", self.conveyor_ready)
        self._zones(ZONE_CONVEYOR_CLEAR, clear=False)

    def leave_conveyor(self) -> None:
        self._zones(ZONE_CONVEYOR_CLEAR, clear=True)
        self.plc.wicket_placed()


def open_camera(config: CellConfig) -> Camera:
    device = config.file.devices.camera
    if device.kind == "gige":
        return GigECamera(device.address, packet_size=device.packet_size)
    return V4L2Camera(device.address)


class CellController:
    def __init__(self, config: CellConfig, keep: Keep | None = None, journal: Journal | None = None) -> None:
        """`journal`, when given, records the pallets, the picks and every state entered, each before the cell acts."""
        self.config = config
        self.keep = keep
        self.journal = journal
        self._pallet_id: int | None = None
        self._carried_pick: int | None = None  # the journal's pick of a wicket carried when the cell stopped
        devices = config.file.devices
        self.plc = PlcLink(PlcSettings(devices.plc.host, devices.plc.port, base=devices.plc.base,
                                       poll_hz=devices.plc.poll_hz, heartbeat_timeout_s=devices.plc.heartbeat_timeout_s))
        self.robot = URRobot(devices.robot.host)
        self.camera = open_camera(config)
        policies = config.file.policies
        self.zones = LineZones(self.plc, config.file.tolerances.line_wait_s if policies.conveyor_not_ready == "suspend" else None)
        work = {State.RESETTING: self._reset, State.EXECUTE: self._execute, State.STOPPING: self._halt,
                State.ABORTING: self._halt, State.HOLDING: self._halt, State.UNHOLDING: self._recover,
                State.CLEARING: self._recover}
        if policies.unsuspend == "automatic":
            work[State.SUSPENDED] = self._until_line_ready
        self.unit = UnitController(self.plc, work, on_state=self._journal_state if journal else None)
        self.cycle = PickCycle(config, self.robot, self.camera, self.zones, keep)
        self.results: list[PickResult] = []
        self.reference = None  # the last calibration check
        self._surface_mm: float | None = None  # top of the layer being worked, pallet frame
        self._settled: list = []  # markers of wickets skipped on this pallet: not measured again
        self._stop = threading.Event()
        self._feeder = threading.Thread(target=feed_from_plc, args=(self.plc, self.unit, self._stop), daemon=True)

    def open(self, timeout_s: float = 30.0) -> None:
        self.plc.start()
        deadline = time.monotonic() + timeout_s
        while not self.plc.connected:  # commands sent before the link is up are history
            if time.monotonic() > deadline:
                raise DeviceTimeout(self.plc.device, "no connection")
            time.sleep(LINE_WAIT_S)
        self.plc.set_status(zones=ZONE_PALLET_CLEAR | ZONE_CONVEYOR_CLEAR)
        self.robot.connect()
        self.camera.open()
        self.unit.launch()
        self._feeder.start()

    def close(self) -> None:
        self._stop.set()
        self._feeder.join(timeout=2)
        self.unit.close()
        self.camera.close()
        self.robot.close()
        self.plc.close()

    # ------------------------------------------------------------------ the states' work
    def _reset(self, leaving: threading.Event) -> None:
        self.plc.set_status(wickets_placed=0, pallet_status=int(PalletStatus.NONE))
        self.cycle = PickCycle(self.config, self.robot, self.camera, self.zones, self.keep)
        self._surface_mm, self._settled = None, []
        if self.journal is not None:
            self._pallet_id = self.journal.pallet_started(self.plc.plc.pallet_seq if self.plc.plc is not None else 0)
        if self.unit.mode == Mode.MANUAL:
            return  # no motion in Manual
        if not self.robot.safety().ready:
            self.robot.recover()
        self.cycle.carry_nothing()
        configure_camera(self.camera, self.config)
        self.reference = check_reference(self.cycle)
        if not self.reference.ok:
            if self.unit.mode == Mode.PRODUCTION:
                raise CalibrationError(f"{self.reference}: Production refused; calibrate in Maintenance")
            log.warning("calibration_off", check=str(self.reference), mode=self.unit.mode.name)

    def _execute(self, leaving: threading.Event) -> None:
        if self.unit.mode == Mode.MANUAL:
            return
        self.zones.leaving = leaving
        self.plc.set_status(pallet_status=int(PalletStatus.WORKING))
        if self.cycle.carrying is not None:  # taken before the cell was suspended or held: its pick ends now
            self._journal_ended(self._carried_pick, self._record(self.cycle.deliver()))
        one = self.unit.mode == Mode.MAINTENANCE
        while not leaving.is_set():
            surface = self._surface_mm if self._surface_mm is not None else self.config.file.pallet.wall_height_mm
            overview = self.cycle.overview(surface, self._settled)
            for skipped in overview.skipped:
                self._journal_pick(skipped.recipe, skipped.marker_mm, self._record(skipped))
            self._surface_mm = overview.surface_z_mm
            delivered = 0
            for found in overview.found:
                if leaving.is_set():
                    return
                pick = self._journal_pick(found.recipe.name, found.marker_mm.tolist())
                try:
                    result = self._record(self.cycle.pick(found))
                except CellError as error:  # the cell holds, suspends or aborts
                    if self.cycle.carrying is not None:  # taken, not yet hung: its pick ends when it is
                        self._carried_pick = pick
                    else:  # this try failed; the wicket is tried again afterwards
                        failed = PickResult(found.recipe.name, f"failed: {error}", 0, marker_mm=found.marker_mm.tolist(),
                                            ended_s=time.monotonic())
                        self.results.append(failed)
                        self._journal_ended(pick, failed)
                    raise
                self._journal_ended(pick, result)
                delivered += result.outcome == "delivered"
                if one and delivered:
                    return
            new_layer = overview.surface_z_mm is not None and overview.surface_z_mm < surface - LAYER_DROP_MM
            if (not delivered and not new_layer) or self._bottom_layer(overview.surface_z_mm):
                break
        if not leaving.is_set():
            self.plc.set_status(pallet_status=int(PalletStatus.COMPLETE))
            if self.journal is not None and self._pallet_id is not None:
                self.journal.pallet_ended(self._pallet_id, "complete")

    # ------------------------------------------------------------------ the journal
    def _journal_state(self, state: State, mode: Mode, alarm: int) -> None:
        assert self.journal is not None
        self.journal.event("state", state=state.name, mode=mode.name, alarm=alarm)

    def _journal_pick(self, recipe: str, marker_mm: list[float] | None, done: PickResult | None = None) -> int | None:
        """The wicket found and its pick started (before the arm moves for it); ended at once when `done`."""
        if self.journal is None or self._pallet_id is None:
            return None
        wicket = self.journal.wicket_found(self._pallet_id, recipe, marker_mm or [])
        pick = self.journal.pick_started(self._pallet_id, wicket)
        if done is not None:
            self._journal_ended(pick, done)
        return pick

    def _journal_ended(self, pick: int | None, result: PickResult) -> None:
        if self.journal is not None and pick is not None:
            cycle_s = result.ended_s - result.started_s if result.outcome == "delivered" else None
            self.journal.pick_ended(pick, result.outcome, cycle_s, result.captures, result.grip_mm,
                                    result.outcome.removeprefix("failed: ") if result.outcome.startswith("failed") else None)

    def _bottom_layer(self, surface_z_mm: float | None) -> bool:
        """Whether the pass just done worked the bottom layer (nothing lies under it to uncover)."""
        layer = self.config.file.pallet.layer_height_mm
        return layer is not None and surface_z_mm is not None and surface_z_mm < BOTTOM_LAYERS * layer

    def _record(self, result: PickResult) -> PickResult:
        self.results.append(result)
        log.info("wicket_done", recipe=result.recipe, outcome=result.outcome, captures=result.captures)
        if result.outcome == "delivered":
            self.plc.set_status(last_cycle_ds=int((result.ended_s - result.started_s) * 10) % 65536,
                                captures_last=result.captures)
        else:
            self._settled.append(np.asarray(result.marker_mm))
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
