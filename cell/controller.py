"""The cell controller: the devices of cell.yaml, the PackML unit and the pick cycle as its work.

Execute runs the cycle over the pallet: the overview shots, then each wicket topmost first, until
a pass delivers nothing more (the pallet is empty of what a gripper pose can take): Completing,
then Complete. Before the tool enters the pallet zone or the conveyor, the line is asked
(pallet_present, conveyor_ready) and the zone bits are cleared; once out, they are set again,
and a released wicket steps placed_seq on.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import structlog

from cell.config import CellConfig
from cell.packml import UnitController, feed_from_plc
from cell.pick import SAME_WICKET_MM, PickCycle, PickResult, configure_camera
from drivers.camera import Camera
from drivers.gige import GigECamera
from drivers.plc import PlcLink, PlcSettings
from drivers.ur import URRobot
from drivers.v4l2 import V4L2Camera
from vision.errors import DeviceTimeout
from vision.plc_interface import ZONE_CONVEYOR_CLEAR, ZONE_PALLET_CLEAR, PalletStatus, State

log = structlog.get_logger("cell.controller")
LINE_WAIT_S = 0.05


class LineZones:
    """The pick cycle's zones on the PLC's interlock words."""

    def __init__(self, plc: PlcLink, leaving: threading.Event, timeout_s: float = 600.0) -> None:
        self.plc = plc
        self.leaving = leaving
        self.timeout_s = timeout_s

    def _wait(self, what: str, ready) -> None:  # type: ignore[no-untyped-def]
        deadline = time.monotonic() + self.timeout_s
        while not ready():
            if self.leaving.is_set() or time.monotonic() > deadline:
                raise DeviceTimeout(self.plc.device, f"waited for {what}")
            time.sleep(LINE_WAIT_S)

    def _zones(self, bit: int, clear: bool) -> None:
        zones = self.plc.cell.zones
        self.plc.set_status(zones=zones | bit if clear else zones & ~bit)

    def enter_pallet(self) -> None:
        self._wait("a pallet in place", lambda: self.plc.plc is not None and self.plc.plc.pallet_present == 1)
        self._zones(ZONE_PALLET_CLEAR, clear=False)

    def leave_pallet(self) -> None:
        self._zones(ZONE_PALLET_CLEAR, clear=True)

    def enter_conveyor(self) -> None:
        self._wait("the conveyor to be ready", lambda: self.plc.plc is not None and self.plc.plc.conveyor_ready == 1)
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
    def __init__(self, config: CellConfig) -> None:
        self.config = config
        devices = config.file.devices
        self.plc = PlcLink(PlcSettings(devices.plc.host, devices.plc.port, base=devices.plc.base,
                                       poll_hz=devices.plc.poll_hz, heartbeat_timeout_s=devices.plc.heartbeat_timeout_s))
        self.robot = URRobot(devices.robot.host)
        self.camera = open_camera(config)
        self.unit = UnitController(self.plc, {State.RESETTING: self._reset, State.EXECUTE: self._execute,
                                              State.STOPPING: self._halt, State.ABORTING: self._halt,
                                              State.HOLDING: self._halt, State.UNHOLDING: self._recover,
                                              State.CLEARING: self._recover})
        self.results: list[PickResult] = []
        self.vision_s = 0.0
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
        if not self.robot.safety().ready:
            self.robot.recover()
        configure_camera(self.camera, self.config)
        self.plc.set_status(wickets_placed=0, pallet_status=int(PalletStatus.NONE))

    def _execute(self, leaving: threading.Event) -> None:
        cycle = PickCycle(self.config, self.robot, self.camera, LineZones(self.plc, leaving))
        self.plc.set_status(pallet_status=int(PalletStatus.WORKING))
        delivered_in_pass = True
        height = self.config.file.pallet.wall_height_mm + self.config.file.capture.first_distance_mm
        skipped: list = []  # markers of wickets already skipped: a later pass does not measure them again
        while delivered_in_pass and not leaving.is_set():
            delivered_in_pass = False
            for found in cycle.overview(height):
                if leaving.is_set():
                    return
                if any(np.linalg.norm(found.marker_mm - marker) < SAME_WICKET_MM for marker in skipped):
                    continue
                started, captures = time.monotonic(), cycle.captures
                result = cycle.pick(found)
                self.results.append(result)
                log.info("wicket_done", recipe=result.recipe, outcome=result.outcome, captures=result.captures)
                if result.outcome != "delivered":
                    skipped.append(found.marker_mm)
                else:
                    delivered_in_pass = True
                    self.plc.set_status(last_cycle_ds=int((time.monotonic() - started) * 10) % 65536,
                                        captures_last=cycle.captures - captures)
        self.vision_s += cycle.vision_s
        if not leaving.is_set():
            self.plc.set_status(pallet_status=int(PalletStatus.COMPLETE))

    def _halt(self, leaving: threading.Event) -> None:
        try:
            self.robot.stop()
        except Exception as error:  # a stop that cannot reach the arm: the controller's watchdog stops it
            log.warning("robot_stop_failed", error=str(error))

    def _recover(self, leaving: threading.Event) -> None:
        self.robot.recover()
