"""Faults injected at phases of the cycle and the daemon killed at random moments, on one pallet of
the digital twin; then a SIGTERM while the devices are gone. Run by tests/test_faults.py inside a
private network namespace (with its own mounts: the full disk is a tmpfs). Prints the outcome as
one JSON object."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time

from simulators.harness.faults import TwinCell, run_faults
from simulators.netns import private_mounts
from tests.sims import ROOT

PLAN = [
    ("disk_full", "approach"),
    ("plc_silent", "shots"),
    ("watchdog_expired", "transfer"),
    ("axis_drive_fault", "approach"),
    # The line's pallet: exchanged as the contract has it, while the wicket is carried (asked for as the tool
    # leaves the zone with it: the PLC waits until it is out) and while it is placed; pulled out with the
    # tool in the zone.
    ("pallet_exchanged", "transfer"),
    ("pallet_exchanged", "place"),
    ("pallet_pulled", "recentering"),
    ("pallet_pulled", "approach"),
    ("pallet_pulled", "grip"),
]


def sigterm_with_the_devices_gone() -> dict:
    """The twin (robot, PLC, camera) stopped while the cell re-centers over a pin, then SIGTERM: the
    daemon must exit, and within the unit file's TimeoutStopSec (else systemd kills it). Meanwhile its
    /status, read strictly, says the safety mode is not known (null)."""
    limit_s = float(
        re.search(r"^TimeoutStopSec=(\d+)", (ROOT / "deploy" / "wicket-cell.service").read_text(), re.M).group(1)
    )
    with TwinCell(11, "1:s2-small", 3.0) as cell:
        working = cell.to_work()
        phase = cell.wait_phase("recentering", 120.0)
        cell.twin_process.terminate()
        cell.twin_process.wait(timeout=10)
        safety_modes = []  # the status while the arm is gone: it answers, and says the safety mode is not known
        for _ in range(20):
            status = cell.service.status()
            safety_modes.append("no answer" if status is None else status["robot_safety_mode"])
            if status is not None and status["robot_safety_mode"] is None:
                break
            time.sleep(0.5)
        started = time.monotonic()
        try:
            code = cell.service.terminate(timeout_s=limit_s)
        except subprocess.TimeoutExpired:
            code = None
        return {
            "working": working,
            "phase": phase,
            "safety_modes": safety_modes,
            "exit_code": code,
            "limit_s": limit_s,
            "stopped_s": round(time.monotonic() - started, 1),
        }


def main() -> int:
    assert private_mounts(), "run me inside simulators.netns.command's namespaces"
    outcome = run_faults(PLAN, kills=2, seed=11, pallet="1:s2-small", speedup=3.0, rng_seed=5)
    gone = sigterm_with_the_devices_gone()
    print(json.dumps({"outcome": outcome.as_dict(), "devices_gone": gone}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
