"""Hand-eye calibration, eye in hand: where the camera sits on the flange (T_tool_camera, mm).

From views of a fixed board, each with the flange pose the robot reported (T_base_flange) and the
board's pose the camera saw (T_camera_board, by solvePnP with the calibrated camera), OpenCV's
calibrateHandEye solves T_flange_camera with each of its methods. Each answer is judged by how still
it keeps the board: T_base_board = T_base_flange X T_camera_board must be the same from every view,
so its spread over the views (mm and deg) is the residual. The methods are compared and the one with
the least residual kept.

A pose set must turn the camera about at least two different axes: rotations about one axis leave
the translation along it undetermined.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from vision.camera import CameraModel
from vision.camera_calibration import Board
from vision.errors import CalibrationError
from vision.geometry import (
    Array,
    invert_transform,
    look_at,
    make_transform,
    rot_z,
    rotation_angle_rad,
    rotation_vector,
    unit,
)

METHODS = {
    "tsai": cv2.CALIB_HAND_EYE_TSAI,
    "park": cv2.CALIB_HAND_EYE_PARK,
    "horaud": cv2.CALIB_HAND_EYE_HORAUD,
    "andreff": cv2.CALIB_HAND_EYE_ANDREFF,
    "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
}
MIN_POSES = 3
MIN_TURN_DEG = 5.0  # relative rotations smaller than this say nothing of their axis
MIN_AXIS_SPREAD_DEG = 10.0  # the relative rotations' axes must differ by at least this much


@dataclass(frozen=True)
class HandEyeFit:
    method: str
    T_flange_camera: Array
    residual_mm: float  # RMS spread of the board's position in the base frame over the views
    residual_deg: float  # RMS spread of its orientation


@dataclass(frozen=True)
class HandEye:
    fits: tuple[HandEyeFit, ...]  # every method that found one, best first
    failed: dict[str, str]  # the methods that did not, and why

    @property
    def best(self) -> HandEyeFit:
        return self.fits[0]


def board_pose(board: Board, camera: CameraModel, image: np.ndarray, name: str) -> Array:
    """The board's frame in the camera frame (mm), by solvePnP on its corners; CalibrationError if not found."""
    objects, pixels = board.detect(image, name)
    ok, rvec, tvec = cv2.solvePnP(objects, pixels, camera.camera_matrix, camera.dist_coeffs)
    if not ok:
        raise CalibrationError(f"{name}: the board's pose could not be solved")
    return make_transform(cv2.Rodrigues(rvec)[0], tvec.ravel())


def check_poses(T_base_flange: list[Array]) -> None:
    """Refuse a pose set that cannot determine the transform (too few, or turning about one axis only)."""
    if len(T_base_flange) < MIN_POSES:
        raise CalibrationError(
            f"{len(T_base_flange)} poses; at least {MIN_POSES} are needed (10 or more, rich in rotation, are better)"
        )
    axes = []
    for a in T_base_flange:
        for b in T_base_flange:
            vector = rotation_vector(a[:3, :3].T @ b[:3, :3])
            if math.degrees(float(np.linalg.norm(vector))) >= MIN_TURN_DEG:
                axes.append(unit(vector))
    if not axes:
        raise CalibrationError(
            f"the poses turn the camera by less than {MIN_TURN_DEG:g} deg from each other: "
            "the rotation between views is what determines the transform"
        )
    spread = max(math.degrees(math.acos(min(1.0, abs(float(axes[0] @ axis))))) for axis in axes)
    if spread < MIN_AXIS_SPREAD_DEG:
        raise CalibrationError(
            f"the poses turn the camera about one axis only (their axes within {spread:.1f} deg of each other): "
            "the offset along that axis cannot be determined; add turns about another axis"
        )


def board_spread(
    T_base_flange: list[Array], T_camera_board: list[Array], T_flange_camera: Array
) -> tuple[float, float]:
    """RMS of the board's position (mm) and orientation (deg) in the base frame about their mean, over the views."""
    boards = [flange @ T_flange_camera @ board for flange, board in zip(T_base_flange, T_camera_board, strict=True)]
    positions = np.array([b[:3, 3] for b in boards])
    distances = np.linalg.norm(positions - positions.mean(axis=0), axis=1)
    u, _, vt = np.linalg.svd(sum(b[:3, :3] for b in boards))
    mean_rotation = u @ vt
    angles = [math.degrees(rotation_angle_rad(mean_rotation.T @ b[:3, :3])) for b in boards]
    return float(np.sqrt(np.mean(distances**2))), float(np.sqrt(np.mean(np.square(angles))))


def solve(T_base_flange: list[Array], T_camera_board: list[Array]) -> HandEye:
    """T_flange_camera by every calibrateHandEye method, compared by the board's spread."""
    if len(T_base_flange) != len(T_camera_board):
        raise CalibrationError(f"{len(T_base_flange)} robot poses for {len(T_camera_board)} board poses")
    check_poses(T_base_flange)
    args = (
        [t[:3, :3] for t in T_base_flange],
        [t[:3, 3] for t in T_base_flange],
        [t[:3, :3] for t in T_camera_board],
        [t[:3, 3] for t in T_camera_board],
    )
    fits, failed = [], {}
    for name, method in METHODS.items():
        try:
            rotation, translation = cv2.calibrateHandEye(*args, method=method)
        except cv2.error as error:
            failed[name] = str(error).strip().splitlines()[-1]
            continue
        X = make_transform(rotation, np.asarray(translation).ravel())
        if not np.all(np.isfinite(X)):
            failed[name] = "no finite transform"
            continue
        fits.append(HandEyeFit(name, X, *board_spread(T_base_flange, T_camera_board, X)))
    if not fits:
        raise CalibrationError(f"no calibrateHandEye method found a transform from these poses: {failed}")
    fits.sort(key=lambda f: (f.residual_mm, f.residual_deg))
    return HandEye(tuple(fits), failed)


def poses_around(
    T_base_board: Array,
    T_flange_camera: Array,
    distance_mm: float,
    tilt_deg: float = 25.0,
    count: int = 12,
    rolls_deg: Sequence[float] | None = None,
) -> list[Array]:
    """Flange poses that look at the board's origin from `distance_mm`, tilted up to `tilt_deg` all round
    and rolled about the view (by `rolls_deg`, one per pose; by default 20 deg * sin(3 azimuth), which three
    poses would all meet at 0): rich in rotation, small in translation."""
    if count < MIN_POSES:
        raise CalibrationError(f"{count} poses; at least {MIN_POSES} are needed")
    if rolls_deg is not None and len(rolls_deg) != count:
        raise CalibrationError(f"{len(rolls_deg)} rolls for {count} poses")
    T_camera_flange = invert_transform(T_flange_camera)
    poses = []
    for k in range(count):
        azimuth = 2 * math.pi * k / count
        tilt = math.radians(tilt_deg) * (1.0 if k % 2 == 0 else 0.6)
        view = np.array(
            [math.sin(tilt) * math.cos(azimuth), math.sin(tilt) * math.sin(azimuth), -math.cos(tilt)]
        )  # board to camera, board frame
        T_board_camera = look_at(view * distance_mm, np.zeros(3), down_hint=(0.0, 1.0, 0.0))
        roll = 20.0 * math.sin(3 * azimuth) if rolls_deg is None else rolls_deg[k]
        T_board_camera[:3, :3] = T_board_camera[:3, :3] @ rot_z(math.radians(roll))  # rolled about the view
        poses.append(T_base_board @ T_board_camera @ T_camera_flange)
    return poses
