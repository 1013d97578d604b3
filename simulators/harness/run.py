"""One pallet on the digital twin, worked by the cell controller from Reset to its end state, with
what the twin judged and the cycle-time account (`wicket-cell demo` and `wicket-cell bench cell`).

The twin and the controller must run inside a private network namespace (the camera is GigE).
The cycle time runs from one wicket's release on the holders to the next's, every wait included
(the line's, the links', the vision's, skipped wickets and overview shots), with two corrections for
what only a twin does: the arm's moves count at their simulated duration, whatever the speed-up, and
each frame's render counts as a real camera's exposure and transfer.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from cell.captures import Keep
from cell.results import PickResult, delivered_on, left_behind
from simulators import progress
from simulators.cell.twin import HOST, PLC_CONTROL_PORT, TWIN_CONTROL_PORT
from vision.config import SHIPPED_CONFIG, SHIPPED_RECIPES
from vision.grip import fit_grip

if TYPE_CHECKING:
    from cell.config import CellConfig
    from cell.devices import Devices
    from cell.images import ImageFolder

TWIN_CONFIG = SHIPPED_CONFIG / "cell-twin.yaml"


def twin_config_with(
    path: Path,
    sections: dict[str, dict],
    top: dict[str, object] | None = None,
    without: tuple[tuple[str, str], ...] = (),
) -> Path:
    """The twin's cell.yaml with these keys changed (section -> {key: value}, and top-level keys) and the
    (section, key) pairs `without` left out, written to `path` with the paths of its files made absolute
    (so it reads the same from anywhere)."""
    data = yaml.safe_load(TWIN_CONFIG.read_text())
    for key in ("camera_file", "hand_eye_file", "recipes"):
        data[key] = str((TWIN_CONFIG.parent / data[key]).resolve())
    for section, keys in sections.items():
        data[section] = {**(data.get(section) or {}), **keys}
    for section, key in without:
        data[section].pop(key)
    data.update(top or {})
    path.write_text(yaml.safe_dump(data))
    return path


def twin_variant(
    folder: Path, fixed_fingers: bool = False, no_straightening: bool = False, recipes: Path | None = None
) -> Path:
    """The twin's cell.yaml, as asked with fixed fingers (a gripper without its pitch axis, the fingers set
    for each wicket type at changeover, `sim cell --fixed-fingers`: what the axis is measured against),
    without straightening (leaning pins left as they lean: what straightening is measured against,
    docs/straightening.md) and with another folder of `recipes` (a taught one against a hand-written one),
    written to `folder`."""
    name = f"cell{'-fixed-fingers' if fixed_fingers else ''}{'-no-straightening' if no_straightening else ''}.yaml"
    return twin_config_with(
        folder / name,
        {"straightening": {"enabled": False}} if no_straightening else {},
        top={"recipes": str(recipes.resolve())} if recipes is not None else None,
        without=(("devices", "pitch_axis"),) if fixed_fingers else (),
    )


EXPOSURE_S, TRANSFER_S = 0.020, 0.016  # per capture: the real camera's exposure and a 1 Gbit/s frame transfer
GRIP_MATCH_MM = 20.0  # a twin's grip belongs to the cell's result planned within this of where the fingers closed
SAME_WICKET_MM = 40.0  # the held wicket's marker this near the cell's measured marker: the wicket it meant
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
    # the PLC's since the cell connected; none in the in-process tier
    realtime: dict
    plc_cell: dict  # the cell's words at the PLC at the end (pallet_status, wickets_left, alarm, ...)
    next_pallet: dict | None = None  # the pallet the line brought after it, asking for a recipe (next_asking_for)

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
        return sum(
            1 for w in self.missed if "pins" in w and not takes_as_planned(w, self.planned_tolerances)
        )  # a wicket lost off the pallet has no pins

    @property
    def single_pin_grips(self) -> int:
        return sum(1 for g in self.at_end["grips"] if sum(g["held"]) == 1)

    @property
    def empty_grips(self) -> int:
        return sum(1 for g in self.at_end["grips"] if sum(g["held"]) == 0)

    def wrong_wicket_grips(self) -> list[dict]:
        """Grips that took a wicket other than the one the cell measured: the held wicket's true marker is
        not where the cell's result of that grip (the one planned at that gripping point) saw its marker.
        A grip no result planned counts too: the cell took something it did not account for."""
        wrong = []
        for grip in self.at_end["grips"]:
            if grip.get("marker_mm") is None:
                continue
            planned = self._planned(grip)
            if planned is None or planned.marker_mm is None:
                wrong.append({"grip": grip, "why": "no result of the cell planned this grip"})
            elif np.linalg.norm(np.asarray(planned.marker_mm)[:2] - np.asarray(grip["marker_mm"])[:2]) > SAME_WICKET_MM:
                wrong.append(
                    {"grip": grip, "why": f"the cell measured the wicket at {np.round(planned.marker_mm).tolist()}"}
                )
        return wrong

    def _planned(self, grip: dict) -> PickResult | None:
        """The cell's result whose grip was planned where the twin saw the fingers close (within GRIP_MATCH_MM)."""
        at = np.asarray(grip["tcp_mm"])
        planned = [r for r in self.results if r.grip_mm is not None]
        nearest = min(planned, key=lambda r: float(np.linalg.norm(np.asarray(r.grip_mm) - at)), default=None)
        if nearest is None or np.linalg.norm(np.asarray(nearest.grip_mm) - at) > GRIP_MATCH_MM:
            return None
        return nearest

    def release_cycles_s(self) -> list[float]:
        """Each interval from one delivered wicket's release to the next's, on the line's clock: the wall
        time between the two, the moves counted at their simulated duration instead of the time the
        speed-up gave them, and every render in it counted as a real camera's frame (exposure, transfer)."""
        releases = sorted(d["wall_s"] for d in self.at_end["deliveries"])
        renders = self.at_end["renders"]
        cycles = []
        for start, end in itertools.pairwise(releases):
            cycle = end - start
            for move in self.moves:
                shown = _overlap(move["started_wall"], move["started_wall"] + (move["wall_s"] or 0.0), start, end)
                if shown and move["wall_s"]:
                    cycle += shown / move["wall_s"] * (move["sim_s"] or 0.0) - shown
            for began, ended in renders:
                shown = _overlap(began, ended, start, end)
                cycle -= shown
                if shown:
                    cycle += (EXPOSURE_S + TRANSFER_S) * shown / max(ended - began, 1e-9)
            cycles.append(cycle)
        return cycles

    def grip_deviations_mm(self) -> np.ndarray:
        """Each finger of each closing: how far its true offset to the pin is from the offset the cell planned
        for that grip (tool frame, n x 3); what the cell's measurement, calibration and motion together
        are off by, which its grip margin must cover."""
        rows = []
        for grip in self.at_end["grips"]:
            planned = self._planned(grip)
            if planned is None or planned.planned_error_mm is None:
                continue
            offset = np.asarray(planned.planned_error_mm)
            rows += [np.asarray(grip["errors_mm"][0]) - offset, np.asarray(grip["errors_mm"][1]) + offset]
        return np.array(rows).reshape(-1, 3)

    def grip_errors_mm(self) -> np.ndarray:
        """The true error of every finger that held a pin, tool frame (n x 3)."""
        errors = [e for g in self.at_end["grips"] if g["wicket"] is not None for e in g["errors_mm"]]
        return np.array(errors).reshape(-1, 3)

    def captures_per_wicket(self) -> float:
        """All captures (overview shots included) per wicket the cell dealt with."""
        return self.captures / max(len(self.results), 1)

    def captures_per_delivered(self) -> float | None:
        """All captures per wicket that reached the conveyor: what a delivered wicket cost in images."""
        return self.captures / self.delivered if self.delivered else None

    @property
    def sound(self) -> bool:
        """No touch and no zone bit that lied: the twin saw nothing a plant's safety would stop for."""
        return not self.at_end["collisions"] and not self.at_end["zone_violations"]


def takes_as_planned(wicket: dict, planned_tolerances: tuple[float, float]) -> bool:
    """Whether the cell would plan a grip on this wicket of the twin's truth, had it measured its pins
    exactly: within its tolerances less its margins (beyond them the cell skips it on purpose)."""
    a, b = wicket["pins"]
    spacing = wicket["finger_spacing_mm"]  # fixed fingers' spacing, or the pitch axis' travel
    return fit_grip(
        a["grip_point_mm"],
        a["axis"],
        b["grip_point_mm"],
        b["axis"],
        (spacing[0], spacing[1]) if isinstance(spacing, list) else spacing,
        *planned_tolerances,
    ).takes


def _overlap(a0: float, a1: float, b0: float, b1: float) -> float:
    return max(0.0, min(a1, b1) - max(a0, b0))


@contextmanager
def _twin(
    cell_config: CellConfig, seed: int, pallet: str, speedup: float, ideal: bool, in_process: bool, types: Path
) -> Iterator[tuple[Any, Any, Any, Devices]]:
    """The twin's PLC, truth and UR controls and the cell's devices over it: the socket twin
    (`sim cell`, in the private namespace this runs in) or, `in_process`, its models in this process; its
    pallets made of the wicket `types` (a folder of recipe YAMLs). Its gripper is the one cell.yaml names:
    a pitch axis, or fixed fingers."""
    from cell.devices import devices_of
    from simulators.cell.cli import pallet_spec
    from simulators.control import SimulatorControl
    from simulators.inprocess.cell import InProcessCell
    from simulators.process import simulator
    from simulators.ur.control import URControl
    from vision.config import load_recipes

    if in_process:
        recipes, layers = pallet_spec(pallet, list(load_recipes(types).recipes), 1)
        sim = InProcessCell(cell_config, recipes, seed, layers, speedup, ideal_world=ideal)
        sim.start()
        try:
            yield sim.plc, sim.twin, sim.ur, sim.devices
        finally:
            sim.close()
        return
    fixed = cell_config.file.devices.pitch_axis is None
    world = (["--ideal"] if ideal else []) + (["--fixed-fingers"] if fixed else [])
    with simulator(
        "cell", "--seed", str(seed), "--pallet", pallet, "--speedup", str(speedup), "--types", str(types), *world
    ):
        controls = SimulatorControl(HOST, PLC_CONTROL_PORT), SimulatorControl(HOST, TWIN_CONTROL_PORT), URControl(HOST)
        try:
            yield (*controls, devices_of(cell_config))
        finally:
            for control in controls:
                control.close()


def run_pallet(
    seed: int,
    pallet: str,
    speedup: float,
    timeout_s: float,
    config: Path = TWIN_CONFIG,
    keep: Keep | None = None,
    ideal: bool = False,
    images: ImageFolder | None = None,
    in_process: bool = False,
    next_asking_for: int | None = None,
    types: Path = SHIPPED_RECIPES,
) -> PalletRun:
    """Start the twin with this pallet (`ideal`: without commissioning errors; `in_process`: the twin's models
    in this process), its gripper the one `config` names, and the controller on `config`; Reset and Start
    through the PLC simulator; wait for an end state. `next_asking_for`: then the line asks for that recipe
    number and brings the next pallet, which Reset and Start work too (`PalletRun.next_pallet`). The pallets
    are made of the wicket `types` (the twin's truth; the cell knows only its cell.yaml's recipes)."""
    from cell.config import load_cell
    from cell.controller import CellController
    from drivers.plc_interface import State
    from simulators.process import wait_until

    started = time.monotonic()
    cell_config = load_cell(config)
    with _twin(cell_config, seed, pallet, speedup, ideal, in_process, types) as (plc, twin, robot, devices):
        at_start = twin.request("truth")
        controller = CellController(cell_config, devices, keep, images=images)
        controller.open()
        try:
            plc.request("command", name="Reset")
            wait_until(lambda: plc.state()["cell"]["state"] in (State.IDLE, State.ABORTED), 120.0, "Idle")
            robot.timing(restart=True)
            if plc.state()["cell"]["state"] == State.IDLE:
                plc.request("command", name="Start")
                wickets = len(at_start["wickets"])
                wait_until(lambda: _ended(plc, controller, wickets), timeout_s, "an end state")
            plc_cell = plc.state()["cell"]
            end_state = State(plc_cell["state"]).name
            realtime = (  # the in-process tier has no wires whose timing to judge
                {}
                if in_process
                else realtime_figures(robot.timing(), plc.state()["cell_heartbeat"], controller.camera.statistics())
            )
            at_end, moves, results = twin.request("truth"), robot.moves(), list(controller.results)
            vision_s, captures = controller.cycle.station.vision_s, controller.cycle.station.captures
            next_pallet = (
                _next_pallet(plc, twin, controller, next_asking_for, timeout_s)
                if next_asking_for is not None and end_state == "COMPLETE"
                else None
            )
        finally:
            controller.close()
    return PalletRun(
        seed,
        pallet,
        end_state,
        at_start,
        at_end,
        results,
        moves,
        vision_s,
        captures,
        time.monotonic() - started,
        cell_config.file.gripper.planned_tolerances,
        realtime,
        plc_cell,
        next_pallet,
    )


def _ended(plc: Any, controller: Any, wickets: int) -> bool:
    """Whether the cell reached an end state; until then the progress line says how far the pallet is."""
    from drivers.plc_interface import State

    results = list(controller.results)
    delivered, left = delivered_on(results), len(left_behind(results))
    progress.detail(
        f"wickets: {delivered} delivered, {left} left on the pallet, {max(wickets - delivered - left, 0)} to go",
        (delivered + left) / max(wickets, 1),
    )
    return State(plc.state()["cell"]["state"]).name in END_STATES


def _next_pallet(plc: Any, twin: Any, controller: Any, number: int, timeout_s: float) -> dict:
    """The line asks for recipe `number` and brings the next pallet; Reset and Start from the PLC work it
    to an end state: what the cell did with it, its words at the PLC and its alarm's text."""
    from drivers.plc_interface import State
    from simulators.process import wait_until

    progress.doing(f"the next pallet, the line asking for recipe {number}")
    before, truth = len(controller.results), twin.request("truth")
    pallets, delivered = truth["pallets"], len(truth["deliveries"])
    plc.request("recipe", number=number)
    plc.request("pallet", action="arrive")
    wait_until(lambda: twin.request("truth")["pallets"] > pallets, 60.0, "the next pallet")
    plc.request("command", name="Reset")
    wait_until(lambda: plc.state()["cell"]["state"] in (State.IDLE, State.ABORTED), 120.0, "Idle")
    plc.request("command", name="Start")
    wait_until(lambda: State(plc.state()["cell"]["state"]).name in END_STATES, timeout_s, "an end state")
    cell, truth = plc.state()["cell"], twin.request("truth")
    return {
        "asked_for": number,
        "end_state": State(cell["state"]).name,
        "plc_cell": cell,
        "alarm_text": controller.unit.alarm_text,
        "results": [r.as_record() for r in list(controller.results)[before:]],
        "wickets": len(truth["wickets"]),  # on the pallet at the end
        "delivered": len(truth["deliveries"]) - delivered,
    }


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
