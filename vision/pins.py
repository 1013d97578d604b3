"""Pin detection and measurement.

1. Candidates: the contrast conversion of thesis sec. 3.3.5 (grey levels above the bag's own level
   are clipped, which removes bright reflections), a dark-blob threshold and shape filters, on a
   reduced image for speed.
2. Edges: the head's outline refined to sub-pixel precision along its normals (the maximum of the
   directional derivative, parabolic interpolation), with robust outlier rejection.
3. Pose: the head's exact perspective outline (the hull of both rims, `vision/outline.py`) fitted
   to the edges from many starts (the conic's two circle-pose solutions among them), refined on
   edges re-detected along the fitted outline; the two circle-pose solutions averaged where the
   edges cannot tell them apart.
4. The thesis' own model alongside (z from scaling, eq. 4.2; x, y for that z, eq. 4.9; theta from the
   axis ratio, eq. 4.21; gripping point, eq. 4.23/4.24), for comparison.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from vision.camera import CameraModel
from vision.conic import (
    CirclePose,
    Ellipse,
    circle_poses,
    conic_distance,
    conic_to_ellipse,
    fit_conic,
    fit_ellipse,
    image_of_circle,
)
from vision.geometry import Array, angle_between_rad, unit
from vision.outline import HeadShape, OutlineFit, exact_directions, outline_samples, starting_normals
from vision.outline import fit as fit_outline
from vision.outline import residuals as outline_residuals
from vision.recipes import DEFAULT_PIN, PinSpec

MIN_EDGE_POINTS = 24
MIN_DARK_FRACTION = 0.9  # of a candidate head's region
# Above what heads fit their outline to on the twin, harsh nuisances included (outline_residual_px
# of measure-pin); below what heads merged with dark print or partly hidden fit to.
MAX_OUTLINE_RMS_PX = 0.6
MIN_OUTLINE_SUPPORT = 0.7  # share of the fitted outline along which an edge lies within 1 px
# From the heads' grey toward the bag's: printed artwork stays above the first; the second parts a
# head from a shaft nearly as dark (a black or grimy shaft merges with the head at the first).
BLOB_THRESHOLDS = (0.3, 0.15)
STEEPEST_HEAD_SHARE = 0.25  # of its disc that a head's outline covers at 80 deg: cos 80 + (t / D) sin 80
CONSENSUS_SAMPLES = 200
CONSENSUS_PX = 1.5  # on the reduced image: how near its ellipse a point of a candidate's outline lies
MIN_SOLIDITY = 0.6  # of a candidate's dark region within its convex hull
MIN_ON_ELLIPSE = 0.6  # share of a candidate's outline on its ellipse (the rest: a highlight's bite, a shaft)
HIDING_AREA_HEADS = 6.0  # dark regions up to this many of the largest heads can hide one
MIN_BLOB_PX = 10.0  # the smallest head on the reduced image that blobs are searched in
LEVEL_SAMPLES = 12_000  # pixels sampled for the bag's grey level
BAG_PERCENTILE = 95.0
DECISIVE_EVIDENCE = 20.0  # chi-square units; below it the circle-pose solutions are averaged
# Two alike poses farther apart than this (each 60 deg or more from the viewing ray) leave the axis
# unknown: no gripping point. Where only the head's position is wanted (the overviews) they may be a
# head seen nearly edge-on, either face toward the camera, ...
EDGE_ON_DEG = 120.0
# ... and then both put the head's middle (half-way between its faces) in one place: 0.1-0.7 mm apart
# on bench assignment's overviews. Farther apart, as for a steep glossy head's dark face alone (4.7 mm),
# the edges are no head's outline and the pin is refused; the bound is the gripping point's target.
MAX_HEAD_SPREAD_MM = 1.5
EDGE_SEARCH_PX = 3.0  # along the fitted outline's normals
COARSE_SPACING_PX = 2.0  # between the first edges, along the blob's ellipse (the final ones: 1.5 px along the outline)
SEARCH_ITERATIONS = 12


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
    thesis: ThesisEstimate

    @property
    def pixel(self) -> tuple[float, float]:
        return self.ellipse_px.center


@dataclass(frozen=True)
class Blob:
    """A dark, roughly elliptical region that may be a pin head (raw pixels)."""

    ellipse: Ellipse
    outline: Array | None = field(default=None, repr=False)  # the dark region's, for a second ellipse
    outline_tolerance_px: float = 0.0  # how near that ellipse its points lie (the outline's own resolution)


def _dark_fraction(binary: np.ndarray, contour: np.ndarray) -> float:
    """The share of the region inside an outer contour that is dark itself."""
    x, y, w, h = cv2.boundingRect(contour)
    inside = np.zeros((h, w), np.uint8)
    cv2.drawContours(inside, [contour - [x, y]], -1, 1, thickness=-1)
    filled = int(np.count_nonzero(inside))
    return int(np.count_nonzero(binary[y : y + h, x : x + w] & inside)) / max(filled, 1)


def _dark_level(small: np.ndarray, diameter_px: float, scale: int) -> float:
    """The grey level of the darkest patch as large as a quarter of the smallest head could show
    (on the reduced image): the heads' own level wherever one is in view, however little of the
    image it covers."""
    patch = max(int(0.25 * STEEPEST_HEAD_SHARE * math.pi * diameter_px**2 / 4 / scale**2), 4)
    return float(np.partition(small.ravel(), patch)[patch])


def find_candidates(image: np.ndarray, diameter_px: tuple[float, float]) -> tuple[list[Blob], list[Array]]:
    """Dark elliptical blobs whose major axis lies in `diameter_px` (raw pixels), and the outlines of
    the other dark regions of about a head's size, which could hide a head (merged with a marker
    or dark print)."""
    scale = 1
    while diameter_px[0] / (scale * 2) >= MIN_BLOB_PX and scale < 8:
        scale *= 2
    # Bilinear, not area averaging: four times faster, and the opening below removes the extra noise.
    small = (
        cv2.resize(image, (image.shape[1] // scale, image.shape[0] // scale), interpolation=cv2.INTER_LINEAR)
        if scale > 1
        else image
    )
    bag = float(np.median(small.ravel()[:: max(small.size // LEVEL_SAMPLES, 1)]))
    dark = _dark_level(small, diameter_px[0], scale)
    if bag - dark < 25:
        return [], []
    clipped = np.minimum(small, np.uint8(bag))
    blobs: list[Blob] = []
    others: list[Array] = []
    for level, share in enumerate(BLOB_THRESHOLDS):
        binary = cv2.morphologyEx(
            (clipped < dark + share * (bag - dark)).astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8)
        )
        found, dark_regions = _dark_regions(binary, diameter_px, scale)
        blobs += [b for b in found if not any(_same_ellipse(b.ellipse, kept.ellipse) for kept in blobs)]
        if level == 0:
            others = dark_regions
    # A region that holds a blob found at another threshold is that blob's (measured, or else a hiding place).
    others = [o for o in others if not any(_encloses(o, b.ellipse.center) for b in blobs)]
    return blobs, others


def _dark_regions(binary: np.ndarray, diameter_px: tuple[float, float], scale: int) -> tuple[list[Blob], list[Array]]:
    """The head-like blobs of one binary image, and its other dark regions of about a head's size."""
    contours, _ = cv2.findContours(binary, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    blobs, others = [], []
    lo, hi = diameter_px
    for contour in contours:
        if len(contour) < 8:
            continue
        area = cv2.contourArea(contour) * scale * scale
        points = (contour.reshape(-1, 2).astype(float) + 0.5) * scale - 0.5
        if not (0.08 * math.pi * lo * lo / 4 <= area <= 1.3 * math.pi * hi * hi / 4):
            if 0.3 * math.pi * lo * lo / 4 <= area <= HIDING_AREA_HEADS * math.pi * hi * hi / 4:
                others.append(points)
            continue
        ellipse = _head_ellipse(binary, contour, area, diameter_px, scale)
        if ellipse is None:
            others.append(points)
        else:
            blobs.append(Blob(ellipse, points, CONSENSUS_PX * scale))
    return blobs, others


def _head_ellipse(
    binary: np.ndarray, contour: np.ndarray, area: float, diameter_px: tuple[float, float], scale: int
) -> Ellipse | None:
    """The ellipse of a dark region's convex hull where the region can be a head, else None.

    The hull, not the region: a highlight on a glossy rim, or a rim lighter than the faces, bites
    into the dark region from its outline, never into the head's silhouette."""
    hull = cv2.convexHull(contour)
    hull_area = cv2.contourArea(hull) * scale * scale
    if hull_area <= 0 or area / hull_area < MIN_SOLIDITY or len(hull) < 5:
        return None
    ellipse = fit_ellipse((hull.reshape(-1, 2).astype(np.float32) + 0.5) * scale - 0.5)
    if not _head_sized(ellipse, diameter_px) or abs(_area(ellipse) - hull_area) > 0.25 * _area(ellipse):
        return None  # not elliptical (two blobs merged, a head and a long dark shaft, a blob cut by the image edge)
    # Light inside: a marker's pattern, printed artwork.
    return ellipse if _dark_fraction(binary, contour) >= MIN_DARK_FRACTION else None


def _outline_ellipse(outline: Array, tolerance_px: float) -> Ellipse | None:
    """The ellipse that most of a dark region's outline follows (None if no ellipse does): a shaft as
    dark as the head sticks out of the region and lengthens its hull, but its sides fall off the
    head's ellipse."""
    on_ellipse = _consensus(outline, tolerance_px)
    if np.count_nonzero(on_ellipse) < max(MIN_ON_ELLIPSE * len(outline), 6):
        return None
    try:
        ellipse = conic_to_ellipse(fit_conic(outline[on_ellipse]))
    except ValueError:
        return None
    return ellipse if ellipse.axes[1] >= 0.12 * ellipse.axes[0] else None


def _area(ellipse: Ellipse) -> float:
    return math.pi * ellipse.axes[0] * ellipse.axes[1] / 4


def _head_sized(ellipse: Ellipse, diameter_px: tuple[float, float]) -> bool:
    major, minor = ellipse.axes
    return diameter_px[0] <= major <= diameter_px[1] and minor >= 0.12 * major


def _consensus(points: Array, tolerance_px: float) -> NDArray[np.bool_]:
    """The points of the largest share of an outline that one ellipse follows (RANSAC over conics
    through five of its points, drawn from a fixed seed: the same image, the same candidates)."""
    mean = points.mean(axis=0)
    spread = max(float(points.std()), 1e-9)
    x, y = ((points - mean) / spread).T
    design = np.column_stack([x * x, x * y, y * y, x, y, np.ones_like(x)])
    picks = np.random.default_rng(0).integers(0, len(points), (CONSENSUS_SAMPLES, 5))
    conics = np.linalg.svd(design[picks])[2][:, -1, :]  # the conic through each five (their null space)
    a, b, c, d, e = (conics[:, i] for i in range(5))
    values = design @ conics.T
    gx = 2 * a * x[:, None] + b * y[:, None] + d
    gy = b * x[:, None] + 2 * c * y[:, None] + e
    near = np.abs(values) < tolerance_px / spread * np.hypot(gx, gy)
    near[:, b * b - 4 * a * c >= 0] = False  # not an ellipse
    return near[:, int(np.argmax(near.sum(axis=0)))]


def _same_ellipse(a: Ellipse, b: Ellipse) -> bool:
    """Two ellipses of one head: centres and axes within a tenth of its size."""
    size = b.axes[0]
    return math.dist(a.center, b.center) < 0.1 * size and all(
        abs(p - q) < 0.1 * size for p, q in zip(a.axes, b.axes, strict=True)
    )


def _encloses(outline: Array, point: tuple[float, float]) -> bool:
    return cv2.pointPolygonTest(outline.astype(np.float32).reshape(-1, 1, 2), point, False) >= 0


def find_blobs(image: np.ndarray, diameter_px: tuple[float, float]) -> list[Blob]:
    """Dark elliptical blobs whose major axis lies in `diameter_px` (raw pixels)."""
    return find_candidates(image, diameter_px)[0]


def _ellipse_samples(ellipse: Ellipse, spacing_px: float) -> tuple[Array, Array]:
    """Points about `spacing_px` apart on an ellipse and its outward unit normals."""
    a, b = ellipse.axes[0] / 2, ellipse.axes[1] / 2
    perimeter = math.pi * (3 * (a + b) - math.sqrt((3 * a + b) * (a + 3 * b)))
    t = np.linspace(0, 2 * math.pi, int(np.clip(perimeter / spacing_px, 48, 480)), endpoint=False)
    phi = math.radians(ellipse.angle_deg)
    rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    base = np.column_stack([a * np.cos(t), b * np.sin(t)]) @ rot.T + ellipse.center
    normal = np.column_stack([b * np.cos(t), a * np.sin(t)]) @ rot.T
    return base, normal / np.linalg.norm(normal, axis=1, keepdims=True)


def _edges_along(
    image: np.ndarray, base: Array, normal: Array, half: float, bag_level: float
) -> tuple[Array, NDArray[np.bool_]]:
    """Points of steepest dark-to-bright ascent within +-half px along each normal (raw pixels), and
    which normals gave one."""
    count = len(base)
    steps = np.arange(-half, half + 1e-9, 0.5)
    u0, v0 = base.min(axis=0) - half - 3
    u1, v1 = base.max(axis=0) + half + 3
    c0, r0 = max(int(u0), 0), max(int(v0), 0)
    c1, r1 = min(int(u1) + 2, image.shape[1]), min(int(v1) + 2, image.shape[0])
    if c1 - c0 < 8 or r1 - r0 < 8:
        return np.empty((0, 2)), np.zeros(count, bool)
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
    return base[good] + s[good, None] * normal[good], good


def _subpixel_edges(image: np.ndarray, ellipse: Ellipse, bag_level: float) -> np.ndarray:
    """Edges along the normals of a coarse ellipse (raw pixels)."""
    base, normal = _ellipse_samples(ellipse, COARSE_SPACING_PX)
    return _edges_along(image, base, normal, max(4.0, 0.06 * ellipse.axes[1] + 3.0), bag_level)[0]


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


def _conic_normals(conic: Array, points: Array) -> Array:
    """Outward unit normals of a conic at points near it."""
    gradient = points @ conic[:2, :2] + conic[:2, 2]
    normals = gradient / np.linalg.norm(gradient, axis=1, keepdims=True)
    outward = np.einsum("ij,ij->i", normals, points - points.mean(axis=0)) >= 0
    return np.where(outward[:, None], normals, -normals)


def thesis_estimate(camera: CameraModel, ellipse_undistorted: Ellipse, spec: PinSpec) -> ThesisEstimate:
    """Thesis eq. 4.2/3.1 (z = i D / p), 4.9 (x, y for that z), 4.21 (cos theta = minor / major), 4.23/4.24."""
    major, minor = ellipse_undistorted.axes
    z = camera.focal_px * spec.top_diameter_mm / major
    k = camera.camera_matrix
    u, v = ellipse_undistorted.center
    top = np.array([(u - k[0, 2]) * z / k[0, 0], (v - k[1, 2]) * z / k[1, 1], z])
    cos_theta = min(1.0, minor / major)
    grip = top + np.array(
        [0.0, 0.0, spec.grip_offset_mm * cos_theta]
    )  # z_g = z_t - h, with the camera's z pointing down
    return ThesisEstimate(top, math.degrees(math.acos(cos_theta)), grip)


def _refine(k: Array, shape: HeadShape, center: Array, normal: Array, points: Array, directions: Array) -> OutlineFit:
    """The outline fit from one pose, with each edge's direction made exact for that pose first."""
    directions = exact_directions(k, shape, center, normal, points, directions)
    return fit_outline(k, shape, center[None], normal[None], points, directions, iterations=8)


def _head_middle(shape: HeadShape, fit: OutlineFit) -> Array:
    """Half-way between the head's faces: where a head seen edge-on and its mirror pose, the other face
    toward the camera, agree."""
    return fit.centers[0] - shape.thickness_mm / 2 * fit.normals[0]


def _evidence(best: OutlineFit, rival: OutlineFit) -> float:
    """How much better the best fit explains the edges: the chi-square difference, in units of its own noise."""
    return 2 * float(rival.costs[0] - best.costs[0]) / max(float(best.rms_px[0]) ** 2, 1e-6)


def _distorted(camera: CameraModel, points: Array, normals: Array) -> tuple[Array, Array]:
    """Raw pixels of points given in undistorted pixels, and their normals there (one projection)."""
    raw = camera.distort_pixels(np.vstack([points, points + 0.5 * normals, points - 0.5 * normals]))
    count = len(points)
    ahead = raw[count : 2 * count] - raw[2 * count :]
    return raw[:count], ahead / np.linalg.norm(ahead, axis=1, keepdims=True)


def _search(k: Array, shape: HeadShape, conic: Array, points: Array) -> list[OutlineFit]:
    """The best outline fit from all starts, and the best distinct rival (the other minimum), if any."""
    try:
        solutions = circle_poses(k.T @ conic @ k, shape.radius_mm)
    except ValueError:
        return []
    hull = conic_to_ellipse(conic)
    major_dir = (math.cos(math.radians(hull.angle_deg)), math.sin(math.radians(hull.angle_deg)))
    starts = [p.normal for p in solutions] + starting_normals(
        solutions[0].center, major_dir, hull.axes[0] / hull.axes[1], shape
    )
    directions = _conic_normals(conic, points)
    # The search among the starts needs only every other edge; the refinement uses them all.
    search = fit_outline(
        k,
        shape,
        np.array([solutions[0].center] * len(starts)),
        np.array(starts),
        points[::2],
        directions[::2],
        iterations=SEARCH_ITERATIONS,
    )
    facing = np.einsum("ij,ij->i", search.normals, search.centers) < 0  # the upper face must face the camera
    order = [i for i in np.argsort(search.costs) if facing[i]]
    if not order:
        return []
    rivals = [
        i for i in order[1:] if angle_between_rad(search.normals[i], search.normals[order[0]]) > math.radians(1.0)
    ]
    return [_refine(k, shape, search.centers[order[0]], search.normals[order[0]], points, directions)] + [
        search.row(i) for i in rivals[:1]
    ]


def measure_blob(
    image: np.ndarray, camera: CameraModel, blob: Blob, spec: PinSpec = DEFAULT_PIN, axis_needed: bool = True
) -> PinMeasurement | None:
    """Measure one pin from a candidate blob; None when its outline is not a pin head's. Without
    `axis_needed` (only the head's position is used) a head seen edge-on is measured too, its axis and
    gripping point unknown."""
    first = _measure_from(image, camera, blob.ellipse, spec, axis_needed)
    if first is not None or blob.outline is None:
        return first
    # The second ellipse comes after the hull's: a steep glossy head's dark face alone is an ellipse
    # too, and it can lead the outline fit to a smaller head farther away.
    second = _outline_ellipse(blob.outline, blob.outline_tolerance_px)
    if second is None or _same_ellipse(second, blob.ellipse):
        return None
    return _measure_from(image, camera, second, spec, axis_needed)


def _measure_from(
    image: np.ndarray, camera: CameraModel, ellipse: Ellipse, spec: PinSpec, axis_needed: bool
) -> PinMeasurement | None:
    """Measure one pin from a coarse ellipse of its head's outline; None when the outline is not a pin head's."""
    r = int(ellipse.axes[0])
    u, v = (int(c) for c in ellipse.center)
    # The bright end of the bag's own grey levels around the head: reflections above it are clipped
    # (thesis sec. 3.3.5). Clipping lower, at the bag's median, would flatten the top of the edge
    # profile on a textured bag and pull the edges inward.
    bag_level = float(
        np.percentile(image[max(v - 2 * r, 0) : v + 2 * r : 4, max(u - 2 * r, 0) : u + 2 * r : 4], BAG_PERCENTILE)
    )
    raw = _subpixel_edges(image, ellipse, bag_level)
    if len(raw) < MIN_EDGE_POINTS:
        return None
    points = camera.undistort_pixels(raw)
    try:
        conic, inliers = _robust_conic(points)
    except ValueError:
        return None
    if inliers.sum() < MIN_EDGE_POINTS:
        return None
    k = camera.camera_matrix
    shape = HeadShape(spec.top_diameter_mm / 2, spec.head_thickness_mm)
    finals = _search(k, shape, conic, points)
    if not finals:
        return None
    # Edges once more, searched close to the best outline along its own normals and with nothing
    # clipped: at the sharp ends of a strongly tilted head the coarse ellipse's normals cross the
    # outline obliquely, and next to a reflection the clipping pulls the edge inward.
    base, base_normals = outline_samples(k, shape, finals[0].centers[0], finals[0].normals[0])
    raw, found = _edges_along(image, *_distorted(camera, base, base_normals), EDGE_SEARCH_PX, 255.0)
    if len(raw) < MIN_EDGE_POINTS:
        return None
    points = camera.undistort_pixels(raw)
    finals = sorted(
        (_refine(k, shape, f.centers[0], f.normals[0], points, base_normals[found]) for f in finals),
        key=lambda f: float(f.costs[0]),
    )
    best = finals[0]
    on_outline = (
        np.abs(outline_residuals(k, shape, best.centers[0], best.normals[0], points, base_normals[found])) <= 1.0
    )
    if float(best.rms_px[0]) > MAX_OUTLINE_RMS_PX or np.count_nonzero(on_outline) < MIN_OUTLINE_SUPPORT * len(base):
        return None  # not a head's outline: a head merged with dark artwork, partly hidden, a dark print
    pose = CirclePose(best.centers[0], best.normals[0])
    if len(finals) > 1 and _evidence(best, finals[1]) < DECISIVE_EVIDENCE:
        rival = finals[1]
        if angle_between_rad(best.normals[0], rival.normals[0]) > math.radians(EDGE_ON_DEG) and (
            axis_needed or np.linalg.norm(_head_middle(shape, best) - _head_middle(shape, rival)) > MAX_HEAD_SPREAD_MM
        ):
            return None  # two poses far apart explain the edges alike: no measurement, not a guess
        # Tilted only slightly from the viewing ray, the lower rim hides (or nearly) inside the upper
        # rim's image, and both solutions explain the outline alike: their mean is the estimate whose
        # error is smallest whichever is true (half the angle between them). Seen edge-on, their mean
        # is the head's middle, and its axis is no estimate.
        pose = CirclePose((best.centers[0] + rival.centers[0]) / 2, unit(best.normals[0] + rival.normals[0]))
    return _measurement(camera, pose, spec, conic, len(points), float(best.rms_px[0]))


def _measurement(
    camera: CameraModel, pose: CirclePose, spec: PinSpec, conic: Array, edge_points: int, residual: float
) -> PinMeasurement:
    axis = pose.normal
    theta = math.degrees(math.acos(max(-1.0, min(1.0, -float(axis[2])))))
    return PinMeasurement(
        top_center_mm=pose.center,
        axis=axis,
        theta_deg=theta,
        grip_point_mm=pose.center - spec.grip_offset_mm * axis,
        ellipse_px=image_of_circle(camera.project, pose.center, axis, spec.top_diameter_mm / 2),
        edge_points=edge_points,
        residual_px=residual,
        thesis=thesis_estimate(camera, conic_to_ellipse(conic), spec),
    )


def expected_diameter_px(
    camera: CameraModel, spec: PinSpec, depth_range_mm: tuple[float, float]
) -> tuple[float, float]:
    near, far = depth_range_mm
    d = spec.top_diameter_mm * camera.focal_px
    return d / far * 0.9, d / near * 1.1


def _touches_border(blob: Blob, camera: CameraModel) -> bool:
    """A head cut by the image border cannot be measured: its outline is incomplete."""
    u, v = blob.ellipse.center
    r = blob.ellipse.axes[0] / 2 + 3
    return u - r < 0 or v - r < 0 or u + r >= camera.width or v + r >= camera.height


def measure_pins(
    image: np.ndarray,
    camera: CameraModel,
    spec: PinSpec = DEFAULT_PIN,
    depth_range_mm: tuple[float, float] = (120.0, 1200.0),
) -> list[PinMeasurement]:
    """Every pin in an image, sorted by distance from the image centre."""
    return measure_pins_and_hiding(image, camera, spec, depth_range_mm)[0]


def measure_pins_and_hiding(
    image: np.ndarray,
    camera: CameraModel,
    spec: PinSpec = DEFAULT_PIN,
    depth_range_mm: tuple[float, float] = (120.0, 1200.0),
) -> tuple[list[PinMeasurement], list[Array]]:
    """Every pin in an image, sorted by distance from the image centre, and the outlines of what could
    hide one (raw pixels): the dark regions of about a head's size, and the head-like blobs that measure
    as no head (cut by the border, merged with a bag's edge or print)."""
    blobs, hiding = find_candidates(image, expected_diameter_px(camera, spec, depth_range_mm))
    pins = []
    for blob in blobs:
        pin = None if _touches_border(blob, camera) else measure_blob(image, camera, blob, spec)
        if pin is not None:
            pins.append(pin)
        else:
            hiding.append(np.array([blob.ellipse.center]))
    centre = np.array([camera.width / 2, camera.height / 2])
    return sorted(pins, key=lambda m: float(np.linalg.norm(np.asarray(m.pixel) - centre))), hiding
