"""Image distance from motion (thesis 4.4): the pair formula, simulated chessboard images along the
camera's axis against the camera's true image distance, the interval narrowing with dz and N, the
command on image files, and bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from simulators.scene.boards import render_board
from simulators.scene.render import Optics
from simulators.scene.world import Chessboard
from tests.sims import ROOT
from vision.camera import CameraModel
from vision.config import save_camera
from vision.errors import CalibrationError
from vision.geometry import make_transform
from vision.image_distance import central_square_px, image_distance, pair_estimate, z_check

# the twin's 8 mm camera (4.4 um pixels, i = 1894 px), its sensor cropped to the board's middle:
# a quarter of the pixels to render
CAMERA = CameraModel(
    (800, 600),
    np.array([[1894.0, 0.0, 400.0], [0.0, 1894.0, 300.0], [0.0, 0.0, 1.0]]),
    np.array([-0.09, 0.11, 0.0, 0.0, 0.0]),
    4.4,
)
BOARD = Chessboard((10, 7), 10.0)
HEIGHTS = [300.0 + 10.0 * k for k in range(30)]  # the thesis' experiment: 30 images, 10 mm steps up


def _pose(z_mm: float) -> np.ndarray:
    return make_transform(np.eye(3), [3.0, -2.0, z_mm] - BOARD.centre_mm)


@pytest.fixture(scope="module")
def images() -> list[np.ndarray]:
    optics = Optics(f_number=11.0, focus_distance_mm=400.0)
    return [render_board(CAMERA, BOARD, _pose(z), optics, seed=k) for k, z in enumerate(HEIGHTS)]


@pytest.fixture(scope="module")
def squares(images) -> list[float]:
    return [central_square_px(image, BOARD.pattern) for image in images]


def test_the_pair_formula_gives_back_an_exact_pinhole() -> None:
    i, square, lens_to_board = 2866.0, 10.0, 350.0
    far, near = i * square / lens_to_board, i * square / (lens_to_board - 100.0)
    assert pair_estimate(far, near, 100.0, square) == pytest.approx((i, lens_to_board))


def test_on_simulated_images_it_finds_the_true_image_distance_within_its_interval(squares) -> None:
    truth = CAMERA.camera_matrix[0, 0]
    for dz in (100.0, 200.0):
        found = image_distance(HEIGHTS, squares, BOARD.square_mm, dz, pairs=10)
        assert found.i_px == pytest.approx(truth, rel=0.003) and found.low_px <= truth <= found.high_px
        assert found.board_mm[0] == pytest.approx(
            HEIGHTS[0] + dz, abs=3.0
        )  # eq. 4.18: the lens to the board at the far image


def test_the_interval_narrows_with_dz_and_with_the_number_of_pairs(squares) -> None:
    by_dz = [
        image_distance(HEIGHTS, squares, BOARD.square_mm, dz, pairs=10).half_width_px for dz in (10.0, 50.0, 200.0)
    ]
    assert by_dz[0] > by_dz[1] > by_dz[2]
    by_pairs = [image_distance(HEIGHTS, squares, BOARD.square_mm, 100.0, pairs=n).half_width_px for n in (5, 20)]
    assert by_pairs[0] > by_pairs[1]


def test_too_few_pairs_a_board_not_found_and_motion_the_wrong_way_are_refused(squares) -> None:
    with pytest.raises(CalibrationError, match="2 pairs of images 280 mm apart among 30 images; at least 3"):
        image_distance(HEIGHTS, squares, BOARD.square_mm, 280.0)
    with pytest.raises(CalibrationError, match="blank.png: no chessboard of 9x6 inner corners found"):
        central_square_px(np.full((600, 800), 128, np.uint8), BOARD.pattern, "blank.png")
    with pytest.raises(CalibrationError, match="-1 pairs asked for; at least 3"):
        image_distance(HEIGHTS, squares, BOARD.square_mm, 100.0, pairs=-1)
    with pytest.raises(CalibrationError, match="did not grow"):
        image_distance([-z for z in HEIGHTS], squares, BOARD.square_mm, 100.0)  # z given as heights below the board


def test_the_z_check_agrees_with_an_exact_pinhole_and_finds_a_wrong_image_distance() -> None:
    i, square, first = 1894.0, 10.0, 300.0
    travel = [0.0, 50.0, 100.0, 150.0, 200.0]
    sizes = [i * square / (first + t) for t in travel]
    exact = z_check(i, square, travel, sizes)
    assert exact.z1_mm == pytest.approx(first) and exact.worst_mm < 1e-9
    wrong = z_check(i * 1.01, square, travel, sizes)  # 1 % too long: the measured distances grow 1 % too fast
    assert wrong.worst_mm == pytest.approx(0.01 * 100.0, rel=0.05)  # +-1 mm about the fitted z1 at the two ends
    assert wrong.residuals_mm[0] < 0 < wrong.residuals_mm[-1]


def _calibrate(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "cell.cli", "calibrate", "image-distance", *argv],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_the_command_reads_image_files_and_their_z(images, tmp_path) -> None:
    rows = ["image,z_mm"]
    for z, image in zip(HEIGHTS[:20], images[:20], strict=True):
        cv2.imwrite(str(tmp_path / f"board-{z:.0f}.png"), image)
        rows.append(f"board-{z:.0f}.png,{z}")
    (tmp_path / "shots.csv").write_text("\n".join(rows) + "\n")
    done = _calibrate(
        "--list", str(tmp_path / "shots.csv"), "--pattern", "9x6", "--square-mm", "10", "--dz-mm", "100", "--json"
    )
    assert done.returncode == 0, done.stderr
    found = json.loads(done.stdout)
    assert found["pairs"] == 10 and found["i_px"] == pytest.approx(CAMERA.camera_matrix[0, 0], rel=0.003)
    assert found["z_check"] is None  # no camera file: no image distance found otherwise
    save_camera(CAMERA, tmp_path / "camera.yaml")
    checked = json.loads(
        _calibrate(
            "--list",
            str(tmp_path / "shots.csv"),
            "--pattern",
            "9x6",
            "--square-mm",
            "10",
            "--camera",
            str(tmp_path / "camera.yaml"),
            "--json",
        ).stdout
    )["z_check"]
    assert checked["worst_mm"] < 1.0 and checked["z1_mm"] == pytest.approx(HEIGHTS[0], abs=1.0)
    wrong = json.loads(
        _calibrate(
            "--list",
            str(tmp_path / "shots.csv"),
            "--pattern",
            "9x6",
            "--square-mm",
            "10.2",
            "--camera",
            str(tmp_path / "camera.yaml"),
            "--json",
        ).stdout
    )["z_check"]
    assert wrong["worst_mm"] > 1.5  # a board 2 % larger than said: the scaled distances outrun the robot's travel
    (tmp_path / "bad.csv").write_text("file,z\nboard-300.png,300\n")
    refused = _calibrate("--list", str(tmp_path / "bad.csv"), "--pattern", "9x6", "--square-mm", "10")
    assert refused.returncode == 2 and "expected the columns image and z_mm" in refused.stderr
    missing = _calibrate(f"{tmp_path / 'nothing.png'}=300", "--pattern", "9x6", "--square-mm", "10")
    assert missing.returncode == 2 and "nothing.png: no such image file" in missing.stderr
    both = _calibrate(
        f"{tmp_path / 'board-300.png'}=300",
        "--config",
        str(ROOT / "config" / "cell-twin.yaml"),
        "--pattern",
        "9x6",
        "--square-mm",
        "10",
    )
    assert both.returncode == 2 and "not both" in both.stderr
    none = _calibrate("--pattern", "9x6", "--square-mm", "10")
    assert none.returncode == 2 and "or --config cell.yaml to drive the robot" in none.stderr
    short = _calibrate(
        "--config", str(ROOT / "config" / "cell-twin.yaml"), "--images", "1", "--pattern", "9x6", "--square-mm", "10"
    )
    assert (
        short.returncode == 2 and "--images must be at least 2" in short.stderr
    )  # refused before any device is opened
