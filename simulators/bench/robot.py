"""`wicket-cell bench robot`: command round trips through ur-rtde against the UR simulator.

A zero-length moveL (the whole script handshake: command, done, clear, ready) and a TCP pose read,
each through ur-rtde directly and through the cell's UR driver (its link process, async move and
polling). Without --host it starts a simulator of its own on a loopback address.
"""

from __future__ import annotations

import argparse
import json
from contextlib import nullcontext

from drivers.ur import URRobot
from simulators.bench.tables import markdown, timed
from simulators.process import ur_simulator

DEFAULT_HOST = "127.0.0.9"


def measure(host: str, samples: int) -> list[dict[str, object]]:
    import rtde_control
    import rtde_receive

    results: list[dict[str, object]] = []
    receive = rtde_receive.RTDEReceiveInterface(host)
    control = rtde_control.RTDEControlInterface(host)
    try:
        pose = receive.getActualTCPPose()

        def zero_move() -> None:
            if not control.moveL(pose, 0.25, 1.2):
                raise RuntimeError("moveL refused by the simulator")

        results.append({"operation": "zero-length moveL", "through": "ur-rtde", **timed(zero_move, samples)})
        results.append({"operation": "TCP pose read", "through": "ur-rtde", **timed(receive.getActualTCPPose, samples)})
    finally:
        control.disconnect()
        receive.disconnect()
    robot = URRobot(host)
    robot.connect()
    try:
        here = robot.tcp_pose()
        results.append(
            {
                "operation": "zero-length moveL",
                "through": "UR driver",
                **timed(lambda: robot.move_linear(here, 250.0, 1200.0), samples),
            }
        )
        results.append({"operation": "TCP pose read", "through": "UR driver", **timed(robot.tcp_pose, samples)})
    finally:
        robot.close()
    return results


def main(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument(
        "--host", help=f"a running simulator or controller (default: start a simulator on {DEFAULT_HOST})"
    )
    parser.add_argument("--samples", type=int, default=200)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if args.samples < 1:
        parser.error("--samples must be at least 1")
    host = args.host or DEFAULT_HOST
    with nullcontext() if args.host else ur_simulator(host):
        results = measure(host, args.samples)
    if args.json:
        print(json.dumps({"host": host, "results": results}, indent=2))
    else:
        rows = [
            [str(r["operation"]), str(r["through"]), str(r["samples"]), f"{r['median_ms']:.3f}", f"{r['p95_ms']:.3f}"]
            for r in results
        ]
        print(markdown(["operation", "through", "samples", "median ms", "p95 ms"], rows))
    return 0
