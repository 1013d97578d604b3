"""`wicket-cell status`: the running cell's state, alarm, counters and last cycle, for a person.

It asks the daemon's HTTP status (cell.yaml `daemon.http`, or --url). Exit status: 0 healthy,
1 running but unhealthy, 2 not answering.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

from cell.alarms import alarm_name
from cell.config import load_cell


def main(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--config", type=Path, help="the cell.yaml the daemon runs (its daemon.http)")
    where.add_argument("--url", help="the daemon's address, e.g. http://127.0.0.1:8470")
    parser.add_argument("--json", action="store_true", help="the status document as JSON")
    parser.add_argument("--timeout-s", type=float, default=3.0)
    args = parser.parse_args(argv)
    base = args.url.rstrip("/") if args.url else f"http://{load_cell(args.config).file.daemon.http}"
    try:
        with urllib.request.urlopen(f"{base}/status", timeout=args.timeout_s) as answer:
            status = json.loads(answer.read())
    except (urllib.error.URLError, OSError) as error:
        print(f"{prog}: the cell does not answer at {base}/status: {error}", file=sys.stderr)
        return 2
    print(json.dumps(status, indent=2) if args.json else describe(status))
    return 0 if status["ok"] else 1


def describe(status: dict[str, Any]) -> str:
    counters = status["counters"]
    last = status["last_cycle"]
    lines = [
        f"state       {status['state']} ({status['mode']}), alarm "
        + (f"{status['alarm']} ({alarm_name(status['alarm'])})" if status["alarm"] else "none"),
        f"health      {'ok' if status['ok'] else 'NOT OK: ' + '; '.join(status['problems'])}",
        f"picks       delivered {counters.get('delivered', 0)}, skipped {counters.get('skipped', 0)}, failed "
        f"{counters.get('failed', 0)}",
        "last cycle  "
        + (
            f"{last['cycle_s']:.1f} s, {last['recipe']}, {last['captures']} captures, {time.time() - last['at']:.0f} "
            "s ago"
            if last
            else "none yet"
        ),
        "robot       safety mode "
        + (f"{mode:g}" if (mode := status["robot_safety_mode"]) is not None else "not known (the arm unreachable)"),
        f"PLC         heartbeat {status['plc_heartbeat_age_s']:.1f} s ago",
        f"journal     {status['journal']} ({status['journal_bytes'] / 1e6:.1f} MB), failed captures "
        f"{status['failed_captures_bytes'] / 1e6:.1f} MB",
        f"disk        {status['disk_free_mb']:.0f} MB free"
        + (" (LOW)" if status["disk_low"] else "")
        + (" (FULL: the journal writes on its reserve, no new work)" if status["journal_on_reserve"] else "")
        + (f", {status['journal_unwritten']} records only in memory" if status["journal_unwritten"] else ""),
        f"uptime      {status['uptime_s']:.0f} s",
    ]
    return "\n".join(lines)
