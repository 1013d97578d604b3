"""The cell's policies on the digital twin, run by tests/test_policies.py and tests/test_policies_line.py.

Each scenario starts a fresh twin with a small pallet (three wide wickets, two of them takeable),
injects one fault through a simulator's control requests at a known moment, and drives the cell
through the PLC simulator's operator commands as a line would: what the PLC saw (states, alarm,
command answers) and what the twin judged come back as one JSON object per scenario.

Two tiers run the same scenarios: the socket twin (`wicket-cell sim cell`, its devices' real
protocols, inside a private network namespace), and with `--in-process` the twin's models in this
process (simulators/inprocess/), in seconds and without a network.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import sys
import tempfile
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from cell.config import load_cell
from cell.controller import CellController
from cell.devices import devices_of
from drivers.plc_interface import State
from simulators.cell.cli import pallet_spec
from simulators.cell.twin import HOST, PLC_CONTROL_PORT, TWIN_CONTROL_PORT
from simulators.control import SimulatorControl
from simulators.inprocess.cell import InProcessCell
from simulators.netns import private
from simulators.process import simulator, wait_until
from simulators.ur.control import DirectURControl, URControl
from tests.sims import ROOT, twin_config
from vision.config import SHIPPED_RECIPES, load_recipes

SEED, PALLET, SPEEDUP = "24", "1:s6-xlarge", 20.0
# what the cell delivers of that pallet's three wickets with no fault (`wicket-cell bench cell --seeds 24
# --pallet 1:s6-xlarge`): a fault it recovers from costs none of them
DELIVERED = 3
TWIN = ROOT / "config" / "cell-twin.yaml"


class Cell:
    """The twin and the controller as the test drives them: through the PLC's operator, as a line would."""

    def __init__(
        self, controller: CellController, plc: SimulatorControl, twin: SimulatorControl, ur: URControl | DirectURControl
    ) -> None:
        self.controller = controller
        self.plc, self.twin, self.ur = plc, twin, ur
        self.seen: list[tuple[str, int]] = []  # (state, alarm) as the PLC saw them, each change once

    def words(self) -> dict[str, Any]:
        cell = self.plc.state()["cell"]
        now = (State(cell["state"]).name, int(cell["alarm"]))
        if not self.seen or self.seen[-1] != now:
            self.seen.append(now)
        return cell

    def command(self, name: str) -> int:
        """Send an operator command; the cell's answer (0 accepted, 1 refused)."""
        seq = self.plc.request("command", name=name)["command_seq"]
        wait_until(lambda: self.words()["command_ack_seq"] == seq, timeout_s=10.0, what=f"the answer to {name}")
        return int(self.words()["command_result"])

    def wait(self, *states: State, timeout_s: float = 240.0) -> str:
        wait_until(
            lambda: self.words()["state"] in states, timeout_s=timeout_s, what=" or ".join(s.name for s in states)
        )
        return State(self.words()["state"]).name

    def reset_and_start(self) -> None:
        assert self.command("Reset") == 0
        self.reset_done()
        assert self.command("Start") == 0
        self.wait(State.EXECUTE, State.SUSPENDED, State.HELD, State.COMPLETE)

    def reset_done(self) -> None:
        """Idle after a Reset; a Reset that aborted says so at once, with its alarm, rather than at the timeout."""
        reached = self.wait(State.IDLE, State.ABORTED)
        assert reached == "IDLE", (
            f"Reset ended {reached} with alarm {self.words()['alarm']}; "
            f"the UR simulator's last events: {self.ur.state()['events'][-6:]}"
        )

    def report(self, **extra: Any) -> dict[str, Any]:
        truth = self.twin.request("truth")
        return {
            "seen": self.seen,
            "history": [s.name for s in self.controller.unit.history],
            "results": [r.as_record() for r in self.controller.results],
            "deliveries": len(truth["deliveries"]),
            "drops": len(truth["drops"]),
            "collisions": truth["collisions"],
            "left": len(truth["wickets"]),  # still on the pallet
            "grips": [g["held"] for g in truth["grips"]],
            **extra,
        }


def config(folder: Path, name: str = "cell.yaml", hand_eye_shift_mm: float = 0.0, **changes: Any) -> Path:
    """The twin's cell.yaml with these changes (dotted keys), its hand-eye shifted along the flange's x."""
    T_tool_camera = None
    if hand_eye_shift_mm:
        T_tool_camera = load_cell(TWIN).T_tool_camera.copy()
        T_tool_camera[0, 3] += hand_eye_shift_mm
    return twin_config(folder, name, T_tool_camera, **changes)


IN_PROCESS = "--in-process"
WORKERS = "--workers="  # how many in-process scenarios at a time (default 2)
# In the suite the in-process scenarios run one at a time beside the socket twin's (docs/testing.md), a
# few niceness steps after them, so that they take the cores the socket twin's real-time duties leave.
IN_PROCESS_NICENESS = 5
TIER = {"in_process": False}  # set by main: the tier the scenarios run on


@contextmanager
def twin(cell_yaml: Path) -> Iterator[Cell]:
    config = load_cell(cell_yaml)
    if TIER["in_process"]:
        recipes, layers = pallet_spec(PALLET, list(load_recipes(SHIPPED_RECIPES).recipes), 1)
        sim = InProcessCell(config, recipes, int(SEED), layers, SPEEDUP)
        sim.start()
        try:
            with _working(CellController(config, sim.devices), sim.plc, sim.twin, sim.ur) as cell:
                yield cell
        finally:
            sim.close()
        return
    with simulator("cell", "--seed", SEED, "--pallet", PALLET, "--speedup", str(SPEEDUP)):
        plc, truth, ur = (
            SimulatorControl(HOST, PLC_CONTROL_PORT),
            SimulatorControl(HOST, TWIN_CONTROL_PORT),
            URControl(HOST),
        )
        try:
            with _working(CellController(config, devices_of(config)), plc, truth, ur) as cell:
                yield cell
        finally:
            for control in (plc, truth, ur):
                control.close()


@contextmanager
def _working(
    controller: CellController, plc: SimulatorControl, truth: SimulatorControl, ur: URControl | DirectURControl
) -> Iterator[Cell]:
    controller.open()
    try:
        yield Cell(controller, plc, truth, ur)
    finally:
        controller.close()


def grip_retried(folder: Path) -> dict:
    """The finger sensors report nothing on the first closing: let go, measure again, grip again."""
    with twin(config(folder)) as cell:
        cell.twin.request("dead_fingers", closings=1)
        cell.reset_and_start()
        end = cell.wait(State.COMPLETE, State.HELD)
        return cell.report(end=end)


def grip_held(folder: Path) -> dict:
    """Both closings of one wicket unverified: Held with the grip alarm; Unhold carries on."""
    with twin(config(folder)) as cell:
        cell.twin.request("dead_fingers", closings=2)
        cell.reset_and_start()
        held = cell.wait(State.HELD, State.COMPLETE)
        alarm = cell.words()["alarm"]
        assert cell.command("Unhold") == 0
        end = cell.wait(State.COMPLETE, State.HELD)
        return cell.report(held=held, alarm=alarm, end=end, alarm_after=cell.words()["alarm"])


def protective_stop(folder: Path) -> dict:
    """A protective stop halfway through a move: Held; Unhold unlocks it (the recovery ladder) and carries on."""
    with twin(config(folder)) as cell:
        cell.reset_and_start()
        cell.ur.fault("protective_stop", at_fraction=0.5)
        held = cell.wait(State.HELD, State.COMPLETE)
        alarm = cell.words()["alarm"]
        assert cell.command("Unhold") == 0
        end = cell.wait(State.COMPLETE, State.HELD, timeout_s=300.0)
        return cell.report(held=held, alarm=alarm, end=end)


def emergency_stop(folder: Path) -> dict:
    """An e-stop: Aborted; Clear is no use until a person releases it; then Clear, Reset, Start to Complete."""
    with twin(config(folder)) as cell:
        cell.reset_and_start()
        cell.ur.fault("emergency_stop")
        aborted = cell.wait(State.ABORTED, State.HELD, State.COMPLETE)
        alarm = cell.words()["alarm"]
        cell.command("Clear")
        while_pressed = cell.wait(State.ABORTED, State.STOPPED)
        cell.ur.request("release_emergency_stop")
        assert cell.command("Clear") == 0
        cleared = cell.wait(State.STOPPED, State.ABORTED)
        cell.reset_and_start()
        end = cell.wait(State.COMPLETE, State.HELD, State.ABORTED)
        return cell.report(aborted=aborted, alarm=alarm, while_pressed=while_pressed, cleared=cleared, end=end)


def heartbeat_lost(folder: Path) -> dict:
    """The PLC's heartbeat freezes: Aborted with its alarm; once it beats again, Clear and Reset."""
    with twin(config(folder)) as cell:
        cell.reset_and_start()
        cell.plc.fault("frozen_heartbeat", on=True)
        aborted = cell.wait(State.ABORTED, State.COMPLETE)
        alarm = cell.words()["alarm"]
        cell.plc.fault("clear")
        assert cell.command("Clear") == 0
        cleared = cell.wait(State.STOPPED, State.ABORTED)
        assert cell.command("Reset") == 0
        reset = cell.wait(State.IDLE, State.ABORTED)
        return cell.report(aborted=aborted, alarm=alarm, cleared=cleared, reset=reset)


def conveyor_not_ready(folder: Path) -> dict:
    """The conveyor stopped downstream stays not ready: Suspended with a wicket in the gripper; running again,
    the cell goes on. (A conveyor_ready word preset to 0 would not do: the holders' changeover for the first
    wicket sets it again after 1 s, a race with the cell's 1 s wait that a loaded machine lost.)"""
    with twin(config(folder, tolerances__line_wait_s=1.0)) as cell:
        cell.plc.request("fault", name="conveyor_stopped")
        cell.reset_and_start()
        suspended = cell.wait(State.SUSPENDED, State.COMPLETE, State.HELD)
        alarm = cell.words()["alarm"]
        carrying = cell.controller.cycle.carrying is not None
        payload_carrying = cell.ur.state()["payload_kg"]
        cell.plc.request("fault", name="conveyor_stopped", on=False)
        end = cell.wait(State.COMPLETE, State.HELD)
        return cell.report(
            suspended=suspended,
            alarm=alarm,
            carrying=carrying,
            end=end,
            payload_carrying=payload_carrying,
            payload_end=cell.ur.state()["payload_kg"],
        )


def pallet_gone(folder: Path) -> dict:
    """No pallet in place at Start: Suspended with its alarm; a pallet in place again, the cell goes on."""
    with twin(config(folder, tolerances__line_wait_s=1.0)) as cell:
        assert cell.command("Reset") == 0
        cell.reset_done()
        cell.plc.request("preset", name="pallet_present", value=0)
        assert cell.command("Start") == 0
        suspended = cell.wait(State.SUSPENDED, State.COMPLETE, State.HELD)
        alarm = cell.words()["alarm"]
        cell.plc.request("preset", name="pallet_present", value=1)
        end = cell.wait(State.COMPLETE, State.HELD)
        return cell.report(suspended=suspended, alarm=alarm, end=end)


def camera_timeout(folder: Path) -> dict:
    """Every frame loses its packets: the capture is retried, then Held; frames whole again, Unhold goes on."""
    with twin(config(folder)) as cell:  # the twin's own capture timeout: its frames take a render to come
        cell.reset_and_start()
        cell.twin.request("camera_loss", ratio=1.0)
        held = cell.wait(State.HELD, State.COMPLETE)
        alarm = cell.words()["alarm"]
        cell.twin.request("camera_loss", ratio=0.0)
        assert cell.command("Unhold") == 0
        end = cell.wait(State.COMPLETE, State.HELD)
        return cell.report(held=held, alarm=alarm, end=end)


def calibration_off(folder: Path) -> dict:
    """A hand-eye transform 5 mm off: Reset refuses Production (Aborted, alarm); Maintenance resets with it."""
    with twin(config(folder, hand_eye_shift_mm=5.0)) as cell:
        assert cell.command("Reset") == 0
        production = cell.wait(State.ABORTED, State.IDLE)
        alarm = cell.words()["alarm"]
        error_mm = cell.controller.reference.error_mm
        assert cell.command("Clear") == 0
        cell.wait(State.STOPPED)
        cell.plc.request("mode", name="Maintenance")
        wait_until(lambda: cell.words()["mode"] == 2, timeout_s=10.0, what="Maintenance")
        assert cell.command("Reset") == 0
        maintenance = cell.wait(State.IDLE, State.ABORTED)
        return cell.report(production=production, alarm=alarm, error_mm=error_mm, maintenance=maintenance)


def commands_refused(folder: Path) -> dict:
    """Commands the state does not allow are answered 1 (refused) and change nothing."""
    with twin(config(folder)) as cell:
        answers = {
            "Unhold in Stopped": cell.command("Unhold"),
            "Start in Stopped": cell.command("Start"),
            "Clear in Stopped": cell.command("Clear"),
        }
        state_after = State(cell.words()["state"]).name
        answers["Reset in Stopped"] = cell.command("Reset")
        cell.reset_done()
        answers["Reset in Idle"] = cell.command("Reset")
        answers["Unsuspend in Idle"] = cell.command("Unsuspend")
        return cell.report(answers=answers, state_after=state_after)


def marker_unreadable(folder: Path, policy: str) -> dict:
    """A marker that names no known type lies on the pallet: skipped with its reason, or (policy hold) Held."""
    with twin(config(folder, f"cell-{policy}.yaml", policies__marker_unreadable=policy)) as cell:
        wicket = cell.twin.request("truth")["wickets"][0]
        T = np.array(wicket["T_pallet_marker"])
        cell.twin.request("foreign_marker", at_mm=(T[:3, 3] + 150.0 * T[:3, 1] + [0.0, 0.0, 1.0]).tolist(), id=200)
        cell.reset_and_start()
        end = cell.wait(State.COMPLETE, State.HELD)
        return cell.report(end=end, alarm=cell.words()["alarm"])


def modes(folder: Path) -> dict:
    """Manual moves nothing (Start runs to Complete without a move); Maintenance picks one wicket per Start."""
    with twin(config(folder)) as cell:
        cell.plc.request("mode", name="Manual")
        wait_until(lambda: cell.words()["mode"] == 3, timeout_s=10.0, what="Manual")
        moves_before = len(cell.ur.moves())
        cell.reset_and_start()
        manual = cell.wait(State.COMPLETE)
        manual_moves = len(cell.ur.moves()) - moves_before
        cell.plc.request("mode", name="Maintenance")
        wait_until(lambda: cell.words()["mode"] == 2, timeout_s=10.0, what="Maintenance")
        cell.reset_and_start()
        maintenance = cell.wait(State.COMPLETE)
        delivered_one_start = len(cell.twin.request("truth")["deliveries"])
        return cell.report(
            manual=manual, manual_moves=manual_moves, maintenance=maintenance, delivered_one_start=delivered_one_start
        )


SCENARIOS: dict[str, Callable[[Path], dict]] = {
    "grip_retried": grip_retried,
    "grip_held": grip_held,
    "protective_stop": protective_stop,
    "emergency_stop": emergency_stop,
    "heartbeat_lost": heartbeat_lost,
    "conveyor_not_ready": conveyor_not_ready,
    "pallet_gone": pallet_gone,
    "camera_timeout": camera_timeout,
    "calibration_off": calibration_off,
    "commands_refused": commands_refused,
    "marker_skipped": lambda f: marker_unreadable(f, "skip"),
    "marker_held": lambda f: marker_unreadable(f, "hold"),
    "modes": modes,
}


DEVICE_SCENARIOS = (
    "grip_retried",
    "grip_held",
    "protective_stop",
    "emergency_stop",
    "camera_timeout",
    "calibration_off",
)
LINE_SCENARIOS = tuple(name for name in SCENARIOS if name not in DEVICE_SCENARIOS)


def scenario(seen: dict, name: str) -> dict:
    """What one scenario observed; a scenario that failed to run fails its test with its error."""
    observed = seen[name]
    assert "error" not in observed, observed.get("error")
    return observed


def skips(observed: dict) -> int:
    """How many wickets the cell skipped: each one left on the pallet must be one of them."""
    return sum(1 for r in observed["results"] if r["outcome"].startswith("skipped"))


def ended(observed: dict) -> str:
    """How a scenario ended, for an assertion's message: its last states with their alarms, the touches the
    twin saw, and the outcome of every wicket."""
    outcomes = [r["outcome"] for r in observed.get("results", [])]
    return f"ended {observed.get('seen', [])[-4:]}, touches {observed.get('collisions')}, outcomes {outcomes}"


def run(name: str, in_process: bool) -> dict:
    """One scenario, in a folder of its own; what it observed, or the error that stopped it (one scenario
    failing must not hide what the others saw)."""
    TIER["in_process"] = in_process
    with tempfile.TemporaryDirectory() as folder:
        try:
            return SCENARIOS[name](Path(folder))
        except Exception as error:
            return {"error": f"{type(error).__name__}: {error}"}


def main(arguments: list[str]) -> int:
    in_process = IN_PROCESS in arguments
    workers = int(next((a.removeprefix(WORKERS) for a in arguments if a.startswith(WORKERS)), "2"))
    names = [a for a in arguments if a != IN_PROCESS and not a.startswith(WORKERS)] or list(SCENARIOS)
    if in_process:  # the in-process cells share no port: several at a time, each in a process of its own
        with ProcessPoolExecutor(
            workers,
            multiprocessing.get_context("spawn"),
            initializer=os.nice,
            initargs=(IN_PROCESS_NICENESS,),
        ) as pool:
            observed = dict(zip(names, pool.map(run, names, [True] * len(names)), strict=True))
    else:
        assert private(), "run me inside unshare -n (or give --in-process)"
        observed = {name: run(name, False) for name in names}
    print(json.dumps({"scenarios": observed}, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
