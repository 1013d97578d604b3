"""The pick cycle on the digital twin, run by tests/test_pick.py inside a private network namespace.

The cell's own code (cell/pick.py) with the real drivers finds the wickets of a one-layer pallet,
measures their pins, pushes leaning pins upright (straightening on, as in the twin's cell.yaml), picks
what a gripper pose can take and hangs it on the conveyor; the twin judges. Then two close-ups low
between the walls whose joint move would swing the tool into a wall. Prints one JSON object: the cell's results and the
twin's truth.
"""

from __future__ import annotations

import json
import sys

from cell.captures import configure_camera
from cell.config import load_cell
from cell.controller import LineZones
from cell.devices import axis_of, plc_of
from cell.motion import Motion
from cell.pick import PickCycle
from drivers.gige import GigECamera
from drivers.plc import PlcLink
from drivers.plc_interface import ZONE_CONVEYOR_CLEAR, ZONE_PALLET_CLEAR
from drivers.ur import URRobot
from simulators.cell.twin import HOST, TWIN_CONTROL_PORT
from simulators.control import SimulatorControl
from simulators.netns import private
from simulators.process import simulator
from simulators.ur.control import URControl
from tests.sims import ROOT

LAYER_TOP_MM = 80.0  # one layer of the twin's pallet
# Two close-ups over the bottom layer near the y = max wall, the wrist turned 3.5 rad between them: the
# straight joint move would swing the tool's body (its fingers 190 mm apart) into the wall.
SWING_FROM_Q = [-1.481, -0.464, 1.299, -2.116, -1.24, 3.063]
SWING_TO_Q = [-1.956, -0.547, 1.602, -3.032, -1.736, -0.469]


class ToldZones(LineZones):
    """The line's zones, and how high the tool stood each time the cell told the PLC it left the pallet zone."""

    def __init__(self, plc: PlcLink, wait_s: float | None) -> None:
        super().__init__(plc, wait_s)
        self.motion: Motion | None = None
        self.left_at_z_mm: list[float] = []

    def leave_pallet(self) -> None:
        assert self.motion is not None
        self.left_at_z_mm.append(float(self.motion.tool_pose()[2, 3]))
        super().leave_pallet()


def wall_swing(cycle: PickCycle, robot: URRobot, twin: SimulatorControl) -> dict:
    """The cycle's moves from the one close-up to the other, and what the twin saw touch."""
    config = cycle.config
    camera_at = [
        cycle.motion.T_pallet_base @ robot.forward_kinematics(q) @ config.T_tool_camera
        for q in (SWING_FROM_Q, SWING_TO_Q)
    ]
    ur = URControl("127.0.0.1")
    cycle.station.capture_from(camera_at[0])
    before = len(ur.moves())
    cycle.station.capture_from(camera_at[1])
    commands = [m["command"] for m in ur.moves()[before:]]
    ur.close()
    return {"commands": commands, "touches": list(twin.request("truth")["collisions"])}


def main() -> int:
    assert private(), "run me inside unshare -n"
    with simulator("cell", "--speedup", "10", "--pallet", "1:s6-xlarge", "--seed", "25"):
        config = load_cell(ROOT / "config" / "cell-twin.yaml")
        assert config.file.straightening.enabled  # the pushes exercised too
        twin = SimulatorControl(HOST, TWIN_CONTROL_PORT)
        on_pallet = len(twin.request("truth")["wickets"])
        robot = URRobot("127.0.0.1")
        robot.connect()
        camera = GigECamera("127.0.0.1", packet_size=8192)
        camera.open()
        plc = plc_of(config)  # the line around the cycle: its zones, its conveyor and the holders it sets
        plc.set_status(zones=ZONE_PALLET_CLEAR | ZONE_CONVEYOR_CLEAR)  # the arm starts clear of both
        plc.start()
        axis = axis_of(config)  # the gripper cell.yaml names: the twin's pitch axis
        assert axis is not None
        axis.connect()
        try:
            kept: list[str] = []
            zones = ToldZones(plc, 30.0)
            cycle = PickCycle(config, robot, camera, keep=lambda shot: kept.append(shot.name), zones=zones, axis=axis)
            zones.motion = cycle.motion
            cycle.fingers.ready()  # enabled and homed, as at Reset
            configure_camera(camera, config)
            overview = cycle.overview(LAYER_TOP_MM)
            found, overview_captures, overview_shots = overview.found, cycle.station.captures, list(kept)
            results = [cycle.pick(f).as_record() for f in found]
            truth = twin.request("truth")
            swing = wall_swing(cycle, robot, twin)
        finally:
            axis.close()
            plc.close()
            camera.close()
            robot.close()
        twin.close()
    print(
        json.dumps(
            {
                "on_pallet": on_pallet,
                "found": len(found),
                "overview_captures": overview_captures,
                "overview_shots": overview_shots,
                "overview_planned": len(config.overview_plan.centres_mm),
                "overview_skipped": [str(r.outcome) for r in overview.skipped],
                "results": results,
                "truth": {
                    k: truth[k] for k in ("deliveries", "drops", "grips", "collisions", "zone_violations", "pushes")
                },
                "wall_swing": swing,
                "pallet_left_at_z_mm": zones.left_at_z_mm,
                "transit_z_mm": config.file.pallet.transit_z_mm,
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
