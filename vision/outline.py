"""The pin head's silhouette and the fit of its pose to the outline edges.

The head is a short cylinder, so its silhouette is the convex hull of the images of its two rims.
Each rim's image is a conic whose dual, in pixels, is K (R^2 (I - n n^T) - c c^T) K^T: its tangent
lines give the support function h(u) = max over the rim of u.x in closed form, exact under
perspective. The hull's support is the larger of the two rims' supports, and an edge point p with
outward normal u lies at signed distance u.p - h(u) from the predicted outline.

The fit is a Levenberg-Marquardt search run from many starting poses, because the cost has
several minima at small tilts: there the head's
thickness, not the foreshortening, shapes the outline, and a start from the outline's conic alone
can settle in the wrong one. Its inner loops are compiled (numba): a close-up is measured in
milliseconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from vision.geometry import Array

HUBER_PX = 0.5  # residuals beyond it count linearly: edges of shadows, the shaft, reflections
INLIER_PX = 1.5
CROSSOVER_AZIMUTHS = 8
CONVERGED = 1e-6  # relative decrease of the cost below which a fit stops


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

    def row(self, i: int) -> OutlineFit:
        return OutlineFit(
            self.centers[i : i + 1], self.normals[i : i + 1], self.costs[i : i + 1], self.rms_px[i : i + 1]
        )


@njit(cache=True)
def _entries_of(k: Array, m: Array, out: Array) -> None:
    """The six distinct entries of K m K^T (m symmetric)."""
    km = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            for n in range(3):
                km[i, j] += k[i, n] * m[n, j]
    for index, (i, j) in enumerate(((0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2))):
        out[index] = km[i, 0] * k[j, 0] + km[i, 1] * k[j, 1] + km[i, 2] * k[j, 2]


@njit(cache=True)
def _rim_entries(k: Array, c: Array, n: Array, radius: float, out: Array) -> None:
    m = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            m[i, j] = radius * radius * ((1.0 if i == j else 0.0) - n[i] * n[j]) - c[i] * c[j]
    _entries_of(k, m, out)


@njit(cache=True)
def _basis(n: Array) -> tuple[Array, Array]:
    """Two unit vectors orthogonal to n (the tilt directions)."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(n, helper)
    e1 /= math.sqrt(e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2])
    return e1, np.cross(n, e1)


@njit(cache=True)
def _rim_jacobian(
    k: Array, c: Array, n: Array, e1: Array, e2: Array, radius: float, thickness_shift: float, out: Array
) -> None:
    """d(entries)/d(centre x, y, z, tilt along e1, tilt along e2) into out (6 x 5).

    `thickness_shift` is t for the lower rim, whose centre c - t n moves with the tilt, else 0.
    """
    column = np.empty(6)
    m = np.empty((3, 3))
    for p in range(5):
        for i in range(3):
            for j in range(3):
                if p < 3:
                    m[i, j] = -((1.0 if i == p else 0.0) * c[j] + c[i] * (1.0 if j == p else 0.0))
                else:
                    e = e1 if p == 3 else e2
                    m[i, j] = -radius * radius * (e[i] * n[j] + n[i] * e[j]) + thickness_shift * (
                        e[i] * c[j] + c[i] * e[j]
                    )
        _entries_of(k, m, column)
        out[:, p] = column


@njit(cache=True)
def _support_and_gradient(q: Array, u0: float, u1: float, gradient: Array) -> float:
    """The rim ellipse's support h(u) = max over it of u.x (the outer tangent), and dh/dq into gradient."""
    a = q[0] * u0 * u0 + 2.0 * q[1] * u0 * u1 + q[2] * u1 * u1
    beta = q[3] * u0 + q[4] * u1
    gamma = q[5]  # negative for a circle in front of the camera
    root = math.sqrt(max(beta * beta - gamma * a, 1e-300))
    dh_da = 0.5 / root
    dh_dbeta = (1.0 - beta / root) / gamma
    gradient[0], gradient[1], gradient[2] = dh_da * u0 * u0, 2.0 * dh_da * u0 * u1, dh_da * u1 * u1
    gradient[3], gradient[4] = dh_dbeta * u0, dh_dbeta * u1
    gradient[5] = (a * gamma / (2.0 * root) - beta + root) / (gamma * gamma)
    return (beta - root) / gamma


@njit(cache=True, inline="always")
def _support(q: Array, u0: float, u1: float) -> float:
    a = q[0] * u0 * u0 + 2.0 * q[1] * u0 * u1 + q[2] * u1 * u1
    beta = q[3] * u0 + q[4] * u1
    return (beta - math.sqrt(max(beta * beta - q[5] * a, 1e-300))) / q[5]


@njit(cache=True)
def _rims(k: Array, c: Array, n: Array, radius: float, thickness: float) -> tuple[Array, Array]:
    """Dual-conic entries of the upper rim (centre c) and of the lower rim (c - t n)."""
    q_top, q_bottom = np.empty(6), np.empty(6)
    _rim_entries(k, c, n, radius, q_top)
    _rim_entries(k, c - thickness * n, n, radius, q_bottom)
    return q_top, q_bottom


@njit(cache=True, inline="always")
def _distance(q_top: Array, q_bottom: Array, px: float, py: float, u0: float, u1: float) -> float:
    """u.p - h(u): the point's signed distance from the outline, measured along u."""
    return u0 * px + u1 * py - max(_support(q_top, u0, u1), _support(q_bottom, u0, u1))


@njit(cache=True)
def _evaluate(k, radius, thickness, c, n, points, directions, with_jacobian, jtj, gradient) -> tuple[float, float, int]:
    """Huber cost of the edges against the outline of pose (c, n); with the Jacobian, also the
    IRLS normal equations (jtj, gradient). Returns the cost, the inliers' sum of squares and count."""
    q_top, q_bottom = _rims(k, c, n, radius, thickness)
    bottom = c - thickness * n
    d_top, d_bottom = np.zeros((6, 5)), np.zeros((6, 5))
    if with_jacobian:
        e1, e2 = _basis(n)
        _rim_jacobian(k, c, n, e1, e2, radius, 0.0, d_top)
        _rim_jacobian(k, bottom, n, e1, e2, radius, thickness, d_bottom)
        jtj[:, :] = 0.0
        gradient[:] = 0.0
    g_top, g_bottom, row = np.empty(6), np.empty(6), np.empty(5)
    cost, inlier_squares, inliers = 0.0, 0.0, 0
    for i in range(points.shape[0]):
        u0, u1 = directions[i, 0], directions[i, 1]
        h_top = _support(q_top, u0, u1)
        h_bottom = _support(q_bottom, u0, u1)
        lower = h_bottom > h_top
        r = u0 * points[i, 0] + u1 * points[i, 1] - (h_bottom if lower else h_top)
        magnitude = abs(r)
        if magnitude <= HUBER_PX:
            cost += 0.5 * r * r
            weight = 1.0
        else:
            cost += HUBER_PX * (magnitude - 0.5 * HUBER_PX)
            weight = HUBER_PX / magnitude
        if magnitude <= INLIER_PX:
            inlier_squares += r * r
            inliers += 1
        if with_jacobian:
            g, d = (g_bottom, d_bottom) if lower else (g_top, d_top)
            _support_and_gradient(q_bottom if lower else q_top, u0, u1, g)
            for p in range(5):
                row[p] = -(
                    g[0] * d[0, p] + g[1] * d[1, p] + g[2] * d[2, p] + g[3] * d[3, p] + g[4] * d[4, p] + g[5] * d[5, p]
                )
            for a in range(5):
                weighted = weight * row[a]
                gradient[a] += weighted * r
                for b in range(a + 1):
                    jtj[a, b] += weighted * row[b]
    if with_jacobian:
        for a in range(5):
            for b in range(a + 1, 5):
                jtj[a, b] = jtj[b, a]
    return cost, inlier_squares, inliers


@njit(cache=True)
def _moved(c: Array, n: Array, step: Array) -> tuple[Array, Array]:
    e1, e2 = _basis(n)
    moved = n + step[3] * e1 + step[4] * e2
    return c + step[:3], moved / math.sqrt(moved[0] * moved[0] + moved[1] * moved[1] + moved[2] * moved[2])


@njit(cache=True)
def _solve(a: Array, b: Array) -> Array:
    """a x = b for a small symmetric positive definite a (Cholesky; numba's own solver needs BLAS)."""
    size = b.shape[0]
    low = np.zeros((size, size))
    for i in range(size):
        for j in range(i + 1):
            total = a[i, j]
            for n in range(j):
                total -= low[i, n] * low[j, n]
            low[i, j] = math.sqrt(max(total, 1e-300)) if i == j else total / low[j, j]
    y = np.empty(size)
    for i in range(size):
        total = b[i]
        for n in range(i):
            total -= low[i, n] * y[n]
        y[i] = total / low[i, i]
    x = np.empty(size)
    for i in range(size - 1, -1, -1):
        total = y[i]
        for n in range(i + 1, size):
            total -= low[n, i] * x[n]
        x[i] = total / low[i, i]
    return x


@njit(cache=True)
def _fit_all(k, radius, thickness, centers, normals, points, directions, iterations, costs, rms) -> None:
    """Levenberg-Marquardt from every start (rows of centers, normals: updated in place)."""
    jtj, gradient = np.empty((5, 5)), np.empty(5)
    unused_jtj, unused_gradient = np.empty((5, 5)), np.empty(5)
    for s in range(centers.shape[0]):
        c, n = centers[s].copy(), normals[s].copy()
        cost, squares, count = _evaluate(k, radius, thickness, c, n, points, directions, True, jtj, gradient)
        damping = 1e-3
        for _ in range(iterations):
            system = jtj.copy()
            for a in range(5):
                system[a, a] += damping * (jtj[a, a] + 1e-12)
            step = -_solve(system, gradient)
            c2, n2 = _moved(c, n, step)
            cost2, squares2, count2 = _evaluate(
                k, radius, thickness, c2, n2, points, directions, False, unused_jtj, unused_gradient
            )
            if cost2 < cost:
                converged = cost - cost2 < CONVERGED * cost
                c, n = c2, n2
                cost, squares, count = _evaluate(k, radius, thickness, c, n, points, directions, True, jtj, gradient)
                damping = max(damping / 10.0, 1e-9)
                if converged:
                    break
            else:
                damping *= 10.0
                if damping > 1e8:
                    break
        centers[s], normals[s] = c, n
        costs[s] = cost
        rms[s] = math.sqrt(squares / max(count, 1))


@njit(cache=True)
def _exact_directions(k, radius, thickness, c, n, points, directions) -> None:
    """In place: each direction turned to maximise u.p - h(u) (a shrinking three-point search on its angle)."""
    q_top, q_bottom = _rims(k, c, n, radius, thickness)
    for i in range(points.shape[0]):
        px, py = points[i, 0], points[i, 1]
        angle = math.atan2(directions[i, 1], directions[i, 0])
        best = _distance(q_top, q_bottom, px, py, math.cos(angle), math.sin(angle))
        step = math.radians(8.0)
        for _ in range(7):
            for candidate in (angle - step, angle + step):
                value = _distance(q_top, q_bottom, px, py, math.cos(candidate), math.sin(candidate))
                if value > best:
                    best, angle = value, candidate
            step /= 2.0
        directions[i, 0], directions[i, 1] = math.cos(angle), math.sin(angle)


def fit(
    k: Array, shape: HeadShape, centers: Array, normals: Array, points: Array, directions: Array, iterations: int = 20
) -> OutlineFit:
    """Levenberg-Marquardt from every start, Huber-weighted; `directions` are the edges' outward normals."""
    centers = np.array(centers, dtype=float).reshape(-1, 3)
    normals = np.array(normals, dtype=float).reshape(-1, 3)
    costs, rms = np.empty(len(centers)), np.empty(len(centers))
    _fit_all(
        np.asarray(k, float),
        shape.radius_mm,
        shape.thickness_mm,
        centers,
        normals,
        np.ascontiguousarray(points, dtype=float),
        np.ascontiguousarray(directions, dtype=float),
        iterations,
        costs,
        rms,
    )
    return OutlineFit(centers, normals, costs, rms)


@njit(cache=True)
def _residuals(k, radius, thickness, c, n, points, directions, out) -> None:
    q_top, q_bottom = _rims(k, c, n, radius, thickness)
    for i in range(points.shape[0]):
        out[i] = _distance(q_top, q_bottom, points[i, 0], points[i, 1], directions[i, 0], directions[i, 1])


def residuals(k: Array, shape: HeadShape, center: Array, normal: Array, points: Array, directions: Array) -> Array:
    """Signed distances (px) of the edges from the outline of one pose, along their directions."""
    points = np.ascontiguousarray(points, dtype=float).reshape(-1, 2)
    out = np.empty(len(points))
    _residuals(
        np.asarray(k, float),
        shape.radius_mm,
        shape.thickness_mm,
        np.asarray(center, float),
        np.asarray(normal, float),
        points,
        np.ascontiguousarray(directions, dtype=float).reshape(-1, 2),
        out,
    )
    return out


@njit(cache=True)
def _pole(q: Array, u0: float, u1: float, h: float) -> tuple[float, float]:
    """The point where the rim touches its tangent (u, -h): the pole C* (u, -h)."""
    x = q[0] * u0 + q[1] * u1 - q[3] * h
    y = q[1] * u0 + q[2] * u1 - q[4] * h
    w = q[3] * u0 + q[4] * u1 - q[5] * h
    return x / w, y / w


@njit(cache=True)
def _outline_samples(k, radius, thickness, c, n, spacing, directions):
    q_top, q_bottom = _rims(k, c, n, radius, thickness)
    support = np.empty((directions, 2))
    u = np.empty((directions, 2))
    for i in range(directions):
        angle = -math.pi + 2.0 * math.pi * i / directions
        u0, u1 = math.cos(angle), math.sin(angle)
        u[i, 0], u[i, 1] = u0, u1
        h_top, h_bottom = _support(q_top, u0, u1), _support(q_bottom, u0, u1)
        support[i, 0], support[i, 1] = (
            _pole(q_bottom, u0, u1, h_bottom) if h_bottom > h_top else _pole(q_top, u0, u1, h_top)
        )
    points = np.empty((4 * directions + 4096, 2))
    normals = np.empty_like(points)
    count, travelled, last = 0, 0.0, -1.0
    for i in range(directions):
        j = (i + 1) % directions
        dx, dy = support[j, 0] - support[i, 0], support[j, 1] - support[i, 1]
        length = math.sqrt(dx * dx + dy * dy)
        # The chord's own normal where the support jumps (a straight tangent between the rims).
        nx, ny = (dy / length, -dx / length) if length > 1e-12 else (u[i, 0], u[i, 1])
        if nx * u[i, 0] + ny * u[i, 1] < 0:
            nx, ny = -nx, -ny
        pieces = max(int(length // spacing), 1)
        for p in range(pieces):
            t = p / pieces
            if travelled + t * length - last >= spacing or last < 0:  # one point per `spacing` of arc
                if count == points.shape[0]:
                    break
                points[count, 0], points[count, 1] = support[i, 0] + t * dx, support[i, 1] + t * dy
                normals[count, 0], normals[count, 1] = (u[i, 0], u[i, 1]) if p == 0 else (nx, ny)
                last = travelled + t * length
                count += 1
        travelled += length
    return points[:count].copy(), normals[:count].copy()


def outline_samples(
    k: Array, shape: HeadShape, center: Array, normal: Array, spacing_px: float = 1.5
) -> tuple[Array, Array]:
    """Points about `spacing_px` apart along the predicted outline (undistorted pixels), with outward normals.

    The support point of a rim for direction u is the pole C* (u, -h) of its tangent; the straight
    tangents between the rims, where the support jumps from one rim to the other, are filled in.
    """
    return _outline_samples(
        np.asarray(k, float),
        shape.radius_mm,
        shape.thickness_mm,
        np.asarray(center, float),
        np.asarray(normal, float),
        spacing_px,
        720,
    )


def exact_directions(
    k: Array, shape: HeadShape, center: Array, normal: Array, points: Array, directions: Array
) -> Array:
    """Per edge point, the direction u that maximises u.p - h(u): its signed distance to the convex outline.

    With the conic's normals instead, points on the straight tangents between the two rims, where
    the conic's normal is off, would read as lying inside the outline.
    """
    out = np.array(directions, dtype=float)
    _exact_directions(
        np.asarray(k, float),
        shape.radius_mm,
        shape.thickness_mm,
        np.asarray(center, float),
        np.asarray(normal, float),
        np.asarray(points, float),
        out,
    )
    return out


def starting_normals(
    center: Array, hull_major_dir_px: tuple[float, float], axis_ratio: float, shape: HeadShape
) -> list[Array]:
    """Normals to start from, besides the conic's own two solutions.

    Where the thickness dominates (tilt from the viewing ray below 2 atan(t / D), about 11.5 deg for
    the standard head), the outline is longest along the tilt, and major / minor = cos a + (t / D) sin a
    has two roots a in that range; both, with both signs of the azimuth along the outline's major axis.
    Where the outline is nearly round the azimuth is not known at all: a ring of azimuths at the
    crossover tilt.
    """
    ray = center / math.sqrt(float(center @ center))
    toward_camera = -ray
    along = np.array([hull_major_dir_px[0], hull_major_dir_px[1], 0.0])
    along -= float(along @ ray) * ray
    along /= math.sqrt(float(along @ along))
    across = np.array(
        [
            ray[1] * along[2] - ray[2] * along[1],
            ray[2] * along[0] - ray[0] * along[2],
            ray[0] * along[1] - ray[1] * along[0],
        ]
    )
    slope = shape.thickness_mm / (2 * shape.radius_mm)
    crossover = 2 * math.atan(slope)
    # cos a + slope sin a = rho  <=>  sqrt(1 + slope^2) cos(a - atan(slope)) = rho
    rho = min(max(axis_ratio, 1.0), math.sqrt(1 + slope * slope))
    offset = math.acos(min(rho / math.sqrt(1 + slope * slope), 1.0))
    tilts = {max(math.atan(slope) - offset, 0.0), math.atan(slope) + offset}
    normals = [math.cos(tilt) * toward_camera + math.sin(tilt) * sign * along for tilt in tilts for sign in (1.0, -1.0)]
    for j in range(CROSSOVER_AZIMUTHS):
        azimuth = 2 * math.pi * (j + 0.5) / CROSSOVER_AZIMUTHS
        normals.append(
            math.cos(crossover) * toward_camera
            + math.sin(crossover) * (math.cos(azimuth) * along + math.sin(azimuth) * across)
        )
    return normals
