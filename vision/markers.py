"""Marker detection (ArUco / AprilTag via cv2.aruco) and marker pose by square-marker PnP."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from vision.camera import CameraModel
from vision.geometry import Array, make_transform
from vision.recipes import Recipe, RecipeBook


@dataclass(frozen=True)
class MarkerDetection:
    dictionary: str
    marker_id: int
    corners_px: Array  # 4 x 2 raw pixels, OpenCV order TL, TR, BR, BL
    T_camera_marker: Array  # marker frame of docs/recipes.md, mm
    reprojection_px: float
    recipe: Recipe | None

    @property
    def center_mm(self) -> Array:
        return self.T_camera_marker[:3, 3].copy()

    @property
    def yaw_deg(self) -> float:
        """The marker's x axis in the camera's x-y plane, from +x toward +y."""
        x = self.T_camera_marker[:3, 0]
        return math.degrees(math.atan2(x[1], x[0]))


DETECTION_SCALE = 2  # markers are found on an image this many times smaller, their corners refined on the full one
_CORNER_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.01)


@lru_cache(maxsize=16)
def _detector(dictionary: str) -> cv2.aruco.ArucoDetector:
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE
    params.adaptiveThreshWinSizeMin = 5
    params.adaptiveThreshWinSizeMax = 25
    params.adaptiveThreshWinSizeStep = 10
    return cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary)), params)


def _find(image: np.ndarray, small: np.ndarray, dictionary: str) -> list[tuple[Array, int]]:
    """(corners in full-image raw pixels, id) of each marker of the dictionary."""
    corners, ids, _ = _detector(dictionary).detectMarkers(small)
    if ids is None:
        return []
    found = []
    for quad, marker_id in zip(corners, ids.ravel(), strict=True):
        full = ((quad.reshape(4, 1, 2) + 0.5) * DETECTION_SCALE - 0.5).astype(np.float32)
        side = float(np.min(np.linalg.norm(full[:, 0] - np.roll(full[:, 0], 1, axis=0), axis=1)))
        window = int(max(2, min(6, side / 12)))
        cv2.cornerSubPix(image, full, (window, window), (-1, -1), _CORNER_CRITERIA)
        found.append((full.reshape(4, 2).astype(float), int(marker_id)))
    return found


def marker_object_points(size_mm: float) -> Array:
    h = size_mm / 2
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def marker_pose(corners_px: Array, size_mm: float, camera: CameraModel) -> tuple[Array, float]:
    """T_camera_marker by IPPE for squares; of its two solutions the one facing the camera and fitting best."""
    obj = marker_object_points(size_mm)
    count, rvecs, tvecs, errors = cv2.solvePnPGeneric(
        obj,
        corners_px.reshape(4, 1, 2).astype(np.float64),
        camera.camera_matrix,
        camera.dist_coeffs,
        flags=cv2.SOLVEPNP_IPPE_SQUARE,
    )
    best: tuple[float, Array] | None = None
    for rvec, tvec, error in zip(rvecs, tvecs, np.ravel(errors), strict=True):
        rotation, _ = cv2.Rodrigues(rvec)
        transform = make_transform(rotation, tvec.ravel())
        facing = rotation[:, 2] @ tvec.ravel() < 0  # the printed face (+z) looks back at the camera
        score = float(error) + (0.0 if facing else 1e6)
        if best is None or score < best[0]:
            best = (score, transform)
    assert best is not None
    return best[1], float(min(np.ravel(errors)))


def detect_markers(
    image: np.ndarray,
    camera: CameraModel,
    recipes: RecipeBook | None,
    size_mm: float = 30.0,
    dictionary: str = "DICT_4X4_250",
) -> list[MarkerDetection]:
    """All markers of the recipes' dictionaries, with their poses; without recipes, those of `dictionary`,
    `size_mm` wide."""
    dictionaries = recipes.dictionaries if recipes is not None and recipes.recipes else (dictionary,)
    small = cv2.resize(
        image, (image.shape[1] // DETECTION_SCALE, image.shape[0] // DETECTION_SCALE), interpolation=cv2.INTER_AREA
    )
    found: list[MarkerDetection] = []
    for name in dictionaries:
        for quad, marker_id in _find(image, small, name):
            recipe = recipes.by_marker(name, marker_id) if recipes is not None else None
            side = recipe.marker.size_mm if recipe is not None else size_mm
            transform, error = marker_pose(quad, side, camera)
            found.append(MarkerDetection(name, marker_id, quad, transform, error, recipe))
    return found
