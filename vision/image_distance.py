"""Image distance from motion (thesis 4.4, eq. 4.15-4.19).

The camera looks straight down at a chessboard and moves purely along its axis. A square of R mm
that is p px across at distance z is p + dp px across dz nearer, and R i = p z = (p + dp)(z - dz),
so each such pair of images gives

    i = p dz (p + dp) / (R dp)                                                       (4.19)

and z = dz (p + dp) / dp (4.18), without knowing where the lens centre is. As in the thesis'
Tables 5.1-5.4, N pairs dz apart give N estimates; their mean, with Student's 95 % interval,
is the image distance. The squares measured in each image are those at the image centre, where
the lens distorts least.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vision.camera_calibration import chessboard_corners
from vision.errors import CalibrationError
from vision.stats import t_quantile_975

MIN_PAIRS = 3  # fewer gives no usable interval (Student's t at 1 degree of freedom is 12.7)
Z_MATCH_MM = 0.5  # two images are dz apart when their z differ by dz within this


@dataclass(frozen=True)
class ImageDistance:
    """The image distance i (px) with its 95 % interval, from `pairs` estimates dz_mm apart."""

    i_px: float
    low_px: float
    high_px: float
    pairs: int
    dz_mm: float
    sd_px: float  # of the single estimates
    board_mm: tuple[float, ...]  # the lens-to-board distance at the far image of each pair (eq. 4.18(2))

    @property
    def half_width_px(self) -> float:
        return (self.high_px - self.low_px) / 2


def central_square_px(image: np.ndarray, pattern: tuple[int, int], name: str = "image") -> float:
    """The side, in px, of the chessboard's squares at the image centre: the mean of the twelve edges of
    the four squares around the inner corner nearest it (four squares rather than the thesis' one:
    half the noise, and the lens distorts them no more)."""
    if min(pattern) < 3:
        raise CalibrationError(
            f"{name}: a board of {pattern[0]}x{pattern[1]} inner corners has no four squares around one corner"
        )
    grid = chessboard_corners(image, pattern, name).reshape(pattern[1], pattern[0], 2)
    height, width = image.shape[:2]
    inner = grid[1:-1, 1:-1]
    distance = np.linalg.norm(inner - np.array([(width - 1) / 2, (height - 1) / 2]), axis=2)
    r, c = (int(v) + 1 for v in np.unravel_index(int(np.argmin(distance)), distance.shape))
    block = grid[r - 1 : r + 2, c - 1 : c + 2]
    edges = np.concatenate(
        [np.linalg.norm(np.diff(block, axis=0), axis=2).ravel(), np.linalg.norm(np.diff(block, axis=1), axis=2).ravel()]
    )
    return float(edges.mean())


def pair_estimate(far_px: float, near_px: float, dz_mm: float, square_mm: float) -> tuple[float, float]:
    """Eq. 4.19 and 4.18(2) for one pair: (i in px, the lens-to-board distance at the far image in mm)."""
    grown = near_px - far_px
    if grown <= 0:
        raise CalibrationError(
            f"the square did not grow as the camera came {dz_mm:g} mm nearer ({far_px:.2f} -> {near_px:.2f} px): "
            "are the images' z the camera's distance from the board, larger when farther?"
        )
    return far_px * dz_mm * near_px / (square_mm * grown), dz_mm * near_px / grown


def image_distance(
    z_mm: list[float], square_px: list[float], square_mm: float, dz_mm: float, pairs: int | None = None
) -> ImageDistance:
    """The image distance from images at camera positions `z_mm` along the axis (larger: farther from the
    board) whose central square measured `square_px`; pairs dz_mm apart, the nearest-starting first,
    `pairs` of them (default: every pair there is)."""
    if len(z_mm) != len(square_px):
        raise CalibrationError(f"{len(z_mm)} positions for {len(square_px)} images")
    if not (math.isfinite(square_mm) and square_mm > 0 and math.isfinite(dz_mm) and dz_mm > 0):
        raise CalibrationError(f"the square size and dz must be positive, got {square_mm:g} mm and {dz_mm:g} mm")
    if pairs is not None and pairs < MIN_PAIRS:
        raise CalibrationError(f"{pairs} pairs asked for; at least {MIN_PAIRS} are needed")
    order = sorted(range(len(z_mm)), key=lambda k: z_mm[k])
    found = []
    for near in order:
        far = next((k for k in order if abs(z_mm[k] - z_mm[near] - dz_mm) <= Z_MATCH_MM), None)
        if far is not None:
            found.append(pair_estimate(square_px[far], square_px[near], dz_mm, square_mm))
    if pairs is not None:
        found = found[:pairs]
    if len(found) < max(MIN_PAIRS, pairs or 0):
        raise CalibrationError(
            f"{len(found)} pairs of images {dz_mm:g} mm apart among {len(z_mm)} images; "
            f"at least {max(MIN_PAIRS, pairs or 0)} are needed"
        )
    estimates = np.array([i for i, _ in found])
    mean, sd = float(estimates.mean()), float(estimates.std(ddof=1))
    half = t_quantile_975(len(estimates) - 1) * sd / math.sqrt(len(estimates))
    return ImageDistance(mean, mean - half, mean + half, len(estimates), dz_mm, sd, tuple(z for _, z in found))


@dataclass(frozen=True)
class ZCheck:
    """Thesis eq. 4.2 against the robot (fig. 5.5): each image's distance from the board by scaling,
    z = i R / p, against the nearest image's and the robot's travel since."""

    z1_mm: float  # the lens centre to the board at the nearest image, by eq. 4.2 (fitted over all images)
    residuals_mm: tuple[float, ...]  # per image, in the order given: measured z minus (z1 + the robot's travel)

    @property
    def worst_mm(self) -> float:
        return max(abs(r) for r in self.residuals_mm)

    @property
    def rms_mm(self) -> float:
        return math.sqrt(sum(r * r for r in self.residuals_mm) / len(self.residuals_mm))


def z_check(i_px: float, square_mm: float, z_mm: list[float], square_px: list[float]) -> ZCheck:
    """Whether the distances measured by scaling (eq. 4.2) with an image distance found otherwise (the
    camera file's fx) move as the robot moved the camera. Not with the i from the same images: that
    one absorbs a wrong square size or a move off the axis. A wrong fx or square size, or a camera
    not moving along its axis, shows as a residual growing with the travel."""
    measured = i_px * square_mm / np.asarray(square_px, dtype=float)
    travel = np.asarray(z_mm, dtype=float) - min(z_mm)
    z1 = float(np.mean(measured - travel))  # the least-squares z1: no one image's noise as the anchor
    return ZCheck(z1, tuple(float(r) for r in measured - (z1 + travel)))
