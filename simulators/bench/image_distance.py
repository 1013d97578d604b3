"""`wicket-cell bench image-distance`: image distance from motion (thesis 4.4) on simulated chessboard images.

The thesis' experiment on the twin's camera: 30 images of a chessboard, the camera moving straight up
from the second capture distance in 10 mm steps. Its Tables 5.1-5.2 again (N pairs dz apart, the
mean and 95 % interval of eq. 4.19), against the camera's true image distance and against OpenCV's
calibrateCamera on views of a larger board; then how often the 95 % interval holds the truth when
the experiment is run again, the board laid down anew and new sensor noise (one seed per run).
"""

from __future__ import annotations

import argparse
import json

import cv2
import numpy as np

from simulators.bench.tables import markdown
from simulators.scene.boards import board_radiance, expose
from simulators.scene.render import Optics
from simulators.scene.world import Chessboard
from vision.camera import CameraModel
from vision.camera_calibration import Board
from vision.config import WIDE_CAMERA, load_camera
from vision.errors import CalibrationError
from vision.geometry import Array, make_transform
from vision.image_distance import central_square_px, image_distance

MOTION_BOARD = Chessboard((10, 7), 10.0)  # the thesis' 10 mm squares
VIEWS_BOARD = Chessboard((14, 10), 15.0)  # for calibrateCamera: one that fills the image
OPTICS = Optics(f_number=11.0, focus_distance_mm=400.0)
DZ_ROWS = (10, 50, 100, 150, 200)  # Table 5.1: 10 pairs
N_ROWS = (5, 10, 15, 20)  # Table 5.2: dz 100 mm
SEED_BASE = 600_000  # kept out of the tests' seeds (tests/test_bench_seeds.py)
COVERED = ((10, 100), (10, 200), (20, 100))  # (pairs, dz) whose interval is checked over the seeds


def motion_radiances(
    camera: CameraModel,
    start_mm: float,
    step_mm: float,
    images: int,
    offset_mm: tuple[float, float] = (3.0, -2.0),
    turn_deg: float = 0.0,
) -> tuple[list[float], list[np.ndarray]]:
    """The board straight below the camera at each height, off the axis by `offset_mm` and turned about it
    by `turn_deg` (as laid by hand)."""
    rotation, _ = cv2.Rodrigues(np.array([0.0, 0.0, np.radians(turn_deg)]))
    centre = MOTION_BOARD.centre_mm
    heights = [start_mm + step_mm * k for k in range(images)]
    radiances = [
        board_radiance(
            camera, MOTION_BOARD, make_transform(rotation, np.array([*offset_mm, z]) - rotation @ centre), OPTICS
        )
        for z in heights
    ]
    return heights, radiances


def laid_anew(seed: int) -> tuple[CameraModel, list[float], list[float]]:
    """One more run of the experiment: the board laid down again (off the axis by up to 5 mm, turned by up
    to 5 deg, the first height within 5 mm of 300) and new sensor noise, on the camera's middle 800 x 600
    pixels (the board's squares sit there; a quarter of the pixels to render)."""
    full = load_camera(WIDE_CAMERA)
    matrix = full.camera_matrix.copy()
    matrix[0, 2] -= (full.width - 800) / 2
    matrix[1, 2] -= (full.height - 600) / 2
    camera = CameraModel((800, 600), matrix, full.dist_coeffs, full.pixel_size_um)
    rng = np.random.default_rng([seed, 17])
    heights, radiances = motion_radiances(
        camera, 300.0 + rng.uniform(-5, 5), 10.0, 30, tuple(rng.uniform(-5, 5, 2)), rng.uniform(-5, 5)
    )
    return camera, heights, squares(radiances, seed)


def views(camera: CameraModel) -> list[Array]:
    """Poses of the larger board for calibrateCamera: tilted up to 30 degrees, at 350-500 mm, spread over the image."""
    poses = []
    for k, (ax, ay, dx, dy, z) in enumerate(
        [
            (0, 0, 0, 0, 400),
            (25, 0, 0, 0, 420),
            (-25, 0, 0, 0, 420),
            (0, 25, 0, 0, 420),
            (0, -25, 0, 0, 420),
            (18, 18, 30, 20, 450),
            (-18, 18, -30, 20, 450),
            (18, -18, 30, -20, 450),
            (-18, -18, -30, -20, 450),
            (0, 0, 60, 40, 500),
            (0, 0, -60, -40, 500),
            (30, 0, 0, 30, 480),
            (0, 30, 40, 0, 480),
            (10, -10, 0, 0, 350),
        ]
    ):
        rotation, _ = cv2.Rodrigues(np.radians([ax, ay, 5.0 * (k % 3 - 1)]))
        poses.append(make_transform(rotation, np.array([dx, dy, z]) - rotation @ VIEWS_BOARD.centre_mm))
    return poses


def opencv_focal_px(camera: CameraModel, seed: int) -> dict:
    """calibrateCamera on the larger board's views: its fx, fy and reprojection error."""
    board = Board("chessboard", VIEWS_BOARD.squares, VIEWS_BOARD.square_mm)
    object_points, image_points = [], []
    for k, pose in enumerate(views(camera)):
        try:
            objects, pixels = board.detect(
                expose(board_radiance(camera, VIEWS_BOARD, pose, OPTICS), seed=seed * 100 + k), f"view {k}"
            )
        except CalibrationError:
            continue
        object_points.append(objects)
        image_points.append(pixels)
    rms, matrix, _, _, _ = cv2.calibrateCamera(object_points, image_points, camera.image_size, None, None)
    return {
        "fx_px": float(matrix[0, 0]),
        "fy_px": float(matrix[1, 1]),
        "rms_px": float(rms),
        "views": len(image_points),
    }


def squares(radiances: list[np.ndarray], seed: int) -> list[float]:
    return [
        central_square_px(expose(r, seed=seed * 1000 + k), MOTION_BOARD.pattern, f"image {k}")
        for k, r in enumerate(radiances)
    ]


def run(
    seeds: int, images: int = 30, start_mm: float = 300.0, step_mm: float = 10.0, first_seed: int = SEED_BASE
) -> dict:
    camera = load_camera(WIDE_CAMERA)
    truth = camera.camera_matrix[0, 0]
    heights, radiances = motion_radiances(camera, start_mm, step_mm, images)
    first = squares(radiances, 0)
    opencv = opencv_focal_px(camera, 0)

    def row(pairs: int, dz: float) -> dict:
        found = image_distance(heights, first, MOTION_BOARD.square_mm, dz, pairs)
        return {
            "pairs": pairs,
            "dz_mm": dz,
            "i_px": found.i_px,
            "low_px": found.low_px,
            "high_px": found.high_px,
            "half_width_px": found.half_width_px,
            "off_truth_pct": 100 * (found.i_px / truth - 1),
            "off_opencv_pct": 100 * (found.i_px / opencv["fx_px"] - 1),
        }

    held = {f"{n}x{dz}": 0 for n, dz in COVERED}
    for seed in range(first_seed, first_seed + seeds):
        camera_crop, laid_heights, measured = laid_anew(seed)
        for n, dz in COVERED:
            found = image_distance(laid_heights, measured, MOTION_BOARD.square_mm, dz, n)
            held[f"{n}x{dz}"] += found.low_px <= camera_crop.camera_matrix[0, 0] <= found.high_px
    return {
        "truth_px": truth,
        "opencv": opencv,
        "images": images,
        "start_mm": start_mm,
        "step_mm": step_mm,
        "by_dz": [row(10, dz) for dz in DZ_ROWS],
        "by_pairs": [row(n, 100) for n in N_ROWS],
        "coverage": {key: count / seeds for key, count in held.items()},
        "seeds": seeds,
    }


def _table(rows: list[dict]) -> str:
    return markdown(
        ["pairs", "dz mm", "i px", "95 % interval px", "+-", "vs truth", "vs calibrateCamera"],
        [
            [
                str(r["pairs"]),
                f"{r['dz_mm']:g}",
                f"{r['i_px']:.1f}",
                f"{r['low_px']:.1f} - {r['high_px']:.1f}",
                f"{r['half_width_px']:.1f}",
                f"{r['off_truth_pct']:+.2f} %",
                f"{r['off_opencv_pct']:+.2f} %",
            ]
            for r in rows
        ],
    )


def main(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument(
        "--seeds", type=int, default=100, help="runs of the experiment for the interval's coverage (default 100)"
    )
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if args.seeds < 1:
        parser.error("--seeds must be at least 1")
    report = run(args.seeds)
    if args.json:
        print(json.dumps(report, indent=1))
        return 0
    cv = report["opencv"]
    print(
        f"Image distance from motion: {report['images']} images from {report['start_mm']:g} mm up in "
        f"{report['step_mm']:g} mm steps, "
        f"the twin's 8 mm camera (true i = {report['truth_px']:g} px)"
    )
    print(
        f"calibrateCamera on {cv['views']} views of a {VIEWS_BOARD.squares[0]}x{VIEWS_BOARD.squares[1]} board: "
        f"fx {cv['fx_px']:.1f} px, fy {cv['fy_px']:.1f} px, reprojection {cv['rms_px']:.3f} px\n"
    )
    print("10 pairs, dz changing (Table 5.1):\n")
    print(_table(report["by_dz"]))
    print("\ndz 100 mm, pairs changing (Table 5.2):\n")
    print(_table(report["by_pairs"]))
    print(f"\nThe 95 % interval holds the true i, over {report['seeds']} runs (the board laid anew, new noise):")
    for key, share in report["coverage"].items():
        pairs, dz = key.split("x")
        print(f"- {pairs} pairs {dz} mm apart: {100 * share:.0f} %")
    return 0
