"""`wicket-cell sim axis`: the gripper's pitch axis, a CiA 402 servo drive on Modbus TCP."""

from __future__ import annotations

import argparse

from simulators.axis.drive import TRAVEL_MM, Drive
from simulators.axis.server import DEFAULT_CONTROL_PORT, DEFAULT_PORT, AxisSimulator, wall_clock
from simulators.lifecycle import serve_until_terminated


def main(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(
        prog=prog,
        description=(
            "Serve a servo drive with the CiA 402 profile that sets the gripper's finger spacing: its objects "
            "as holding registers of device 1 (docs/pitch-axis.md), a power state machine, profile position "
            "and homing. A JSON-lines control socket reads its state and injects faults."
        ),
    )
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=DEFAULT_PORT)
    parser.add_argument("--control-port", type=int, default=DEFAULT_CONTROL_PORT)
    parser.add_argument("--speedup", type=float, default=1.0, help="the drive's clock runs this much faster")
    parser.add_argument(
        "--position-mm", type=float, default=400.0, help="where the carriages stand at power-up (finger spacing)"
    )
    args = parser.parse_args(argv)
    low, high = TRAVEL_MM
    if args.speedup <= 0:
        parser.error("--speedup must be positive")
    if not low <= args.position_mm <= high:
        parser.error(f"--position-mm must be within the travel, {low:g}-{high:g} mm")
    simulator = AxisSimulator(
        args.host, args.port, args.control_port, Drive(wall_clock(args.speedup), args.position_mm)
    )
    simulator.start()
    serve_until_terminated(
        f"axis simulator ready: Modbus TCP on {args.host}:{args.port} (device 1), control {args.control_port}"
    )
    simulator.close()
    print("axis simulator stopped", flush=True)
    return 0
