"""Pallets exchanged and pulled out at phases of the cycle, on the digital twin with the daemon: run by
tests/test_pallet_exchange.py inside a private network namespace. Prints the outcome as one JSON object."""

from __future__ import annotations

import json
import sys

from simulators.harness.faults import FaultPhase, run_faults
from simulators.netns import private

# Exchanged as the contract has it, while the wicket is carried (asked for as the tool leaves the zone with
# it: the PLC waits until it is out) and while it is placed. Pulled out with the tool in the zone.
PLAN: list[tuple[str, str]] = [
    ("pallet_exchanged", FaultPhase.TRANSFER),
    ("pallet_exchanged", FaultPhase.PLACE),
    ("pallet_pulled", FaultPhase.RECENTERING),
    ("pallet_pulled", FaultPhase.APPROACH),
    ("pallet_pulled", FaultPhase.GRIP),
]


def main() -> int:
    assert private(), "run me inside unshare -n"
    outcome = run_faults(PLAN, kills=0, seed=11, pallet="1:s2-small", speedup=3.0)
    print(json.dumps({"outcome": outcome.as_dict()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
