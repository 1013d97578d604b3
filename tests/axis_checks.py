"""A pallet worked by a gripper with a pitch axis on the digital twin (`sim cell --pitch-axis`), run by
tests/test_pitch_axis_twin.py inside a private network namespace. The cell drives the CiA 402 drive
over Modbus TCP; the twin stands the fingers where the drive truly is. Prints one JSON object: the
cell's results, the twin's truth and the drive's state at the end."""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from simulators.cell.twin import AXIS_CONTROL_PORT, AXIS_PORT
from simulators.harness.run import run_pallet, with_pitch_axis
from simulators.netns import private

SEED, PALLET = 11, "1:s2-small"  # the demo's pallet: the pins of most stand off the recipe's 190 mm


def main() -> int:
    assert private(), "run me inside unshare -n"
    folder = Path(tempfile.mkdtemp())
    run = run_pallet(SEED, PALLET, 10.0, 900.0, config=with_pitch_axis(folder), pitch_axis=True)
    spacing = {
        w["index"]: float(np.linalg.norm(np.subtract(w["pins"][0]["grip_point_mm"], w["pins"][1]["grip_point_mm"])))
        for w in run.at_start["wickets"]
    }
    print(
        json.dumps(
            {
                "axis": {"port": AXIS_PORT, "control_port": AXIS_CONTROL_PORT},
                "end_state": run.end_state,
                "outcomes": [r.outcome for r in run.results],
                "delivered_spacings_mm": [spacing[d["wicket"]] for d in run.at_end["deliveries"]],
                "grips": run.at_end["grips"],
                "drops": run.at_end["drops"],
                "touches": run.at_end["collisions"],
                "zone_violations": run.at_end["zone_violations"],
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
