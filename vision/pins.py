"""Pin detection and measurement.

1. Candidates: the contrast conversion of thesis sec. 3.3.5 (grey levels above the bag's own level
   are clipped, which removes bright reflections), a dark-blob threshold and shape filters, on a
   reduced image for speed.
2. Edges: the head's outline refined to sub-pixel precision along its normals (the maximum of the
   directional derivative, parabolic interpolation), with robust outlier rejection.
3. Pose: the full-perspective circle pose of the head's upper face from its conic (two solutions),
   in undistorted coordinates. Each solution starts a Levenberg-Marquardt fit of the head's whole
   predicted outline (the convex hull of its upper and lower rims: the head's thickness is
   modelled) to all edge points; the solution whose outline fits best is chosen.
4. The thesis' own model alongside (z from scaling, eq. 4.2; x, y for that z, eq. 4.9; theta from the
   axis ratio, eq. 4.21; gripping point, eq. 4.23/4.24), for comparison.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from vision.camera import CameraModel
from vision.conic import CirclePose, Ellipse, circle_poses, conic_distance, conic_to_ellipse, fit_conic, fit_ellipse, image_of_circle
from vision.geometry import Array, circle_points, cross3, orthonormal_basis
from vision.recipes import DEFAULT_PIN, PinSpec

MIN_EDGE_POINTS = 24


@dataclass(frozen=True)
class ThesisEstimate:
    """The thesis' scaling model: valid when the pin sits at the image centre."""

    top_center_mm: Array
    theta_deg: float
    grip_point_mm: Array


@dataclass(frozen=True)
class PinMeasurement:
    top_center_mm: Array  # centre of the head's upper face, camera frame
    axis: Array  # unit, from the gripping point toward the top
    theta_deg: float  # between axis and the camera's -z
    grip_point_mm: Array
    ellipse_px: Ellipse  # image of the upper rim, raw pixels
    edge_points: int
    residual_px: float  # RMS distance of the edges to the predicted outline
    alternative_residual_px: float  # the same for the other circle-pose solution
    thesis: ThesisEstimate

    @property
    def pixel(self) -> tuple[float, float]:
        return self.ellipse_px.center


@dataclass(frozen=True)
class Blob:
    """A dark, roughly elliptical region that may be a pin head (raw pixels)."""

    ellipse: Ellipse
    area_px: float


def contrast_converted(image: np.ndarray) -> tuple[np.ndarray, float, float]:
    """The image with every grey level above the bag's median clipped to it; and the dark and bag levels."""
    values = image.ravel()[::7]
    bag = float(np.median(values))
    dark = float(np.percentile(values, 0.5))
    return np.minimum(image, np.uint8(bag)), dark, bag


def find_blobs(image: np.ndarray, diameter_px: tuple[float, float]) -> list[Blob]:
    """Dark elliptical blobs whose major axis lies in `diameter_px` (raw pixels)."""
    scale = 1
    while diameter_px[0] / (scale * 2) >= 16 and scale < 8:
        scale *= 2
    small = cv2.resize(image, (image.shape[1] // scale, image.shape[0] // scale), interpolation=cv2.INTER_AREA) if scale > 1 else image
    clipped, dark, bag = contrast_converted(small)
    if bag - dark < 25:
        return []
    threshold = dark + 0.45 * (bag - dark)
    binary = (clipped < threshold).astype(np.uint8)
    binary = cv2.morphologyEx(binary, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    contours, _ = cv2.findContours(binary, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    blobs = []
    lo, hi = diameter_px
    for contour in contours:
        if len(contour) < 8:
            continue
        area = cv2.contourArea(contour) * scale * scale
        if not (0.08 * math.pi * lo * lo / 4 <= area <= 1.3 * math.pi * hi * hi / 4):
            continue
        hull_area = cv2.contourArea(cv2.convexHull(contour)) * scale * scale
        if hull_area <= 0 or area / hull_area < 0.85:
            continue
        points = (contour.reshape(-1, 2).astype(np.float32) + 0.5) * scale - 0.5
        ellipse = fit_ellipse(points)
        major, minor = ellipse.axes
        if not (lo <= major <= hi) or minor < 0.12 * major:
            continue
        if abs(math.pi * major * minor / 4 - area) > 0.25 * area:
            continue  # not elliptical (two blobs merged, a blob cut by the image edge)
        blobs.append(Blob(ellipse, area))
    return blobs


def _subpixel_edges(image: np.ndarray, ellipse: Ellipse, bag_level: float) -> np.ndarray:
    """Points of steepest dark-to-bright ascent along the normals of a coarse ellipse (raw pixels)."""
    a, b = ellipse.axes[0] / 2, ellipse.axes[1] / 2
    perimeter = math.pi * (3 * (a + b) - math.sqrt((3 * a + b) * (a + 3 * b)))
    count = int(np.clip(perimeter / 1.5, 48, 480))
    half = max(4.0, 0.12 * b + 3.0)
    t = np.linspace(0, 2 * math.pi, count, endpoint=False)
    phi = math.radians(ellipse.angle_deg)
    rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    base = np.column_stack([a * np.cos(t), b * np.sin(t)]) @ rot.T + ellipse.center
    normal = np.column_stack([b * np.cos(t), a * np.sin(t)]) @ rot.T
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    steps = np.arange(-half, half + 1e-9, 0.5)
    u0, v0 = base.min(axis=0) - half - 3
    u1, v1 = base.max(axis=0) + half + 3
    c0, r0 = max(int(u0), 0), max(int(v0), 0)
    c1, r1 = min(int(u1) + 2, image.shape[1]), min(int(v1) + 2, image.shape[0])
    if c1 - c0 < 8 or r1 - r0 < 8:
        return np.empty((0, 2))
    window = np.minimum(image[r0:r1, c0:c1], np.uint8(min(bag_level, 255))).astype(np.float32)
    window = cv2.GaussianBlur(window, (0, 0), 0.8)
    su = (base[:, None, 0] + steps[None, :] * normal[:, None, 0] - c0).astype(np.float32)
    sv = (base[:, None, 1] + steps[None, :] * normal[:, None, 1] - r0).astype(np.float32)
    profile = cv2.remap(window, su, sv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=-1.0)
    inside_image = (su >= 0) & (su <= window.shape[1] - 1) & (sv >= 0) & (sv <= window.shape[0] - 1)
    derivative = np.gradient(profile, axis=1)
    derivative[~inside_image] = 0
    peak = np.argmax(derivative, axis=1)
    rows = np.arange(count)
    strength = derivative[rows, peak]
    interior = (peak > 0) & (peak < len(steps) - 1) & inside_image.all(axis=1)
    left = derivative[rows, np.clip(peak - 1, 0, len(steps) - 1)]
    right = derivative[rows, np.clip(peak + 1, 0, len(steps) - 1)]
    denom = left - 2 * strength + right
    shift = np.where(np.abs(denom) > 1e-9, 0.5 * (left - right) / np.where(denom == 0, 1, denom), 0.0)
    good = interior & (strength > 0.35 * np.median(strength[interior]) if interior.any() else interior)
    s = steps[peak] + np.clip(shift, -0.5, 0.5) * 0.5
    edges = base + s[:, None] * normal
    return edges[good]


def _robust_conic(points: np.ndarray, iterations: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """A conic fitted with outliers rejected (MAD of Sampson distances); returns it and the inlier mask."""
    keep = np.ones(len(points), bool)
    conic = fit_conic(points)
    for _ in range(iterations):
        distance = np.abs(conic_distance(conic, points))
        limit = max(3.0 * 1.4826 * float(np.median(distance[keep])), 0.15)
        new_keep = distance < limit
        if new_keep.sum() < MIN_EDGE_POINTS or np.array_equal(new_keep, keep):
            break
        keep = new_keep
        conic = fit_conic(points[keep])
    return conic, keep


def _rim_pixels(camera: CameraModel, center: Array, normal: Array, radius: float, depth: float, samples: int) -> tuple[Array, Array]:
    """Undistorted pixels of the upper and lower rims of a head of this pose."""
    k = camera.camera_matrix

    def to_px(points: Array) -> Array:
        return (points[:, :2] / points[:, 2:3]) * [k[0, 0], k[1, 1]] + k[:2, 2]

    top = circle_points(center, normal, radius, samples)
    return to_px(top), to_px(top - depth * normal)


def _outline_polygon(top: Array, bottom: Array) -> Array:
    """The head's predicted outline: the convex hull of both rims' images."""
    hull = cv2.convexHull(np.vstack([top, bottom]).astype(np.float32))
    return hull.reshape(-1, 2).astype(float)


def _radial_residuals(points: Array, polygon: Array) -> Array:
    """Signed distance of each point from a convex polygon, measured along the ray from its centroid."""
    centre = polygon.mean(axis=0)
    rel = polygon - centre
    angles = np.arctan2(rel[:, 1], rel[:, 0])
    order = np.argsort(angles)
    angles, rel = angles[order], rel[order]
    angles = np.concatenate([angles, angles[:1] + 2 * math.pi])
    rel = np.vstack([rel, rel[:1]])
    q = points - centre
    theta = np.arctan2(q[:, 1], q[:, 0])
    theta = np.where(theta < angles[0], theta + 2 * math.pi, theta)
    i = np.clip(np.searchsorted(angles, theta) - 1, 0, len(angles) - 2)
    a, b = rel[i], rel[i + 1]
    direction = np.column_stack([np.cos(theta), np.sin(theta)])
    edge = b - a
    # Solve a + s * edge = r * direction for r.
    cross = direction[:, 0] * edge[:, 1] - direction[:, 1] * edge[:, 0]
    r = (a[:, 0] * edge[:, 1] - a[:, 1] * edge[:, 0]) / np.where(np.abs(cross) < 1e-12, 1e-12, cross)
    return np.linalg.norm(q, axis=1) - r


def _pose_from_params(base: CirclePose, params: Array) -> CirclePose:
    e1, e2 = orthonormal_basis(base.normal)
    rotation = params[3] * e1 + params[4] * e2
    angle = float(np.linalg.norm(rotation))
    normal = base.normal
    if angle > 0:
        k = rotation / angle
        normal = normal * math.cos(angle) + cross3(k, normal) * math.sin(angle) + k * (k @ normal) * (1 - math.cos(angle))
    return CirclePose(base.center + params[:3], normal / np.linalg.norm(normal))


def _fit_outline(
    camera: CameraModel, points: Array, start: CirclePose, spec: PinSpec, iterations: int = 12
) -> tuple[CirclePose, float]:
    """Levenberg-Marquardt fit of the head's whole outline (upper rim, lower rim, tangents) to the edges.

    Returns the pose and the RMS residual in pixels (residuals clipped at 3 px against outliers).
    """
    radius = spec.top_diameter_mm / 2

    def residuals(pose: CirclePose) -> Array:
        top, bottom = _rim_pixels(camera, pose.center, pose.normal, radius, spec.head_thickness_mm, 96)
        return np.clip(_radial_residuals(points, _outline_polygon(top, bottom)), -3.0, 3.0)

    pose = start
    current = residuals(pose)
    cost = float(current @ current)
    damping = 1e-3
    depth = float(pose.center[2])
    steps = np.array([depth * 2e-4, depth * 2e-4, depth * 1e-3, 1e-4, 1e-4])
    for _ in range(iterations):
        jacobian = np.empty((len(points), 5))
        for j in range(5):
            delta = np.zeros(5)
            delta[j] = steps[j]
            jacobian[:, j] = (residuals(_pose_from_params(pose, delta)) - current) / steps[j]
        jtj = jacobian.T @ jacobian
        gradient = jacobian.T @ current
        improved = False
        for _ in range(6):
            try:
                update = -np.linalg.solve(jtj + damping * np.diag(np.diag(jtj) + 1e-12), gradient)
            except np.linalg.LinAlgError:
                damping *= 10
                continue
            candidate = _pose_from_params(pose, update)
            trial = residuals(candidate)
            trial_cost = float(trial @ trial)
            if trial_cost < cost:
                pose, current, cost = candidate, trial, trial_cost
                damping = max(damping / 10, 1e-7)
                improved = True
                break
            damping *= 10
        if not improved or np.all(np.abs(update) < steps * 0.01):
            break
    return pose, math.sqrt(cost / len(points))


def thesis_estimate(camera: CameraModel, ellipse_undistorted: Ellipse, spec: PinSpec) -> ThesisEstimate:
    """Thesis eq. 4.2/3.1 (z = i D / p), 4.9 (x, y for that z), 4.21 (cos theta = minor / major), 4.23/4.24."""
    major, minor = ellipse_undistorted.axes
    z = camera.focal_px * spec.top_diameter_mm / major
    k = camera.camera_matrix
    u, v = ellipse_undistorted.center
    top = np.array([(u - k[0, 2]) * z / k[0, 0], (v - k[1, 2]) * z / k[1, 1], z])
    cos_theta = min(1.0, minor / major)
    grip = top + np.array([0.0, 0.0, spec.grip_offset_mm * cos_theta])  # z_g = z_t - h, with the camera's z pointing down
    return ThesisEstimate(top, math.degrees(math.acos(cos_theta)), grip)


def measure_blob(image: np.ndarray, camera: CameraModel, blob: Blob, spec: PinSpec = DEFAULT_PIN) -> PinMeasurement | None:
    """Measure one pin from a candidate blob; None when its outline is not a pin head's."""
    r = int(blob.ellipse.axes[0])
    u, v = (int(c) for c in blob.ellipse.center)
    bag_level = float(np.median(image[max(v - 2 * r, 0) : v + 2 * r, max(u - 2 * r, 0) : u + 2 * r]))  # the bag around the head
    raw = _subpixel_edges(image, blob.ellipse, bag_level)
    if len(raw) < MIN_EDGE_POINTS:
        return None
    points = camera.undistort_pixels(raw)
    try:
        conic, inliers = _robust_conic(points)
    except ValueError:
        return None
    points = points[inliers]
    if len(points) < MIN_EDGE_POINTS:
        return None
    radius = spec.top_diameter_mm / 2
    k = camera.camera_matrix
    try:
        starts = circle_poses(k.T @ conic @ k, radius)
    except ValueError:
        return None
    results = sorted((_fit_outline(camera, points, start, spec) for start in starts), key=lambda r: r[1])
    pose, residual = results[0]
    alternative = results[1][1] if len(results) > 1 else float("inf")
    axis = pose.normal
    theta = math.degrees(math.acos(max(-1.0, min(1.0, -float(axis[2])))))
    grip = pose.center - spec.grip_offset_mm * axis
    return PinMeasurement(
        top_center_mm=pose.center,
        axis=axis,
        theta_deg=theta,
        grip_point_mm=grip,
        ellipse_px=image_of_circle(camera.project, pose.center, axis, radius),
        edge_points=int(len(points)),
        residual_px=residual,
        alternative_residual_px=alternative,
        thesis=thesis_estimate(camera, conic_to_ellipse(conic), spec),
    )


def expected_diameter_px(camera: CameraModel, spec: PinSpec, depth_range_mm: tuple[float, float]) -> tuple[float, float]:
    near, far = depth_range_mm
    d = spec.top_diameter_mm * camera.focal_px
    return d / far * 0.9, d / near * 1.1


def _touches_border(blob: Blob, camera: CameraModel) -> bool:
    """A head cut by the image border cannot be measured: its outline is incomplete."""
    u, v = blob.ellipse.center
    r = blob.ellipse.axes[0] / 2 + 3
    return u - r < 0 or v - r < 0 or u + r >= camera.width or v + r >= camera.height


def measure_pins(
    image: np.ndarray, camera: CameraModel, spec: PinSpec = DEFAULT_PIN, depth_range_mm: tuple[float, float] = (120.0, 1200.0)
) -> list[PinMeasurement]:
    """Every pin in an image, sorted by distance from the image centre."""
    blobs = [b for b in find_blobs(image, expected_diameter_px(camera, spec, depth_range_mm)) if not _touches_border(b, camera)]
    pins = [m for m in (measure_blob(image, camera, b, spec) for b in blobs) if m is not None]
    centre = np.array([camera.width / 2, camera.height / 2])
    return sorted(pins, key=lambda m: float(np.linalg.norm(np.asarray(m.pixel) - centre)))
