"""The calibrations the robot drives, on the digital twin; run by tests/test_robot_calibration.py inside a
private network namespace.

A chessboard is laid on a stand over the pallet (and one more aside, out of the views, through the
twin's control socket). The cell.yaml used first has a hand-eye transform
off by 5 mm and 1.5 deg (as a drawing's figure would be): `calibrate check` must say so; `calibrate
hand-eye` drives the arm round the board and must find the twin's true transform; solving its saved
captures again from files must give the same; `calibrate check` with the hand-eye file written must pass; and
`calibrate image-distance` drives the camera along its axis. Prints one JSON object.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from simulators.cell.twin import HOST, TWIN_CONTROL_PORT
from simulators.control import SimulatorControl
from simulators.netns import private
from simulators.process import simulator
from tests.sims import ROOT, twin_config, wicket_cell_json
from vision.geometry import axis_angle_matrix, make_transform

LOOK_AT = "560,370,420"
ASIDE = {"squares": [8, 6], "square_mm": 15.0, "centre_mm": [950.0, 620.0, 300.0], "turn_deg": 10.0}  # out of the views
BOARD_OPTIONS = ["--squares", "10x7", "--square-mm", "20"]
OFF = make_transform(axis_angle_matrix([1.0, 1.0, 0.0], np.radians(1.5)), [4.0, -3.0, 0.0])  # the drawing's error


def calibrate(*args: str) -> tuple[int, dict | None, str]:
    return wicket_cell_json("calibrate", *args)


def main() -> int:
    assert private(), "run me inside unshare -n"
    out: dict = {}
    with (
        tempfile.TemporaryDirectory() as folder,
        # the ideal world: these checks judge how exactly the calibrations recover the twin's transforms,
        # which a camera file off its true intrinsics would blur (docs/benchmarks.md gives that cost)
        simulator(
            "cell",
            "--speedup",
            "10",
            "--pallet",
            "1:s2-small",
            "--seed",
            "11",
            "--board",
            f"10x7:20@{LOOK_AT}",
            "--ideal",
        ),
    ):
        work = Path(folder)
        twin = SimulatorControl(HOST, TWIN_CONTROL_PORT)
        try:
            out["aside"] = twin.request("lay_board", **ASIDE)["T_pallet_board"]
            told = twin.request("truth")
        finally:
            twin.close()
        truth = np.array(told["T_flange_camera"])
        out["truth"], out["boards"] = truth.tolist(), told["boards"]
        off = twin_config(work, "off.yaml", truth @ OFF)
        out["check_off"] = calibrate("check", "--config", str(off))
        out["check_true"] = calibrate("check", "--config", str(ROOT / "config" / "cell-twin.yaml"))
        found = work / "found.yaml"
        out["hand_eye"] = calibrate(
            "hand-eye",
            "--config",
            str(off),
            "--look-at",
            LOOK_AT,
            *BOARD_OPTIONS,
            "-o",
            str(found),
            "--save",
            str(work / "views"),
        )
        out["found"] = found.read_text() if found.exists() else ""
        out["hand_eye_files"] = calibrate(
            "hand-eye",
            "--poses",
            str(work / "views" / "poses.csv"),
            "--camera",
            str(ROOT / "config" / "camera-8mm.yaml"),
            *BOARD_OPTIONS,
            "-o",
            str(work / "again.yaml"),
        )
        out["check_fixed"] = calibrate(
            "check", "--config", str(off), "--hand-eye", str(found)
        )  # the file the cell reads
        out["image_distance"] = calibrate(
            "image-distance",
            "--config",
            str(ROOT / "config" / "cell-twin.yaml"),
            "--look-at",
            LOOK_AT,
            "--pattern",
            "9x6",
            "--square-mm",
            "20",
            "--dz-mm",
            "100",
            "--step-mm",
            "20",
            "--images",
            "12",
        )
    print(json.dumps({"calibration": out}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
