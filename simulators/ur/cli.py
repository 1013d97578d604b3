"""`wicket-cell sim ur`: a simulated UR e-Series controller that the real ur-rtde client drives."""

from __future__ import annotations

import argparse

from drivers.ur_kinematics import MODELS
from simulators.lifecycle import serve_until_terminated
from simulators.ur.controller import Controller
from simulators.ur.servers import CONTROL_PORT, Simulator


def main(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(
        prog=prog,
        description=(
            "Serve RTDE (30004), the dashboard (29999) and the script socket (30003) of a simulated UR "
            "controller on HOST, plus a JSON-lines control socket for state, move log, inputs and faults."
        ),
    )
    parser.add_argument("--host", default="127.0.0.2", help="loopback address to serve on (one per simulator)")
    parser.add_argument("--model", default="ur10e", choices=sorted(MODELS))
    parser.add_argument("--speedup", type=float, default=1.0, help="simulated seconds per wall-clock second")
    parser.add_argument("--control-port", type=int, default=CONTROL_PORT)
    args = parser.parse_args(argv)
    if args.speedup <= 0:
        parser.error("--speedup must be positive")
    simulator = Simulator(args.host, Controller(args.model, args.speedup), args.control_port)
    simulator.start()
    serve_until_terminated(
        f"ur simulator ready: {args.model} on {args.host} (RTDE 30004, dashboard 29999, script 30003, "
        f"control {args.control_port}), speedup {args.speedup:g}"
    )
    simulator.close()
    print("ur simulator stopped", flush=True)
    return 0
