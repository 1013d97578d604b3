"""The calibrations the robot drives, on the digital twin (tests/calibration_checks.py, in a private
network namespace)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from tests.sims import ON_THE_TWIN, run_privately
from vision.config import WIDE_CAMERA, load_camera
from vision.geometry import rotation_angle_rad

pytestmark = ON_THE_TWIN


@pytest.fixture(scope="module")
def observed() -> dict:
    return run_privately("tests.calibration_checks", "calibration", timeout_s=600)["calibration"]


def _off(found: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """Translation (mm) and rotation (deg) between two transforms."""
    return float(np.linalg.norm(found[:3, 3] - truth[:3, 3])), math.degrees(
        rotation_angle_rad(found[:3, :3].T @ truth[:3, :3])
    )


def test_the_twin_lays_the_boards_asked_for(observed) -> None:
    laid, aside = observed["boards"]
    assert (laid["squares"], laid["square_mm"]) == ([10, 7], 20.0)  # by sim cell --board
    assert (aside["squares"], aside["square_mm"]) == ([8, 6], 15.0) and aside["T_pallet_board"] == observed["aside"]
    middle = np.array(laid["T_pallet_board"]) @ [4 * 20.0, 2.5 * 20.0, 0.0, 1.0]  # 9 x 6 inner corners: the middle one
    assert np.allclose(middle[:3], [560.0, 370.0, 420.0])


def test_the_check_finds_a_hand_eye_transform_that_is_off_and_passes_the_true_one(observed) -> None:
    code, off, _ = observed["check_off"]
    assert code == 1 and not off["ok"] and off["error_mm"] > off["tolerance_mm"]  # 5 mm and 1.5 deg off at the flange
    code, true, _ = observed["check_true"]
    assert code == 0 and true["ok"] and true["error_mm"] < 0.5


def test_hand_eye_driven_round_the_board_recovers_the_twins_transform(observed) -> None:
    code, result, errors = observed["hand_eye"]
    assert code == 0, errors
    truth = np.array(observed["truth"])
    best = np.array(result["fits"][0]["T_flange_camera"])
    assert result["fits"][0]["method"] == result["best"]
    mm, deg = _off(best, truth)
    assert mm < 0.5 and deg < 0.1, (mm, deg)  # started from a transform 5 mm and 1.5 deg off
    assert len(result["views"]) >= 10 and result["unused"] == []
    written = np.array(yaml.safe_load(observed["found"])["T_tool_camera"])
    assert np.allclose(written, best, atol=1e-5)  # the YAML the cell reads


def test_the_saved_captures_solve_again_from_files_to_the_same_transform(observed) -> None:
    code, again, errors = observed["hand_eye_files"]
    assert code == 0, errors
    driven = np.array(observed["hand_eye"][1]["fits"][0]["T_flange_camera"])
    assert np.allclose(np.array(again["fits"][0]["T_flange_camera"]), driven, atol=1e-3)


def test_the_check_passes_on_the_calibrated_transform(observed) -> None:
    code, fixed, _ = observed["check_fixed"]
    assert code == 0 and fixed["ok"] and fixed["error_mm"] < 0.5


def test_image_distance_driven_along_the_axis_matches_the_camera(observed) -> None:
    code, found, errors = observed["image_distance"]
    assert code == 0, errors
    truth = float(load_camera(WIDE_CAMERA).camera_matrix[0, 0])  # the twin's camera: its image distance in px is fx
    assert abs(found["i_px"] - truth) / truth < 0.003
    check = found["z_check"]
    assert check["fx_px"] == truth  # cell.yaml's camera file: an image distance found otherwise
    assert check["worst_mm"] < 1.0  # eq. 4.2's distances with it move as the robot moved the camera
    assert abs(check["z1_mm"] - 300.0) < 2.0  # started 300 mm over the board (cell.yaml's second capture distance)
    assert len(found["squares_px"]) == 12 and found["pairs"] == 7  # 12 images 20 mm apart: 7 pairs 100 mm apart
