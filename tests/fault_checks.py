"""Faults injected at phases of the cycle and the daemon killed at random moments, on one pallet of
the digital twin; run by tests/test_faults.py inside a private network namespace (with its own
mounts: the full disk is a tmpfs). Prints the outcome as one JSON object."""

from __future__ import annotations

import json
import sys

from simulators.cell.faults import run_faults
from simulators.netns import private_mounts

PLAN = [("disk_full", "approach"), ("plc_silent", "shots"), ("watchdog_expired", "transfer")]


def main() -> int:
    assert private_mounts(), "run me inside simulators.netns.command's namespaces"
    outcome = run_faults(PLAN, kills=4, seed=11, pallet="1:s2-small", speedup=3.0, rng_seed=5)
    print(json.dumps({"outcome": outcome.as_dict()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
