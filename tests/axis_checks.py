"""One pallet worked twice on the in-process twin, run by tests/test_pitch_axis_twin.py: with fixed fingers,
and with a gripper whose spacing a CiA 402 servo drive sets (the twin stands the fingers where the drive
truly is). Prints one JSON object: what the twin judged of each."""

from __future__ import annotations

import json
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

from simulators.harness.run import TWIN_CONFIG, PalletRun, run_pallet, twin_variant

# Three wide wickets (520 mm pins) whose pins all stand beyond what fingers fixed at 520 mm take, two of
# them within what the axis can (the twin's own judgement: world.takeable).
SEED, PALLET, SPEEDUP = 44, "1:s6-xlarge", 20.0


def judged(run: PalletRun) -> dict:
    spacing = {
        w["index"]: float(np.linalg.norm(np.subtract(w["pins"][0]["grip_point_mm"], w["pins"][1]["grip_point_mm"])))
        for w in run.at_start["wickets"]
    }
    return {
        "end_state": run.end_state,
        "takeable": run.takeable,
        "outcomes": [str(r.outcome) for r in run.results],
        "delivered_spacings_mm": [spacing[d["wicket"]] for d in run.at_end["deliveries"]],
        "grips": run.at_end["grips"],
        "drops": run.at_end["drops"],
        "touches": run.at_end["collisions"],
        "zone_violations": run.at_end["zone_violations"],
    }


def main() -> int:
    folder = Path(tempfile.mkdtemp())
    try:
        fixed = run_pallet(SEED, PALLET, SPEEDUP, 600.0, twin_variant(folder, fixed_fingers=True), in_process=True)
        axis = run_pallet(SEED, PALLET, SPEEDUP, 600.0, TWIN_CONFIG, in_process=True)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    print(json.dumps({"fixed": judged(fixed), "axis": judged(axis)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
