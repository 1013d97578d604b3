"""The pin head's silhouette and the fit of its pose to the outline edges.

The head is a short cylinder, so its silhouette is the convex hull of the images of its two rims.
Each rim's image is a conic whose dual, in pixels, is K (R^2 (I - n n^T) - c c^T) K^T: its tangent
lines give the support function h(u) = max over the rim of u.x in closed form, exact under
perspective. The hull's support is the larger of the two rims' supports, and an edge point p with
outward normal u lies at signed distance u.p - h(u) from the predicted outline.

The fit is a Levenberg-Marquardt search run for many starting poses at once (the arrays carry a
leading axis of starts), because the cost has several minima at small tilts: there the head's
thickness, not the foreshortening, shapes the outline, and a start from the outline's conic alone
can settle in the wrong one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vision.geometry import Array

HUBER_PX = 0.5  # residuals beyond it count linearly: edges of shadows, the shaft, reflections
INLIER_PX = 1.5
CROSSOVER_AZIMUTHS = 8


@dataclass(frozen=True)
class HeadShape:
    radius_mm: float
    thickness_mm: float


@dataclass(frozen=True)
class OutlineFit:
    centers: Array  # S x 3, camera frame, mm: centre of the upper face
    normals: Array  # S x 3, unit, toward the camera side
    costs: Array  # S: robust (Huber) cost over all edges
    rms_px: Array  # S: RMS distance of the inliers to the outline


def _bases(normals: Array) -> tuple[Array, Array]:
    """Per start, two unit vectors orthogonal to the normal."""
    helper = np.where(np.abs(normals[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    e1 = np.cross(normals, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    return e1, np.cross(normals, e1)


def _sym(a: Array, b: Array) -> Array:
    """a b^T + b a^T for stacks of vectors (S x 3 x 3)."""
    outer = a[:, :, None] * b[:, None, :]
    return outer + outer.transpose(0, 2, 1)


def _entries(k: Array, m: Array) -> Array:
    """The six distinct entries of K m K^T for a stack of symmetric m (S x 6, or S x 6 x P for S x P x 3 x 3)."""
    d = k @ m @ k.T
    return np.stack([d[..., 0, 0], d[..., 0, 1], d[..., 1, 1], d[..., 0, 2], d[..., 1, 2], d[..., 2, 2]], axis=-1)


def _support(q: Array, u: Array) -> tuple[Array, Array]:
    """Support h (S x N) of each start's rim ellipse (entries q, S x 6) at unit directions u (N x 2), and dh/dq (S x N x 6)."""
    u0, u1 = u[:, 0], u[:, 1]
    uu = np.stack([u0 * u0, 2 * u0 * u1, u1 * u1], axis=1)  # N x 3
    a = q[:, :3] @ uu.T
    beta = q[:, 3:5] @ u.T
    gamma = q[:, 5:6]  # negative for a circle in front of the camera
    root = np.sqrt(np.maximum(beta * beta - gamma * a, 1e-300))
    h = (beta - root) / gamma  # the outer of the two tangents
    dh_da = 0.5 / root
    dh_dbeta = (1 - beta / root) / gamma
    dh_dgamma = (a * gamma / (2 * root) - beta + root) / (gamma * gamma)
    jacobian = np.concatenate([dh_da[..., None] * uu, dh_dbeta[..., None] * u, dh_dgamma[..., None]], axis=2)
    return h, jacobian


def _rim(k: Array, centers: Array, normals: Array, radius: float) -> Array:
    eye = np.eye(3)[None]
    m = radius * radius * (eye - normals[:, :, None] * normals[:, None, :]) - centers[:, :, None] * centers[:, None, :]
    return _entries(k, m)


def _rim_jacobian(k: Array, centers: Array, normals: Array, e1: Array, e2: Array, radius: float) -> Array:
    """d(entries)/d(centre x, y, z, tilt along e1, tilt along e2), S x 6 x 5."""
    s = len(centers)
    axes = np.broadcast_to(np.eye(3)[None], (s, 3, 3))
    dm = [-_sym(axes[:, j], centers) for j in range(3)]
    dm += [-radius * radius * _sym(e, normals) for e in (e1, e2)]
    return _entries(k, np.stack(dm, axis=1)).transpose(0, 2, 1)


def residuals(
    k: Array, shape: HeadShape, centers: Array, normals: Array, points: Array, directions: Array, with_jacobian: bool
) -> tuple[Array, Array | None]:
    """Signed distances (S x N, px) of the edges from each start's predicted outline, and their Jacobian (S x N x 5)."""
    bottoms = centers - shape.thickness_mm * normals
    q_top = _rim(k, centers, normals, shape.radius_mm)
    q_bottom = _rim(k, bottoms, normals, shape.radius_mm)
    h_top, j_top = _support(q_top, directions)
    h_bottom, j_bottom = _support(q_bottom, directions)
    lower_outside = h_bottom > h_top
    projection = np.einsum("ij,ij->i", directions, points)[None, :]
    residual = projection - np.where(lower_outside, h_bottom, h_top)
    if not with_jacobian:
        return residual, None
    e1, e2 = _bases(normals)
    d_top = _rim_jacobian(k, centers, normals, e1, e2, shape.radius_mm)
    d_bottom = _rim_jacobian(k, bottoms, normals, e1, e2, shape.radius_mm)
    # The lower rim's centre c - t n moves with the tilt too.
    d_bottom[:, :, 3:] += np.stack([_entries(k, shape.thickness_mm * _sym(e, bottoms)) for e in (e1, e2)], axis=2)
    jacobian = -np.where(lower_outside[..., None], j_bottom @ d_bottom, j_top @ d_top)
    return residual, jacobian


def _huber(residual: Array) -> tuple[Array, Array]:
    """Per start cost and per point IRLS weight."""
    magnitude = np.abs(residual)
    inlier = magnitude <= HUBER_PX
    cost = np.where(inlier, 0.5 * residual * residual, HUBER_PX * (magnitude - 0.5 * HUBER_PX)).sum(axis=1)
    return cost, np.where(inlier, 1.0, HUBER_PX / np.maximum(magnitude, 1e-12))


def _moved(centers: Array, normals: Array, steps: Array) -> tuple[Array, Array]:
    e1, e2 = _bases(normals)
    moved = normals + steps[:, 3:4] * e1 + steps[:, 4:5] * e2
    return centers + steps[:, :3], moved / np.linalg.norm(moved, axis=1, keepdims=True)


def fit(
    k: Array, shape: HeadShape, centers: Array, normals: Array, points: Array, directions: Array, iterations: int = 20
) -> OutlineFit:
    """Levenberg-Marquardt from every start at once, Huber-weighted; `directions` are the edges' outward normals."""
    centers, normals = np.array(centers, dtype=float), np.array(normals, dtype=float)
    residual, jacobian = residuals(k, shape, centers, normals, points, directions, True)
    cost, weight = _huber(residual)
    damping = np.full(len(centers), 1e-3)
    eye = np.eye(5)[None]
    for _ in range(iterations):
        weighted = jacobian * weight[..., None]
        jtj = weighted.transpose(0, 2, 1) @ jacobian
        gradient = np.einsum("snp,sn->sp", weighted, residual)
        diagonal = jtj * eye + 1e-12 * eye
        steps = -np.linalg.solve(jtj + damping[:, None, None] * diagonal, gradient[..., None])[..., 0]
        trial_centers, trial_normals = _moved(centers, normals, steps)
        trial, _ = residuals(k, shape, trial_centers, trial_normals, points, directions, False)
        trial_cost, _ = _huber(trial)
        better = trial_cost < cost
        if not better.any() and damping.min() > 1e6:
            break
        centers = np.where(better[:, None], trial_centers, centers)
        normals = np.where(better[:, None], trial_normals, normals)
        damping = np.where(better, np.maximum(damping / 10, 1e-9), damping * 10)
        residual, jacobian = residuals(k, shape, centers, normals, points, directions, True)
        cost, weight = _huber(residual)
    inliers = np.abs(residual) <= INLIER_PX
    rms = np.sqrt((residual * residual * inliers).sum(axis=1) / np.maximum(inliers.sum(axis=1), 1))
    return OutlineFit(centers, normals, cost, rms)


def outline_samples(k: Array, shape: HeadShape, center: Array, normal: Array, spacing_px: float = 1.5) -> tuple[Array, Array]:
    """Points about `spacing_px` apart along the predicted outline (undistorted pixels), with outward normals.

    The support point of a rim for direction u is the pole C* (u, -h) of its tangent; the straight
    tangents between the rims, where the support jumps from one rim to the other, are filled in.
    """
    angles = np.linspace(-math.pi, math.pi, 720, endpoint=False)
    u = np.column_stack([np.cos(angles), np.sin(angles)])
    poles = []
    for c in (center, center - shape.thickness_mm * normal):
        q = _rim(k, c[None], normal[None], shape.radius_mm)[0]
        h, _ = _support(q[None], u)
        dual = np.array([[q[0], q[1], q[3]], [q[1], q[2], q[4]], [q[3], q[4], q[5]]])
        pole = np.column_stack([u, -h[0]]) @ dual.T
        poles.append((h[0], pole[:, :2] / pole[:, 2:3]))
    (h_top, x_top), (h_bottom, x_bottom) = poles
    support = np.where((h_bottom > h_top)[:, None], x_bottom, x_top)
    following = np.roll(support, -1, axis=0)
    chord = following - support
    length = np.linalg.norm(chord, axis=1)
    chord_normal = np.column_stack([chord[:, 1], -chord[:, 0]]) / np.maximum(length, 1e-12)[:, None]
    chord_normal *= np.sign(np.einsum("ij,ij->i", chord_normal, u))[:, None]
    pieces = np.maximum(length // spacing_px, 1).astype(int)
    index = np.repeat(np.arange(len(u)), pieces)
    fraction = (np.arange(len(index)) - np.repeat(np.cumsum(pieces) - pieces, pieces)) / pieces[index]
    points = support[index] + chord[index] * fraction[:, None]
    normals = np.where((fraction == 0)[:, None], u[index], chord_normal[index])
    # Keep one point per `spacing_px` of arc: the directions crowd where the outline bends sharply.
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    keep = np.concatenate([[True], np.diff(np.floor(arc / spacing_px)) > 0])
    return points[keep], normals[keep]


def _outline_support(k: Array, shape: HeadShape, center: Array, normal: Array, directions: Array) -> Array:
    centers, normals = center[None], normal[None]
    h_top, _ = _support(_rim(k, centers, normals, shape.radius_mm), directions)
    h_bottom, _ = _support(_rim(k, centers - shape.thickness_mm * normals, normals, shape.radius_mm), directions)
    return np.maximum(h_top, h_bottom)[0]


def exact_directions(k: Array, shape: HeadShape, center: Array, normal: Array, points: Array, directions: Array, rounds: int = 7) -> Array:
    """Per edge point, the direction u that maximises u.p - h(u): its signed distance to the convex outline.

    With the conic's normals instead, points on the straight tangents between the two rims, where
    the conic's normal is off, would read as lying inside the outline.
    """
    angle = np.arctan2(directions[:, 1], directions[:, 0])
    step = math.radians(8.0)

    def score(a: Array) -> Array:
        u = np.column_stack([np.cos(a), np.sin(a)])
        return np.einsum("ij,ij->i", u, points) - _outline_support(k, shape, center, normal, u)

    best = score(angle)
    for _ in range(rounds):
        for candidate in (angle - step, angle + step):
            value = score(candidate)
            better = value > best
            angle = np.where(better, candidate, angle)
            best = np.where(better, value, best)
        step /= 2
    return np.column_stack([np.cos(angle), np.sin(angle)])


def starting_normals(center: Array, hull_major_dir_px: tuple[float, float], axis_ratio: float, shape: HeadShape) -> list[Array]:
    """Normals to start from, besides the conic's own two solutions.

    Where the thickness dominates (tilt from the viewing ray below 2 atan(t / D), about 11.5 deg for
    the standard head), the outline is longest along the tilt, and major / minor = cos a + (t / D) sin a
    has two roots a in that range; both, with both signs of the azimuth along the outline's major axis.
    Where the outline is nearly round the azimuth is not known at all: a ring of azimuths at the
    crossover tilt.
    """
    ray = center / np.linalg.norm(center)
    toward_camera = -ray
    along = np.array([hull_major_dir_px[0], hull_major_dir_px[1], 0.0])
    along -= (along @ ray) * ray
    along /= np.linalg.norm(along)
    across = np.cross(ray, along)
    slope = shape.thickness_mm / (2 * shape.radius_mm)
    crossover = 2 * math.atan(slope)
    # cos a + slope sin a = rho  <=>  sqrt(1 + slope^2) cos(a - atan(slope)) = rho
    rho = min(max(axis_ratio, 1.0), math.sqrt(1 + slope * slope))
    offset = math.acos(min(rho / math.sqrt(1 + slope * slope), 1.0))
    tilts = {max(math.atan(slope) - offset, 0.0), math.atan(slope) + offset}
    normals = []
    for tilt in tilts:
        for sign in (1.0, -1.0):
            normals.append(math.cos(tilt) * toward_camera + math.sin(tilt) * sign * along)
    for j in range(CROSSOVER_AZIMUTHS):
        azimuth = 2 * math.pi * (j + 0.5) / CROSSOVER_AZIMUTHS
        direction = math.cos(azimuth) * along + math.sin(azimuth) * across
        normals.append(math.cos(crossover) * toward_camera + math.sin(crossover) * direction)
    return normals
