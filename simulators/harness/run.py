"""One pallet on the digital twin, worked by the cell controller from Reset to its end state, with
what the twin judged and the cycle-time account (`wicket-cell demo` and `wicket-cell bench cell`).

The twin and the controller must run inside a private network namespace (the camera is GigE).
The cycle time is the motion at real speed (the UR simulator's profiles, whatever the speed-up),
plus the vision's computation, plus a modelled exposure and transfer per capture and the gripper's
finger time per closing and opening; never the renderer's time.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cell.captures import Keep
from cell.results import DELIVERED, PickResult
from simulators.cell.twin import HOST, PLC_CONTROL_PORT, TWIN_CONTROL_PORT
from simulators.ur.fingers import FINGER_DELAY_S
from vision.config import SHIPPED_CONFIG
from vision.grip import fit_grip

TWIN_CONFIG = SHIPPED_CONFIG / "cell-twin.yaml"
EXPOSURE_S, TRANSFER_S = 0.020, 0.016  # per capture: the real camera's exposure and a 1 Gbit/s frame transfer
END_STATES = ("COMPLETE", "HELD", "ABORTED", "SUSPENDED", "STOPPED")


@dataclass
class PalletRun:
    seed: int
    pallet: str
    end_state: str
    at_start: dict  # the twin's truth before the first move
    at_end: dict
    results: list[PickResult]
    moves: list[dict]
    vision_s: float
    captures: int  # every capture, the overview shots and the calibration check's included
    wall_s: float
    planned_tolerances: tuple[float, float]  # the cell's capture (mm) and axis (deg) tolerances less its margins
    # how well the devices and the cell kept their real-time duties (realtime_figures): from Start on,
    # the PLC's since the cell connected
    realtime: dict

    @property
    def delivered(self) -> int:
        return len(self.at_end["deliveries"])

    @property
    def missed(self) -> list[dict]:
        """Wickets a gripper pose could take that are still on the pallet (or fell off it)."""
        lost = [d for d in self.at_end["drops"] if not d.get("on_pallet")]
        return [w for w in self.at_end["wickets"] if not w["not_takeable"]] + lost

    @property
    def takeable(self) -> int:
        return self.delivered + len(self.missed)

    @property
    def missed_within_margin(self) -> int:
        """Missed wickets that the true pins put within the margin the cell keeps off the tolerances:
        takeable, but not surely enough for the cell to plan a grip."""

        def planned_takes(wicket: dict) -> bool:
            a, b = wicket["pins"]
            return fit_grip(
                a["grip_point_mm"],
                a["axis"],
                b["grip_point_mm"],
                b["axis"],
                wicket["finger_spacing_mm"],
                *self.planned_tolerances,
            ).takes

        return sum(
            1 for w in self.missed if "pins" in w and not planned_takes(w)
        )  # a wicket lost off the pallet has no pins

    @property
    def single_pin_grips(self) -> int:
        return sum(1 for g in self.at_end["grips"] if sum(g["held"]) == 1)

    @property
    def empty_grips(self) -> int:
        return sum(1 for g in self.at_end["grips"] if sum(g["held"]) == 0)

    def _account_s(self, moves: list[dict], vision_s: float, captures: int, closings: int) -> float:
        motion = sum(m["sim_s"] or 0.0 for m in moves)
        return motion + vision_s + captures * (EXPOSURE_S + TRANSFER_S) + 2 * closings * FINGER_DELAY_S

    @property
    def cycle_s(self) -> float | None:
        """All the pallet's time (skipped wickets and overview shots included) per delivered wicket."""
        if not self.delivered:
            return None
        return self._account_s(self.moves, self.vision_s, self.captures, len(self.at_end["grips"])) / self.delivered

    def pick_cycles_s(self) -> list[float]:
        """Each delivered wicket's own cycle: from its first close-up to the tool back at transit height."""
        return [
            self._account_s(
                [m for m in self.moves if r.started_s <= m["started_wall"] <= r.ended_s],
                r.vision_s,
                r.captures,
                r.grip_attempts,
            )
            for r in self.results
            if r.outcome == DELIVERED
        ]

    def grip_errors_mm(self) -> np.ndarray:
        """The true error of every finger that held a pin, tool frame (n x 3)."""
        errors = [e for g in self.at_end["grips"] if g["wicket"] is not None for e in g["errors_mm"]]
        return np.array(errors).reshape(-1, 3)

    def captures_per_wicket(self) -> float:
        """All captures (overview shots included) per wicket the cell dealt with."""
        return self.captures / max(len(self.results), 1)


def run_pallet(
    seed: int, pallet: str, speedup: float, timeout_s: float, config: Path = TWIN_CONFIG, keep: Keep | None = None
) -> PalletRun:
    """Start the twin with this pallet and the controller on `config`; Reset and Start through the PLC
    simulator; wait for an end state."""
    from cell.config import load_cell
    from cell.controller import CellController
    from cell.devices import devices_of
    from drivers.plc_interface import State
    from simulators.control import SimulatorControl
    from simulators.process import simulator, wait_until
    from simulators.ur.control import URControl

    started = time.monotonic()
    cell_config = load_cell(config)
    with simulator("cell", "--seed", str(seed), "--pallet", pallet, "--speedup", str(speedup)):
        plc, twin, robot = (
            SimulatorControl(HOST, PLC_CONTROL_PORT),
            SimulatorControl(HOST, TWIN_CONTROL_PORT),
            URControl("127.0.0.1"),
        )
        at_start = twin.request("truth")
        controller = CellController(cell_config, devices_of(cell_config), keep)
        controller.open()
        try:
            plc.request("command", name="Reset")
            wait_until(lambda: plc.state()["cell"]["state"] in (State.IDLE, State.ABORTED), 120.0, "Idle")
            robot.timing(restart=True)
            if plc.state()["cell"]["state"] == State.IDLE:
                plc.request("command", name="Start")
                wait_until(lambda: State(plc.state()["cell"]["state"]).name in END_STATES, timeout_s, "an end state")
            end_state = State(plc.state()["cell"]["state"]).name
            realtime = realtime_figures(robot.timing(), plc.state()["cell_heartbeat"], controller.camera.statistics())
        finally:
            controller.close()
        at_end, moves = twin.request("truth"), robot.moves()
        for control in (plc, twin, robot):
            control.close()
    return PalletRun(
        seed,
        pallet,
        end_state,
        at_start,
        at_end,
        list(controller.results),
        moves,
        controller.cycle.station.vision_s,
        controller.cycle.station.captures,
        time.monotonic() - started,
        cell_config.file.gripper.planned_tolerances,
        realtime,
    )


def realtime_figures(ur_timing: dict, cell_heartbeat: dict, camera: dict) -> dict:
    """The worst gaps of the twin's UR controller (its 2 ms cycle, its RTDE stream), of the cell's kicks
    of the RTDE watchdog and of its heartbeat at the PLC; and how often the cell had to take the
    camera back or saw a trigger unacknowledged."""
    return {
        "ur_cycles": ur_timing["cycles"],
        "ur_cycle_s": ur_timing["cycle_s"],
        "ur_cycle_gap_max_s": ur_timing["cycle_gap_max_s"],
        "ur_cycle_work_max_s": ur_timing["cycle_work_max_s"],
        "rtde_packets": ur_timing["packets"],
        "rtde_period_s": ur_timing["packet_period_s"],
        "rtde_packet_gap_max_s": ur_timing["packet_gap_max_s"],
        "watchdog_feeds": ur_timing["kicks"],
        "watchdog_period_s": ur_timing["watchdog_period_s"],
        "watchdog_feed_gap_max_s": ur_timing["kick_gap_max_s"],
        "cell_heartbeats": cell_heartbeat["beats"],
        "cell_heartbeat_gap_max_s": cell_heartbeat["gap_max_s"],
        "camera_control_regained": camera["control_regained"],
        "camera_late_triggers": camera["late_triggers"],
        "camera_timeouts": camera["timeouts"],
    }
