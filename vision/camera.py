"""Pinhole camera with OpenCV lens distortion: project, back-project, undistort, rays.

Everything is in the OpenCV camera frame (x right, y down, z along the optical axis), mm.
Pixel coordinates are raw (distorted) image pixels unless a name says otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

# Iterative undistortion to far below a hundredth of a pixel: the default of a fixed five iterations in
# cv2.undistortPoints leave errors of a tenth of a pixel at the corners of a strongly distorted lens.
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics of one camera: image size, camera matrix, distortion, optional pixel size."""

    image_size: tuple[int, int]  # width, height in px
    camera_matrix: Array = field(repr=False)
    dist_coeffs: Array = field(repr=False)
    pixel_size_um: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "camera_matrix", np.asarray(self.camera_matrix, dtype=float).reshape(3, 3))
        object.__setattr__(self, "dist_coeffs", np.asarray(self.dist_coeffs, dtype=float).ravel())

    @property
    def width(self) -> int:
        return self.image_size[0]

    @property
    def height(self) -> int:
        return self.image_size[1]

    @property
    def focal_px(self) -> float:
        """Mean of fx and fy: the image distance i of the thesis, in pixels."""
        return float((self.camera_matrix[0, 0] + self.camera_matrix[1, 1]) / 2.0)

    @property
    def principal_point(self) -> Array:
        return self.camera_matrix[:2, 2].copy()

    @property
    def image_distance_mm(self) -> float | None:
        """The image distance i in mm (for a lens focused near, larger than its focal length)."""
        return None if self.pixel_size_um is None else self.focal_px * self.pixel_size_um / 1000.0

    def with_distortion(self, dist_coeffs: ArrayLike) -> CameraModel:
        return CameraModel(self.image_size, self.camera_matrix, np.asarray(dist_coeffs, float), self.pixel_size_um)

    def project(self, points_cam: ArrayLike) -> Array:
        """Raw pixel coordinates (N x 2) of points (N x 3) in the camera frame."""
        points = np.asarray(points_cam, dtype=float).reshape(-1, 3)
        pixels, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), self.camera_matrix, self.dist_coeffs)
        return np.asarray(pixels, dtype=float).reshape(-1, 2)

    def normalized(self, pixels: ArrayLike) -> Array:
        """Undistorted normalised coordinates (x/z, y/z) of raw pixels (N x 2)."""
        px = np.ascontiguousarray(np.asarray(pixels, dtype=float).reshape(-1, 1, 2))
        if not np.any(self.dist_coeffs):
            k = self.camera_matrix
            return (px.reshape(-1, 2) - k[:2, 2]) / np.array([k[0, 0], k[1, 1]])
        out = cv2.undistortPoints(px, self.camera_matrix, self.dist_coeffs, None, None, None, _UNDISTORT_CRITERIA)
        return np.asarray(out, dtype=float).reshape(-1, 2)

    def undistort_pixels(self, pixels: ArrayLike) -> Array:
        """Pixels of an ideal (distortion-free) camera with the same camera matrix."""
        xy = self.normalized(pixels)
        k = self.camera_matrix
        return np.column_stack([k[0, 0] * xy[:, 0] + k[0, 2], k[1, 1] * xy[:, 1] + k[1, 2]])

    def distort_pixels(self, pixels: ArrayLike) -> Array:
        """Raw pixels of ideal (distortion-free) pixels: the inverse of `undistort_pixels`."""
        px = np.asarray(pixels, dtype=float).reshape(-1, 2)
        k = self.camera_matrix
        xy = (px - k[:2, 2]) / np.array([k[0, 0], k[1, 1]])
        return self.project(np.column_stack([xy, np.ones(len(xy))]))

    def rays(self, pixels: ArrayLike) -> Array:
        """Unit viewing directions (N x 3) through raw pixels."""
        xy = self.normalized(pixels)
        rays = np.column_stack([xy, np.ones(len(xy))])
        return rays / np.linalg.norm(rays, axis=1, keepdims=True)

    def backproject(self, pixels: ArrayLike, depth_mm: ArrayLike) -> Array:
        """Points (N x 3) seen at raw pixels whose z in the camera frame is `depth_mm`."""
        xy = self.normalized(pixels)
        z = np.broadcast_to(np.asarray(depth_mm, dtype=float), (len(xy),))
        return np.column_stack([xy * z[:, None], z])

    def backproject_to_plane(self, pixels: ArrayLike, plane_point: ArrayLike, plane_normal: ArrayLike) -> Array:
        """Points (N x 3) where the rays through raw pixels meet a plane (camera frame)."""
        return intersect_rays_plane(np.zeros(3), self.rays(pixels), plane_point, plane_normal)

    def pixel_grid_rays(self, step: int = 1) -> Array:
        """Unit rays for every `step`-th raw pixel centre, shape (H', W', 3); for renderers."""
        us = np.arange(0, self.width, step, dtype=float)
        vs = np.arange(0, self.height, step, dtype=float)
        grid = np.stack(np.meshgrid(us, vs), axis=-1).reshape(-1, 2)
        return self.rays(grid).reshape(len(vs), len(us), 3)


def intersect_rays_plane(
    origin: ArrayLike, directions: ArrayLike, plane_point: ArrayLike, plane_normal: ArrayLike
) -> Array:
    """Intersections of rays origin + t * d (d: N x 3) with a plane; NaN where parallel."""
    o = np.asarray(origin, dtype=float)
    d = np.asarray(directions, dtype=float).reshape(-1, 3)
    n = np.asarray(plane_normal, dtype=float)
    denom = d @ n
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((np.asarray(plane_point, dtype=float) - o) @ n) / denom
    t = np.where(np.abs(denom) < 1e-12, np.nan, t)
    return o + t[:, None] * d
