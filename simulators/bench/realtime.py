"""`wicket-cell bench realtime`: do the twin's devices and the cell keep their real-time duties under load?

One pallet worked on the digital twin from Reset to its end state (every overview shot and close-up
rendered, measured and acted on), with busy loops beside it, one per core asked for (plain
processes, stopped by their PIDs). It prints the worst gap of the UR simulator's 2 ms cycle and of
its RTDE stream, the worst gap between the packets that fed the controller's RTDE watchdog (the
cell's kicks and commands) against the watchdog's period, the worst gap of the cell's heartbeat at
the PLC, and how often the cell had to take its camera back. Runs in a private network namespace
(it re-runs itself in one).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager

from drivers.plc import PlcSettings
from simulators import netns
from simulators.bench.tables import markdown

DEFAULT_SEED = 1100  # kept out of the tests' seeds (tests/test_bench_seeds.py)

BUSY_LOOP = "while True: pass"


@contextmanager
def busy_loops(count: int) -> Iterator[list[int]]:
    """`count` processes that each keep one core busy; stopped by their PIDs whatever happens."""
    loops = [subprocess.Popen([sys.executable, "-c", BUSY_LOOP]) for _ in range(count)]
    try:
        yield [loop.pid for loop in loops]
    finally:
        for loop in loops:
            os.kill(loop.pid, signal.SIGKILL)
            loop.wait(timeout=10)


def main(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED)
    parser.add_argument("--pallet", default="1:s2-small", help="LAYERS or LAYERS:RECIPE[,RECIPE...] (as sim cell)")
    parser.add_argument("--speedup", type=float, default=10.0)
    parser.add_argument("--busy-cores", type=int, default=1, help="busy loops beside the run (default: %(default)s)")
    parser.add_argument("--timeout-s", type=float, default=1800.0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if args.busy_cores < 0:
        parser.error("--busy-cores must be 0 or more")
    rerun = netns.rerun_unless_private(parser, ["bench", "realtime", *argv], "the twin")
    if rerun is not None:
        return rerun
    from simulators.harness.run import run_pallet

    with busy_loops(args.busy_cores):
        run = run_pallet(args.seed, args.pallet, args.speedup, args.timeout_s)
    figures = {
        "seed": args.seed,
        "pallet": args.pallet,
        "speedup": args.speedup,
        "busy_cores": args.busy_cores,
        "cpus": os.cpu_count(),
        "end_state": run.end_state,
        "delivered": run.delivered,
        "captures": run.captures,
        **run.realtime,
    }
    if args.json:
        print(json.dumps(figures, indent=1))
        return 0
    r = run.realtime
    print(
        f"pallet {args.pallet}, seed {args.seed}: {run.end_state}, {run.delivered} delivered, {run.captures} captures, "
        f"{args.busy_cores} busy loop(s) on {os.cpu_count()} cores, motion {args.speedup:g}x"
    )
    print()
    print(
        markdown(
            ["duty", "due every", "worst gap", "over"],
            [
                [
                    "UR simulator: controller cycle",
                    _ms(r["ur_cycle_s"]),
                    _ms(r["ur_cycle_gap_max_s"]),
                    f"{r['ur_cycles']} cycles; the longest cycle's own work {_ms(r['ur_cycle_work_max_s'])}",
                ],
                [
                    "UR simulator: RTDE output packets",
                    _ms(r["rtde_period_s"]),
                    _ms(r["rtde_packet_gap_max_s"]),
                    f"{r['rtde_packets']} packets",
                ],
                [
                    "cell: packets feeding the RTDE watchdog",
                    f"< {_ms(r['watchdog_period_s'])} (the watchdog)",
                    _ms(r["watchdog_feed_gap_max_s"]),
                    f"{r['watchdog_feeds']} packets",
                ],
                [
                    "cell: heartbeat seen by the PLC",
                    f"{_ms(1.0 / PlcSettings('').poll_hz)} (the cell's poll)",
                    _ms(r["cell_heartbeat_gap_max_s"]),
                    f"{r['cell_heartbeats']} beats",
                ],
            ],
        )
    )
    print()
    print(
        f"camera: control taken back {r['camera_control_regained']} times, {r['camera_late_triggers']} triggers "
        f"unacknowledged, {r['camera_timeouts']} capture timeouts"
    )
    return 0 if run.end_state == "COMPLETE" else 1


def _ms(seconds: float) -> str:
    return f"{seconds * 1000:.1f} ms"
