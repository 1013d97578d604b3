"""Camera calibration on simulated views of a chessboard and a ChArUco board: the true camera back,
a bad view set aside, the coverage, the command and its YAML, and bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from simulators.scene.boards import board_radiance, charuco_radiance, expose
from simulators.scene.render import Optics
from simulators.scene.world import Chessboard
from tests.sims import ROOT
from vision.camera import CameraModel
from vision.camera_calibration import Board, View, calibrate
from vision.config import load_camera
from vision.errors import CalibrationError
from vision.geometry import make_transform

# the twin's 8 mm camera binned 2 x 2: 8.8 um pixels, i = 947 px
CAMERA = CameraModel(
    (800, 600),
    np.array([[947.0, 0.0, 402.0], [0.0, 947.0, 297.0], [0.0, 0.0, 1.0]]),
    np.array([-0.09, 0.11, 0.0, 0.0, 0.0]),
    8.8,
)
OPTICS = Optics(f_number=8.0, focus_distance_mm=450.0)
CHESSBOARD = Chessboard((14, 10), 15.0)
CHARUCO = Board("charuco", (11, 8), 25.0, 18.0)
TILTS = [
    (0, 0, 0, 0),
    (25, 0, 0, 0),
    (-25, 0, 0, 0),
    (0, 25, 0, 0),
    (0, -25, 0, 0),
    (18, 18, 60, 40),
    (-18, 18, -60, 40),
    (18, -18, 60, -40),
    (-18, -18, -60, -40),
    (0, 0, 90, 60),
    (0, 0, -90, -60),
    (30, 0, 0, 50),
]


def _pose(centre_mm: np.ndarray, ax: float, ay: float, dx: float, dy: float, k: int) -> np.ndarray:
    rotation, _ = cv2.Rodrigues(np.radians([ax, ay, 6.0 * (k % 3 - 1)]))
    return make_transform(rotation, np.array([dx, dy, 450.0 + 10 * (k % 4)]) - rotation @ centre_mm)


@pytest.fixture(scope="module")
def chessboard_images() -> list[np.ndarray]:
    centre = CHESSBOARD.centre_mm
    return [
        expose(board_radiance(CAMERA, CHESSBOARD, _pose(centre, *tilt, k), OPTICS), seed=k)
        for k, tilt in enumerate(TILTS)
    ]


def _views(images: list[np.ndarray], board: Board) -> list[View]:
    return [View(f"view-{k}", *board.detect(image, f"view-{k}")) for k, image in enumerate(images)]


def _close_to_truth(camera: CameraModel) -> None:
    assert camera.camera_matrix[0, 0] == pytest.approx(947.0, rel=0.005) and camera.camera_matrix[
        1, 1
    ] == pytest.approx(947.0, rel=0.005)
    assert camera.camera_matrix[0, 2] == pytest.approx(402.0, abs=3.0) and camera.camera_matrix[1, 2] == pytest.approx(
        297.0, abs=3.0
    )
    edge = np.array([[720.0, 540.0]])  # far out, where the lens distorts most and the boards were still seen
    assert np.linalg.norm(camera.normalized(edge) - CAMERA.normalized(edge)) * 947.0 < 1.0


def test_the_chessboard_views_give_back_the_true_camera(chessboard_images) -> None:
    board = Board("chessboard", CHESSBOARD.squares, CHESSBOARD.square_mm)
    views = _views(chessboard_images, board)
    result = calibrate(views, CAMERA.image_size, 8.8)
    _close_to_truth(result.camera)
    assert result.rms_px < 0.2 and all(v.used for v in result.views) and result.coverage > 0.5
    assert np.allclose(views[0].objects.mean(axis=0), board.centre_mm)  # the middle the hand-eye routine looks at


def test_a_view_that_does_not_fit_is_set_aside(chessboard_images) -> None:
    rows, cols = np.mgrid[0:600, 0:800].astype(
        np.float32
    )  # the arm shook during a rolling-shutter frame: rows shifted in a wave
    shaken = cv2.remap(chessboard_images[5], cols + 2.5 * np.sin(2 * np.pi * rows / 300), rows, cv2.INTER_LINEAR)
    board = Board("chessboard", CHESSBOARD.squares, CHESSBOARD.square_mm)
    result = calibrate(_views([*chessboard_images[:5], shaken, *chessboard_images[6:]], board), CAMERA.image_size)
    (aside,) = [v for v in result.views if not v.used]
    assert aside.name == "view-5" and "over 3 x the median" in aside.why and aside.rms_px > 1.0
    _close_to_truth(result.camera)


def test_charuco_views_give_back_the_true_camera() -> None:
    centre = CHARUCO.centre_mm
    images = [
        expose(charuco_radiance(CAMERA, CHARUCO, _pose(centre, *tilt, k), OPTICS), seed=k)
        for k, tilt in enumerate(TILTS)
    ]
    board = CHARUCO
    views = _views(images, board)
    result = calibrate(views, CAMERA.image_size)
    _close_to_truth(result.camera)
    whole = max(views, key=lambda v: len(v.objects))
    assert len(whole.objects) == (CHARUCO.squares[0] - 1) * (CHARUCO.squares[1] - 1)  # every corner seen in it
    assert np.allclose(whole.objects.mean(axis=0), board.centre_mm)


def test_too_few_views_a_board_not_found_and_a_bad_board_are_refused(chessboard_images) -> None:
    board = Board("chessboard", CHESSBOARD.squares, CHESSBOARD.square_mm)
    with pytest.raises(CalibrationError, match="4 views with the board found; at least 5"):
        calibrate(_views(chessboard_images[:4], board), CAMERA.image_size)
    with pytest.raises(CalibrationError, match="blank: no chessboard of 13x9 inner corners found"):
        board.detect(np.full((600, 800), 90, np.uint8), "blank")
    with pytest.raises(CalibrationError, match="ChArUco marker must be smaller than its square"):
        Board("charuco", (8, 6), 20.0, 25.0)


def test_the_command_writes_the_camera_yaml_and_the_coverage_picture(chessboard_images, tmp_path) -> None:
    paths = []
    for k, image in enumerate(chessboard_images):
        paths.append(str(tmp_path / f"view-{k}.png"))
        cv2.imwrite(paths[-1], image)
    cv2.imwrite(str(tmp_path / "empty.png"), np.full((600, 800), 90, np.uint8))
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "cell.cli",
            "calibrate",
            "camera",
            *paths,
            str(tmp_path / "empty.png"),
            "-o",
            str(tmp_path / "camera.yaml"),
            "--squares",
            "14x10",
            "--square-mm",
            "15",
            "--pixel-um",
            "8.8",
            "--coverage",
            str(tmp_path / "coverage.png"),
            "--json",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert len(report["views"]) == len(paths) and report["not_found"] == [
        f"{tmp_path / 'empty.png'}: no chessboard of 13x9 inner corners found"
    ]
    _close_to_truth(load_camera(tmp_path / "camera.yaml"))
    assert cv2.imread(str(tmp_path / "coverage.png")).shape == (600, 800, 3)
