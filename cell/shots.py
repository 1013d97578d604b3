"""The overview's shot plan: a grid of views straight down over the pallet, from the first capture
distance, laid out so that any marker anywhere on the layer lies wholly inside at least one shot.

The plan is made for markers at the top surface (the camera `distance_mm` above them). A marker of a
lower layer stands farther from the camera and every shot sees more of its plane, so the plan holds
for it too: planning at the top surface is the conservative case.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vision.camera import CameraModel

# Kept between a marker and the image's edge, half on each side (5 mm): the white the detector needs
# around the black square, and the few millimetres the arm and the hand-eye transform may put a shot off.
MARGIN_MM = 10.0


@dataclass(frozen=True)
class ShotPlan:
    """Where the overview's shots are taken, what each sees, and whether together they leave no gap."""

    centres_mm: tuple[tuple[float, float], ...]  # pallet frame (x, y), along x first, then the next row
    grid: tuple[int, int]  # shots along the pallet's x, along its y
    footprint_mm: tuple[float, float, float, float]  # what a shot sees of the marker plane: x from, to; y from, to
    needed_mm: float  # the overlap a marker needs: its diagonal and the margin
    overlap_mm: float | None  # the least overlap of neighbouring shots; None: a single shot
    covers: bool  # False: the footprint is no wider than the needed overlap, and no number of shots covers

    @property
    def size_mm(self) -> tuple[float, float]:
        """A shot's footprint across x and across y (pallet frame)."""
        x0, x1, y0, y1 = self.footprint_mm
        return x1 - x0, y1 - y0


def footprint(camera: CameraModel, distance_mm: float) -> tuple[float, float, float, float]:
    """The largest rectangle (pallet frame, about the camera's axis: x from, to; y from, to) of a plane
    `distance_mm` straight below a camera of `look_at` (its x along the pallet's, its y against it) that
    lies wholly inside the image. Each side is where the image's edge, back-projected through the lens's
    distortion, comes nearest the axis: the corners of a barrel-distorted image reach farther out."""
    us, vs = np.arange(camera.width, dtype=float), np.arange(camera.height, dtype=float)
    w, h = us[-1], vs[-1]
    left, right, top, bottom = (
        camera.normalized(np.column_stack(np.broadcast_arrays(u, v))) * distance_mm
        for u, v in ((0.0, vs), (w, vs), (us, 0.0), (us, h))
    )
    # the camera's y (image down) is the pallet's -y: the image's top row sees the far side
    return (
        float(left[:, 0].max()),
        float(right[:, 0].min()),
        float(-bottom[:, 1].min()),
        float(-top[:, 1].max()),
    )


def _axis(length_mm: float, low: float, high: float, needed_mm: float) -> tuple[list[float], float | None]:
    """The camera positions along one side of the pallet, and the overlap of neighbouring shots (None: one
    shot). The outer shots reach half the margin past the walls: a marker against a wall keeps that half
    margin from the image's edge too."""
    span = length_mm + MARGIN_MM  # from half the margin before the wall to half the margin past the other
    width = high - low
    count = max(1, math.ceil((span - needed_mm) / (width - needed_mm) - 1e-9))
    if count == 1:
        return [length_mm / 2 - (low + high) / 2], None
    step = (span - width) / (count - 1)
    first = -MARGIN_MM / 2 - low
    return [first + i * step for i in range(count)], width - step


def plan_overview(camera: CameraModel, distance_mm: float, inner_mm: tuple[float, float], marker_mm: float) -> ShotPlan:
    """The fewest shots of a grid over the pallet's inner area whose neighbours overlap by at least a
    marker's diagonal (any in-plane rotation) and `MARGIN_MM`, evenly spaced; `marker_mm`: the side of the
    largest marker."""
    x0, x1, y0, y1 = footprint(camera, distance_mm)
    needed = math.sqrt(2.0) * marker_mm + MARGIN_MM
    if min(x1 - x0, y1 - y0) <= needed:
        return ShotPlan((), (0, 0), (x0, x1, y0, y1), needed, None, False)
    xs, overlap_x = _axis(inner_mm[0], x0, x1, needed)
    ys, overlap_y = _axis(inner_mm[1], y0, y1, needed)
    overlaps = [o for o in (overlap_x, overlap_y) if o is not None]
    centres = tuple((x, y) for y in ys for x in xs)
    return ShotPlan(centres, (len(xs), len(ys)), (x0, x1, y0, y1), needed, min(overlaps, default=None), True)
