"""The cell controller on the digital twin, run by tests/test_controller.py inside a private network namespace.

The PLC simulator's operator sends Reset and Start; the controller empties the one-layer pallet
of what a gripper pose can take and ends in Complete. Prints the cell's results, the PLC's words
and the twin's truth as one JSON object.
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
import tempfile
from pathlib import Path

from cell.cli import journal as journal_cli
from cell.config import load_cell
from cell.controller import CellController
from cell.daemon import IMAGES_FOLDER, JOURNAL_FILE
from cell.devices import devices_of
from cell.images import ImageFolder
from cell.journal import Journal
from drivers.plc_interface import State
from simulators.cell.twin import HOST, PLC_CONTROL_PORT, TWIN_CONTROL_PORT
from simulators.control import SimulatorControl
from simulators.netns import private
from simulators.process import simulator, wait_until
from tests.sims import ROOT


def main() -> int:
    assert private(), "run me inside unshare -n"
    with simulator("cell", "--speedup", "10", "--pallet", "1:s6-xlarge", "--seed", "25"):
        plc = SimulatorControl(HOST, PLC_CONTROL_PORT)
        twin = SimulatorControl(HOST, TWIN_CONTROL_PORT)
        state_dir = Path(tempfile.mkdtemp())  # laid out as the daemon's
        journal = Journal(state_dir / JOURNAL_FILE)
        config = load_cell(ROOT / "config" / "cell-twin.yaml")
        images = ImageFolder(state_dir / IMAGES_FOLDER)
        controller = CellController(config, devices_of(config), journal=journal, images=images)
        controller.open()
        try:
            states = []
            plc.request("command", name="Reset")
            wait_until(lambda: plc.state()["cell"]["state"] == State.IDLE, timeout_s=60.0, what="Idle")
            states.append("IDLE")
            plc.request("command", name="Start")
            wait_until(lambda: plc.state()["cell"]["state"] == State.COMPLETE, timeout_s=600.0, what="Complete")
            states.append("COMPLETE")
            wait_until(
                lambda: plc.state()["delivered"] == plc.state()["cell"]["placed_seq"],
                timeout_s=30.0,
                what="the conveyor's index after the last wicket",
            )
            words = plc.state()
        finally:
            controller.close()
        truth = twin.request("truth")
    listed = io.StringIO()
    with contextlib.redirect_stdout(listed):
        journal_cli.main(["left", "--journal", str(state_dir / JOURNAL_FILE)], "wicket-cell journal")
    print(
        json.dumps(
            {
                "states": states,
                "history": [s.name for s in controller.unit.history],
                "results": [r.as_record() for r in controller.results],
                "plc": words,
                "truth": {k: truth[k] for k in ("wickets", "deliveries", "drops", "grips", "collisions")},
                "journal": {table: journal.rows(table) for table in ("pallets", "picks", "events")},
                "journal_left": listed.getvalue(),
                "images": [str(p.relative_to(images.folder)) for p in images.files()],
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
