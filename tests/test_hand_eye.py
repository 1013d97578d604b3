"""Hand-eye calibration (eye in hand) on simulated views of a board from robot poses around it: the
true T_tool_camera back within 0.5 mm and 0.1 deg, every method compared, pose sets that cannot
determine it refused."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import cv2
import numpy as np
import pytest
import yaml

from simulators.scene.boards import board_radiance, expose
from simulators.scene.render import Optics
from simulators.scene.world import Chessboard
from tests.sims import ROOT
from tests.test_camera_calibration import CAMERA
from vision.camera_calibration import Board
from vision.config import save_camera
from vision.errors import CalibrationError
from vision.geometry import invert_transform, make_transform, rotation_angle_rad, transform_pose
from vision.hand_eye import METHODS, board_pose, board_spread, check_poses, poses_around, solve

T_FLANGE_CAMERA = make_transform(np.eye(3), [0.0, 90.0, 60.0])  # the twin's camera on its flange
BOARD = Chessboard((14, 10), 15.0)
T_BASE_BOARD = make_transform(np.diag([1.0, -1.0, -1.0]), [500.0, -60.0, 20.0])  # on the floor, its z down into it


@pytest.fixture(scope="module")
def views() -> tuple[list[np.ndarray], list[np.ndarray]]:
    centre = T_BASE_BOARD @ make_transform(np.eye(3), BOARD.centre_mm)
    flanges = poses_around(centre, T_FLANGE_CAMERA, 450.0, tilt_deg=25.0, count=12)
    board = Board("chessboard", BOARD.squares, BOARD.square_mm)
    seen = []
    for k, flange in enumerate(flanges):
        truth = invert_transform(flange @ T_FLANGE_CAMERA) @ T_BASE_BOARD
        image = expose(board_radiance(CAMERA, BOARD, truth, Optics(f_number=8.0, focus_distance_mm=450.0)), seed=k)
        seen.append(board_pose(board, CAMERA, image, f"pose {k}"))
    return flanges, seen


def test_it_recovers_the_true_hand_eye_transform_and_compares_every_method(views) -> None:
    flanges, boards = views
    result = solve(flanges, boards)
    best = result.best.T_flange_camera
    assert np.linalg.norm(best[:3, 3] - T_FLANGE_CAMERA[:3, 3]) < 0.5
    assert math.degrees(rotation_angle_rad(best[:3, :3].T @ T_FLANGE_CAMERA[:3, :3])) < 0.1
    assert {f.method for f in result.fits} | set(result.failed) == set(METHODS) and result.fits[0] is result.best
    assert len(result.fits) >= 3
    assert result.best.residual_mm < 0.5 and all(f.residual_mm >= result.best.residual_mm for f in result.fits)


def test_a_wrong_transform_shows_in_the_residual(views) -> None:
    flanges, boards = views
    right = board_spread(flanges, boards, T_FLANGE_CAMERA)
    wrong = board_spread(flanges, boards, T_FLANGE_CAMERA @ make_transform(np.eye(3), [2.0, 0.0, 0.0]))
    assert right[0] < 0.5 < wrong[0]


def test_pose_sets_that_cannot_determine_it_are_refused() -> None:
    with pytest.raises(CalibrationError, match="2 poses; at least 3"):
        check_poses([np.eye(4), np.eye(4)])
    one_axis = [
        make_transform(cv2.Rodrigues(np.array([0.0, 0.0, math.radians(a)]))[0], [500.0, 0.0, 400.0])
        for a in (0, 20, 40, 60)
    ]
    with pytest.raises(CalibrationError, match="about one axis only"):
        check_poses(one_axis)
    with pytest.raises(CalibrationError, match="less than 5 deg"):
        check_poses([make_transform(np.eye(3), [500.0 + 10 * k, 0.0, 400.0]) for k in range(4)])  # translations only


def test_the_command_reads_images_and_robot_poses_and_writes_the_yaml_the_cell_reads(tmp_path) -> None:
    centre = T_BASE_BOARD @ make_transform(np.eye(3), BOARD.centre_mm)
    lines = ["image,x_mm,y_mm,z_mm,rx,ry,rz"]
    for k, flange in enumerate(poses_around(centre, T_FLANGE_CAMERA, 450.0, count=8)):
        truth = invert_transform(flange @ T_FLANGE_CAMERA) @ T_BASE_BOARD
        cv2.imwrite(str(tmp_path / f"pose-{k}.png"), expose(board_radiance(CAMERA, BOARD, truth), seed=k))
        lines.append(f"pose-{k}.png," + ",".join(f"{v:.9f}" for v in transform_pose(flange)))
    (tmp_path / "poses.csv").write_text("\n".join(lines) + "\n")
    save_camera(CAMERA, tmp_path / "camera.yaml")
    command = [
        sys.executable,
        "-m",
        "cell.cli",
        "calibrate",
        "hand-eye",
        "--poses",
        str(tmp_path / "poses.csv"),
        "--camera",
        str(tmp_path / "camera.yaml"),
        "-o",
        str(tmp_path / "hand-eye.yaml"),
        "--squares",
        "14x10",
        "--square-mm",
        "15",
        "--json",
    ]
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["best"] in METHODS
    written = np.array(yaml.safe_load((tmp_path / "hand-eye.yaml").read_text())["T_tool_camera"])
    assert np.linalg.norm(written[:3, 3] - T_FLANGE_CAMERA[:3, 3]) < 0.5
    (tmp_path / "poses.csv").write_text("image,x_mm\npose-0.png,1\n")
    refused = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert refused.returncode == 2 and "expected the columns image and x_mm, y_mm, z_mm, rx, ry, rz" in refused.stderr
    neither = subprocess.run(
        command[:5] + command[9:], cwd=ROOT, capture_output=True, text=True, timeout=60
    )  # no --poses, no --camera
    assert neither.returncode == 2 and "give --poses FILE.csv" in neither.stderr
    no_camera = subprocess.run(command[:7] + command[9:], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert no_camera.returncode == 2 and "--poses needs --camera" in no_camera.stderr
    flat = subprocess.run(
        command[:5] + ["--config", str(ROOT / "config" / "cell-twin.yaml"), "--tilt-deg", "0"] + command[9:],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert (
        flat.returncode == 2 and "--tilt-deg between 0 and 60" in flat.stderr
    )  # no turn: refused before the robot moves
