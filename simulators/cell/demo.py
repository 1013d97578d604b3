"""`wicket-cell demo`: the cell controller empties a simulated pallet on the digital twin.

The twin (UR, PLC and GigE camera simulators on one world) and the controller run in a private
network namespace; the PLC's operator sends Reset and Start; the controller works until Complete.
The summary says what the twin judged, not what the cell believed.
"""

from __future__ import annotations

import argparse
import re
import time
from collections import Counter
from pathlib import Path

import numpy as np

from simulators import netns

TWIN_CONFIG = Path(__file__).resolve().parents[2] / "config" / "cell-twin.yaml"
EXPOSURE_S, TRANSFER_S = 0.020, 0.016  # per capture: the real camera's exposure and a 1 Gbit/s frame transfer


def main(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--pallet", default="1:s2-small", help="LAYERS or LAYERS:RECIPE[,RECIPE...] (as sim cell)")
    parser.add_argument("--speedup", type=float, default=10.0, help="simulated motion runs this much faster than real time")
    parser.add_argument("--timeout-s", type=float, default=1800.0)
    args = parser.parse_args(argv)
    if not netns.private():
        why = netns.available()
        if why:
            parser.error(f"the twin needs a private network namespace: {why}")
        return netns.rerun_privately(["demo", *argv])
    from cell.config import load_cell
    from cell.controller import CellController
    from simulators.control import SimulatorControl
    from simulators.process import simulator
    from simulators.ur.control import URControl
    from vision.plc_interface import State

    started = time.monotonic()
    print(f"digital twin: pallet {args.pallet}, seed {args.seed}, motion {args.speedup:g}x real time", flush=True)
    with simulator("cell", "--seed", str(args.seed), "--pallet", args.pallet, "--speedup", str(args.speedup)):
        plc, twin, robot = SimulatorControl("127.0.0.1", 5502), SimulatorControl("127.0.0.1", 5600), URControl("127.0.0.1")
        on_pallet = len(twin.request("truth")["wickets"])
        controller = CellController(load_cell(TWIN_CONFIG))
        controller.open()
        try:
            plc.request("command", name="Reset")
            _wait(lambda: plc.state()["cell"]["state"] == State.IDLE, 120.0, "Idle")
            plc.request("command", name="Start")
            print("Reset and Start sent through the PLC; working ...", flush=True)
            _wait(lambda: plc.state()["cell"]["state"] in (State.COMPLETE, State.HELD, State.ABORTED), args.timeout_s, "the end")
            end_state = State(plc.state()["cell"]["state"]).name
        finally:
            controller.close()
        truth, moves = twin.request("truth"), robot.moves()
    results = controller.results
    delivered = len(truth["deliveries"])
    reasons = [r.outcome.removeprefix("skipped: ") for r in results if r.outcome.startswith("skipped")]
    skipped = Counter(re.sub(r"\d+(\.\d+)?", "#", reason) for reason in reasons)  # one line per kind of reason
    captures = sum(r.captures for r in results)
    motion_s = sum(m["sim_s"] or 0.0 for m in moves)
    print(f"\nend state {end_state}; {on_pallet} wickets on the pallet")
    print(f"delivered (as the twin judged): {delivered}; dropped: {len(truth['drops'])}; touches: {len(truth['collisions'])}")
    for kind, count in skipped.most_common():
        example = next(r for r in reasons if re.sub(r"\d+(\.\d+)?", "#", r) == kind)
        print(f"skipped {count}: {kind.replace('#', 'N')} (e.g. {example})")
    print(f"captures: {captures} close-ups for {len(results)} wickets ({captures / max(len(results), 1):.1f} each) "
          f"plus the overview shots")
    errors = np.array([e for g in truth["grips"] for e in g["errors_mm"] if e is not None])
    if len(errors):
        print("grip error against the truth, per finger, tool frame (mm): "
              + ", ".join(f"{axis} max {np.max(np.abs(errors[:, k])):.2f}" for k, axis in enumerate("xyz")))
    if delivered:
        cycle = (motion_s + controller.vision_s + captures * (EXPOSURE_S + TRANSFER_S)) / delivered
        print(f"cycle time per delivered wicket: {cycle:.1f} s: all motion at real speed ({motion_s / delivered:.1f} s, the "
              f"skipped wickets' close-ups included), vision {controller.vision_s / delivered:.2f} s, exposure and transfer "
              f"modelled")
    print(f"wall time: {time.monotonic() - started:.0f} s")
    return 0 if end_state == "COMPLETE" else 1


def _wait(condition, timeout_s: float, what: str) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError(f"the cell did not reach {what} in {timeout_s:g} s")
        time.sleep(0.2)
