"""Calibration boards seen by the wrist camera: a printed chessboard at any pose, with exact corners.

Rays are cast through every raw (distorted) pixel as for the pallet, so perspective and lens
distortion are exact. The checker is box-filtered over each pixel's footprint on the board, in
closed form (the checker is a product of two square waves, and so is its box filter), then the
lens blur, the diffraction and the sensor noise of the pallet renderer are applied.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simulators.scene.render import Nuisances, Optics, _psf_blur, _sensor, camera_rays
from vision.camera import CameraModel
from vision.geometry import Array, apply_transform, invert_transform

BOARD_ALBEDO = (0.06, 0.88)  # black and white squares of a matte print
BACKGROUND_ALBEDO = 0.3


@dataclass(frozen=True)
class Chessboard:
    """`squares` (columns, rows) of `square_mm`, with a white margin; the board frame's origin is the
    first inner corner, x along the columns, y along the rows, z into the board (away from the camera)."""

    squares: tuple[int, int] = (10, 7)
    square_mm: float = 10.0
    margin_mm: float = 10.0

    @property
    def pattern(self) -> tuple[int, int]:
        """Inner corners per row and per column: what cv2.findChessboardCorners is given."""
        return self.squares[0] - 1, self.squares[1] - 1

    def corners_mm(self) -> Array:
        """Inner corners in the board frame, in cv2.findChessboardCorners' order (row by row)."""
        cols, rows = self.pattern
        xs, ys = np.meshgrid(np.arange(cols) * self.square_mm, np.arange(rows) * self.square_mm)
        return np.stack([xs.ravel(), ys.ravel(), np.zeros(cols * rows)], axis=1)


def _square_wave_box(x: np.ndarray, width: np.ndarray, period_half: float) -> np.ndarray:
    """The mean over [x - width/2, x + width/2] of a square wave of +-1 that is +1 on [0, period_half)."""
    def integral(t: np.ndarray) -> np.ndarray:
        return period_half - np.abs(np.mod(t, 2 * period_half) - period_half)

    width = np.maximum(width, 1e-6)
    return (integral(x + width / 2) - integral(x - width / 2)) / width


def render_board(camera: CameraModel, board: Chessboard, T_camera_board: Array, optics: Optics | None = None,
                 nuisances: Nuisances | None = None, seed: int = 0) -> np.ndarray:
    """A Mono8 image of the board at `T_camera_board` (board frame in the camera frame, mm)."""
    return expose(board_radiance(camera, board, T_camera_board, optics), nuisances, seed)


def expose(radiance: np.ndarray, nuisances: Nuisances | None = None, seed: int = 0) -> np.ndarray:
    """The sensor's image of a radiance: one draw of its noise per seed (a radiance renders once for many)."""
    return _sensor(radiance, nuisances or Nuisances(vignetting=0.1), np.random.default_rng([seed, 211]))


def board_radiance(camera: CameraModel, board: Chessboard, T_camera_board: Array, optics: Optics | None = None) -> np.ndarray:
    """The light reaching each pixel, lens blur and diffraction included, before the sensor."""
    optics = optics or Optics()
    rays = camera_rays(camera).astype(float)  # camera frame, one per raw pixel
    T_board_camera = invert_transform(np.asarray(T_camera_board, dtype=float))
    origin = T_board_camera[:3, 3]
    directions = rays @ T_board_camera[:3, :3].T
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -origin[2] / directions[..., 2]
    hit = np.isfinite(t) & (t > 0)
    x = origin[0] + t * directions[..., 0]
    y = origin[1] + t * directions[..., 1]
    footprint_x = np.abs(np.gradient(x, axis=1)) + np.abs(np.gradient(x, axis=0))
    footprint_y = np.abs(np.gradient(y, axis=1)) + np.abs(np.gradient(y, axis=0))
    s = board.square_mm
    checker = _square_wave_box(x + s, footprint_x, s) * _square_wave_box(y + s, footprint_y, s)  # +1 on the first square
    dark, light = BOARD_ALBEDO
    albedo = (light + dark) / 2 - (light - dark) / 2 * checker  # the first square (at the origin's -x, -y) is black
    cols, rows = board.squares
    inside_squares = (x > -s) & (x < (cols - 1) * s) & (y > -s) & (y < (rows - 1) * s)
    margin = board.margin_mm
    on_board = (x > -s - margin) & (x < (cols - 1) * s + margin) & (y > -s - margin) & (y < (rows - 1) * s + margin)
    radiance = np.where(inside_squares, albedo, np.where(on_board, light, BACKGROUND_ALBEDO))
    radiance = np.where(hit, radiance, BACKGROUND_ALBEDO).astype(np.float32)
    depth = float(np.abs(np.asarray(T_camera_board, dtype=float)[2, 3]))
    blur = float(optics.blur_circle_px(camera, np.array([depth]))[0])
    return _psf_blur(radiance, blur, optics.airy_diameter_px(camera))


def board_corners_px(camera: CameraModel, board: Chessboard, T_camera_board: Array) -> Array:
    """Where the inner corners truly lie in the raw image (N x 2)."""
    return camera.project(apply_transform(np.asarray(T_camera_board, dtype=float), board.corners_mm()))
