"""Calibration boards seen by the wrist camera: a printed chessboard or ChArUco board at any pose.

Rays are cast through every raw (distorted) pixel as for the pallet, so perspective and lens
distortion are exact. The checker is box-filtered over each pixel's footprint on the board, in
closed form (the checker is a product of two square waves, and so is its box filter), then the
lens blur, the diffraction and the sensor noise of the pallet renderer are applied.
"""

from __future__ import annotations

import cv2
import numpy as np

from simulators.scene.render import BOARD_ALBEDO, Nuisances, Optics, _psf_blur, _sensor, camera_rays, chessboard_albedo
from simulators.scene.world import Chessboard
from vision.camera import CameraModel
from vision.camera_calibration import Board
from vision.geometry import Array, invert_transform

BACKGROUND_ALBEDO = 0.3


CHARUCO_PX_PER_MM = 8.0  # the printed ChArUco board's texture: finer than any pixel's footprint on it


def charuco_radiance(
    camera: CameraModel, board: Board, T_camera_board: Array, optics: Optics | None = None
) -> np.ndarray:
    """The light reaching each pixel from a ChArUco board (`board.kind` charuco), rendered at twice the
    resolution and binned (its markers have no closed-form box filter), then blurred as `board_radiance`."""
    optics = optics or Optics()
    fine = CameraModel(
        (camera.width * 2, camera.height * 2),
        np.diag([2.0, 2.0, 1.0]) @ camera.camera_matrix + np.array([[0, 0, 0.5], [0, 0, 0.5], [0, 0, 0]]),
        camera.dist_coeffs,
        camera.pixel_size_um,
    )
    width_mm, height_mm = board.squares[0] * board.square_mm, board.squares[1] * board.square_mm
    size = (int(round(width_mm * CHARUCO_PX_PER_MM)), int(round(height_mm * CHARUCO_PX_PER_MM)))
    dark, light = BOARD_ALBEDO
    texture = board.charuco().generateImage(size, marginSize=0).astype(np.float32) / 255.0 * (light - dark) + dark
    x, y, hit = _board_coordinates(fine, T_camera_board)
    on_board = hit & (x >= 0) & (x < width_mm) & (y >= 0) & (y < height_mm)
    sampled = cv2.remap(
        texture,
        (x * CHARUCO_PX_PER_MM - 0.5).astype(np.float32),
        (y * CHARUCO_PX_PER_MM - 0.5).astype(np.float32),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    )
    radiance = np.where(on_board, sampled, BACKGROUND_ALBEDO).astype(np.float32)
    radiance = np.asarray(cv2.resize(radiance, camera.image_size, interpolation=cv2.INTER_AREA), dtype=np.float32)
    return _lens(camera, radiance, T_camera_board, optics)


def _board_coordinates(camera: CameraModel, T_camera_board: Array) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where each raw pixel's ray meets the board plane, in board mm, and whether it does (in front)."""
    rays = camera_rays(camera).astype(float)
    T_board_camera = invert_transform(np.asarray(T_camera_board, dtype=float))
    origin = T_board_camera[:3, 3]
    directions = rays @ T_board_camera[:3, :3].T
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -origin[2] / directions[..., 2]
    hit = np.isfinite(t) & (t > 0)
    return origin[0] + t * directions[..., 0], origin[1] + t * directions[..., 1], hit


def _lens(camera: CameraModel, radiance: np.ndarray, T_camera_board: Array, optics: Optics) -> np.ndarray:
    """Defocus at the board's distance along the axis, and diffraction."""
    depth = float(np.abs(np.asarray(T_camera_board, dtype=float)[2, 3]))
    blur = float(optics.blur_circle_px(camera, np.array([depth]))[0])
    return _psf_blur(radiance, blur, optics.airy_diameter_px(camera))


def render_board(
    camera: CameraModel,
    board: Chessboard,
    T_camera_board: Array,
    optics: Optics | None = None,
    nuisances: Nuisances | None = None,
    seed: int = 0,
) -> np.ndarray:
    """A Mono8 image of the board at `T_camera_board` (board frame in the camera frame, mm)."""
    return expose(board_radiance(camera, board, T_camera_board, optics), nuisances, seed)


def expose(radiance: np.ndarray, nuisances: Nuisances | None = None, seed: int = 0) -> np.ndarray:
    """The sensor's image of a radiance: one draw of its noise per seed (a radiance renders once for many)."""
    return _sensor(radiance, nuisances or Nuisances(vignetting=0.1), np.random.default_rng([seed, 211]))


def board_radiance(
    camera: CameraModel, board: Chessboard, T_camera_board: Array, optics: Optics | None = None
) -> np.ndarray:
    """The light reaching each pixel, lens blur and diffraction included, before the sensor."""
    x, y, hit = _board_coordinates(camera, T_camera_board)
    on_board, albedo = chessboard_albedo(board, x, y)
    radiance = np.where(hit & on_board, albedo, BACKGROUND_ALBEDO).astype(np.float32)
    return _lens(camera, radiance, T_camera_board, optics or Optics())
