"""Ellipses as conics: a direct least-squares fit, their parameters, and the 3D pose of a circle.

The circle pose follows the classic result that the image conic of a circle of known radius fixes
the circle's plane up to a two-fold ambiguity (as HALCON's get_circle_pose returns two poses):
both solutions are returned, and the caller chooses with other evidence (the pin's visible side).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike

from vision.geometry import Array, circle_points


@dataclass(frozen=True)
class Ellipse:
    center: tuple[float, float]
    axes: tuple[float, float]  # full lengths: major, minor
    angle_deg: float  # of the major axis from +u toward +v, in [0, 180)


@dataclass(frozen=True)
class CirclePose:
    center: Array  # camera frame, mm
    normal: Array  # unit, pointing toward the camera side of the plane


def fit_conic(points: ArrayLike) -> Array:
    """Direct least-squares ellipse fit (Fitzgibbon, Halir-Flusser), as a symmetric 3x3 conic.

    Points are normalised (mean 0, RMS radius sqrt 2) before the fit, so that the result is equally
    good for pixel and for normalised camera coordinates.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(p) < 6:
        raise ValueError("an ellipse fit needs at least 6 points")
    mean = p.mean(axis=0)
    scale = math.sqrt(2.0) / max(float(np.sqrt(((p - mean) ** 2).sum(axis=1).mean())), 1e-300)
    x, y = ((p - mean) * scale).T
    d1 = np.column_stack([x * x, x * y, y * y])
    d2 = np.column_stack([x, y, np.ones_like(x)])
    s1, s2, s3 = d1.T @ d1, d1.T @ d2, d2.T @ d2
    t = -np.linalg.solve(s3, s2.T)
    m = s1 + s2 @ t
    m = np.array([m[2] / 2.0, -m[1], m[0] / 2.0])
    _, vectors = np.linalg.eig(m)
    vectors = np.real(vectors)
    condition = 4 * vectors[0] * vectors[2] - vectors[1] ** 2
    candidates = np.nonzero(condition > 0)[0]
    if len(candidates) == 0:
        raise ValueError("the points do not lie on an ellipse")
    a1 = vectors[:, candidates[0]]
    a, b, c = a1
    d, e, f = t @ a1
    conic_n = np.array([[a, b / 2, d / 2], [b / 2, c, e / 2], [d / 2, e / 2, f]])
    # Undo the normalisation: p_n = S (p - mean)  ->  C = H^T C_n H with H the normalising map.
    h = np.array([[scale, 0.0, -scale * mean[0]], [0.0, scale, -scale * mean[1]], [0.0, 0.0, 1.0]])
    conic = h.T @ conic_n @ h
    return conic / np.linalg.norm(conic)


def fit_ellipse(points: ArrayLike) -> Ellipse:
    """OpenCV's ellipse fit, as an Ellipse: axes ordered major first, angle of the major axis in [0, 180)."""
    (cu, cv), (d1, d2), angle = cv2.fitEllipse(np.asarray(points, dtype=np.float32).reshape(-1, 2))
    return Ellipse(
        (float(cu), float(cv)),
        (float(max(d1, d2)), float(min(d1, d2))),
        float((angle + (90.0 if d2 > d1 else 0.0)) % 180.0),
    )


def image_of_circle(project: Callable[[Array], Array], center: ArrayLike, normal: ArrayLike, radius: float) -> Ellipse:
    """The ellipse fitted to a 3D circle's projected points: `ellipse_px` of the truth and of a measurement."""
    return fit_ellipse(project(circle_points(center, normal, radius, 360)))


def conic_to_ellipse(conic: ArrayLike) -> Ellipse:
    c = np.asarray(conic, dtype=float)
    a2 = c[:2, :2]
    center = np.linalg.solve(a2, -c[:2, 2])
    k = center @ a2 @ center - c[2, 2]  # (p - c)^T A (p - c) = k
    values, vectors = np.linalg.eigh(a2 / k)
    if np.any(values <= 0):
        raise ValueError("the conic is not an ellipse")
    semi = 1.0 / np.sqrt(values)  # ascending eigenvalues -> major first
    major_dir = vectors[:, 0]
    angle = math.degrees(math.atan2(major_dir[1], major_dir[0])) % 180.0
    return Ellipse((float(center[0]), float(center[1])), (float(2 * semi[0]), float(2 * semi[1])), angle)


def conic_distance(conic: ArrayLike, points: ArrayLike) -> Array:
    """First-order (Sampson) geometric distance of points to a conic, in the points' units."""
    c = np.asarray(conic, dtype=float)
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    h = np.column_stack([p, np.ones(len(p))])
    value = np.einsum("ni,ij,nj->n", h, c, h)
    gradient = 2 * h @ c[:, :2]
    return value / np.maximum(np.linalg.norm(gradient, axis=1), 1e-300)


def circle_poses(conic_normalized: ArrayLike, radius: float) -> list[CirclePose]:
    """The two poses of a circle of `radius` whose image, in normalised coordinates, is this conic.

    In the conic's eigenframe (lambda1 >= lambda2 > 0 > lambda3) the planes that cut the viewing
    cone in circles have normals (+-sqrt((l1 - l2) / (l1 - l3)), 0, sqrt((l2 - l3) / (l1 - l3))).
    For each, the section of the cone by the plane n.q = 1 is solved for its centre and radius, and
    scaled to the known radius.
    """
    c = np.asarray(conic_normalized, dtype=float)
    c = (c + c.T) / 2
    values, vectors = np.linalg.eigh(c)
    if np.sum(values > 0) < 2:
        values, c = -values, -c
    order = np.argsort(values)[::-1]  # l1 >= l2 > 0 > l3
    l1, l2, l3 = values[order]
    v = vectors[:, order]
    if not (l2 > 0 > l3):
        raise ValueError("the conic is not the image of a circle in front of the camera")
    along1 = math.sqrt(max(l1 - l2, 0.0) / (l1 - l3))
    along3 = math.sqrt(max(l2 - l3, 0.0) / (l1 - l3))
    lam = np.diag([l1, l2, l3])
    poses = []
    for sign in (1.0, -1.0) if along1 > 1e-9 else (1.0,):
        m = np.array([sign * along1, 0.0, along3])
        u = np.array([0.0, 1.0, 0.0])
        w = np.cross(m, u)
        q0 = m
        aa = u @ lam @ u
        cc = w @ lam @ w
        a_mean = (aa + cc) / 2
        dd = u @ lam @ q0
        ee = w @ lam @ q0
        ff = q0 @ lam @ q0
        alpha, beta = -dd / a_mean, -ee / a_mean
        rho2 = (dd * dd + ee * ee) / (a_mean * a_mean) - ff / a_mean
        if rho2 <= 0:
            continue
        center_q = (q0 + alpha * u + beta * w) * (radius / math.sqrt(rho2))
        center = v @ center_q
        normal = v @ m
        if center[2] < 0:
            center = -center
        if normal @ center > 0:
            normal = -normal
        poses.append(CirclePose(center, normal / np.linalg.norm(normal)))
    return poses
