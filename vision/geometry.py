"""Rigid transforms and rotations shared by vision and the simulators (4x4 matrices, mm, rad)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


def make_transform(rotation: ArrayLike, translation: ArrayLike) -> Array:
    """A 4x4 homogeneous transform from a 3x3 rotation and a translation."""
    transform = np.eye(4)
    transform[:3, :3] = np.asarray(rotation, dtype=float)
    transform[:3, 3] = np.asarray(translation, dtype=float)
    return transform


def invert_transform(transform: ArrayLike) -> Array:
    """The inverse of a rigid transform, without a general matrix inverse."""
    t = np.asarray(transform, dtype=float)
    rotation = t[:3, :3].T
    return make_transform(rotation, -rotation @ t[:3, 3])


def apply_transform(transform: ArrayLike, points: ArrayLike) -> Array:
    """Map points (N x 3 or 3) by a 4x4 transform."""
    t = np.asarray(transform, dtype=float)
    p = np.asarray(points, dtype=float)
    return p @ t[:3, :3].T + t[:3, 3]


def rot_z(angle_rad: float) -> Array:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def axis_angle_matrix(axis: ArrayLike, angle_rad: float) -> Array:
    """Rodrigues' rotation about a (not necessarily unit) axis."""
    k = np.asarray(axis, dtype=float)
    norm = np.linalg.norm(k)
    if norm == 0.0 or angle_rad == 0.0:
        return np.eye(3)
    k = k / norm
    cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle_rad) * cross + (1.0 - math.cos(angle_rad)) * cross @ cross


def tilt_matrix(tilt_rad: float, azimuth_rad: float) -> Array:
    """Rotation that tips +z by `tilt_rad` toward the direction `azimuth_rad` in the x-y plane."""
    return axis_angle_matrix([-math.sin(azimuth_rad), math.cos(azimuth_rad), 0.0], tilt_rad)


def unit(vector: ArrayLike) -> Array:
    v = np.asarray(vector, dtype=float)
    return v / np.linalg.norm(v)


def cross3(a: Array | Sequence[float], b: Array | Sequence[float]) -> Array:
    """Cross product of two 3-vectors; np.cross costs ten times more on single vectors."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]], dtype=float)


def orthonormal_basis(normal: ArrayLike) -> tuple[Array, Array]:
    """Two unit vectors that, with `normal`, form a right-handed orthonormal frame."""
    n = np.asarray(normal, dtype=float)
    x = cross3(n, (1.0, 0.0, 0.0)) if abs(n[0]) < 0.9 else cross3(n, (0.0, 1.0, 0.0))
    x /= math.sqrt(float(x @ x))
    return x, cross3(n, x)


def circle_points(center: ArrayLike, normal: ArrayLike, radius: float, count: int) -> Array:
    """`count` points (count x 3) evenly spaced on a 3D circle."""
    x, y = orthonormal_basis(normal)
    a = np.linspace(0.0, 2.0 * math.pi, count, endpoint=False)
    return np.asarray(center, dtype=float) + radius * (np.cos(a)[:, None] * x + np.sin(a)[:, None] * y)


def angle_between_rad(a: ArrayLike, b: ArrayLike) -> float:
    cosine = float(np.dot(unit(a), unit(b)))
    return math.acos(max(-1.0, min(1.0, cosine)))


def euler_zyx_deg(rotation: ArrayLike) -> tuple[float, float, float]:
    """Yaw, pitch, roll (Z-Y-X intrinsic) of a rotation matrix, in degrees."""
    r = np.asarray(rotation, dtype=float)
    pitch = math.asin(max(-1.0, min(1.0, -r[2, 0])))
    if abs(r[2, 0]) < 1.0 - 1e-12:
        yaw = math.atan2(r[1, 0], r[0, 0])
        roll = math.atan2(r[2, 1], r[2, 2])
    else:  # gimbal lock: put all the rotation about z into yaw
        yaw = math.atan2(-r[0, 1], r[1, 1])
        roll = 0.0
    return math.degrees(yaw), math.degrees(pitch), math.degrees(roll)


def look_at(eye: ArrayLike, target: ArrayLike, down_hint: ArrayLike = (0.0, -1.0, 0.0)) -> Array:
    """`T_world_camera` of an OpenCV camera at `eye` whose optical axis (+z) points at `target`.

    The camera's +y (image down) is kept as close to `down_hint` as the viewing direction allows,
    so a camera looking straight down on a pallet has its x along the pallet's x.
    """
    z_axis = unit(np.asarray(target, dtype=float) - np.asarray(eye, dtype=float))
    x_axis = np.cross(np.asarray(down_hint, dtype=float), z_axis)
    if np.linalg.norm(x_axis) < 1e-9:
        x_axis = np.cross([1.0, 0.0, 0.0] if abs(z_axis[0]) < 0.9 else [0.0, 1.0, 0.0], z_axis)
    x_axis = unit(x_axis)
    y_axis = np.cross(z_axis, x_axis)
    return make_transform(np.column_stack([x_axis, y_axis, z_axis]), eye)


def rotation_angle_rad(rotation: ArrayLike) -> float:
    """How far a rotation matrix turns, about whatever axis (rad, 0 to pi)."""
    return math.acos(max(-1.0, min(1.0, (float(np.trace(np.asarray(rotation, dtype=float))) - 1.0) / 2.0)))


def rotation_vector(rotation: ArrayLike) -> Array:
    """The axis-angle vector (axis times angle, rad) of a rotation matrix, exact to rounding at every angle.

    Through the unit quaternion, taken from the largest of its four squares (Shepperd's method), and
    the angle from atan2. Reading the axis off the skew part lost 1.6e-3 rad just short of a half turn
    (a tool pointing down with a small tilt), where that part vanishes; OpenCV's Rodrigues still errs
    2e-5 rad where it switches branches there, and rounds rotations under 1e-5 rad to none."""
    r = np.asarray(rotation, dtype=float)
    trace = float(np.trace(r))
    k = int(np.argmax([trace, r[0, 0], r[1, 1], r[2, 2]]))
    if k == 0:
        w = math.sqrt(max(1.0 + trace, 0.0)) / 2.0
        xyz = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]) / (4.0 * w)
    else:
        i, j, m = k - 1, k % 3, (k + 1) % 3
        xyz = np.zeros(3)
        xyz[i] = math.sqrt(max(1.0 + 2.0 * r[i, i] - trace, 0.0)) / 2.0
        xyz[j] = (r[j, i] + r[i, j]) / (4.0 * xyz[i])
        xyz[m] = (r[m, i] + r[i, m]) / (4.0 * xyz[i])
        w = (r[m, j] - r[j, m]) / (4.0 * xyz[i])
    if w < 0.0:  # q and -q are the same rotation: the one that turns at most a half turn
        w, xyz = -w, -xyz
    sine = float(np.linalg.norm(xyz))
    if sine < 1e-12:  # angle/sine tends to 2/w: the error is of the order of the angle squared
        return xyz * (2.0 / w)
    return xyz * (2.0 * math.atan2(sine, w) / sine)


def pose_transform(pose: ArrayLike, scale: float = 1.0) -> Array:
    """4x4 transform of a UR pose [x, y, z, rx, ry, rz] (axis-angle), its translation times `scale`."""
    p = np.asarray(pose, dtype=float)
    return make_transform(axis_angle_matrix(p[3:], float(np.linalg.norm(p[3:]))), p[:3] * scale)


def scaled(transform: ArrayLike, scale: float) -> Array:
    """The 4x4 transform with its translation times `scale` (metres to mm and back: a UR's kinematics work in m)."""
    t = np.array(transform, dtype=float)
    t[:3, 3] *= scale
    return t


def transform_pose(transform: ArrayLike, scale: float = 1.0) -> Array:
    """The UR pose [x, y, z, rx, ry, rz] of a 4x4 transform, its translation times `scale`."""
    t = np.asarray(transform, dtype=float)
    return np.concatenate([t[:3, 3] * scale, rotation_vector(t[:3, :3])])


def closest_points(p0: ArrayLike, p1: ArrayLike, q0: ArrayLike, q1: ArrayLike) -> tuple[Array, Array]:
    """The nearest points of the segments p0-p1 and q0-q1 to each other (a finger against a pin, both rods)."""
    p0, p1, q0, q1 = (np.asarray(v, dtype=float) for v in (p0, p1, q0, q1))
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f = float(d1 @ d1), float(d2 @ d2), float(d2 @ r)
    if a < 1e-12 and e < 1e-12:
        return p0, q0
    if a < 1e-12:
        return p0, q0 + min(max(f / e, 0.0), 1.0) * d2
    c = float(d1 @ r)
    if e < 1e-12:
        return p0 + min(max(-c / a, 0.0), 1.0) * d1, q0
    b = float(d1 @ d2)
    denominator = a * e - b * b
    s = min(max((b * f - c * e) / denominator, 0.0), 1.0) if denominator > 1e-12 else 0.0
    t = (b * s + f) / e
    if t < 0.0:
        t, s = 0.0, min(max(-c / a, 0.0), 1.0)
    elif t > 1.0:
        t, s = 1.0, min(max((b - c) / a, 0.0), 1.0)
    return p0 + s * d1, q0 + t * d2


def turned_toward(a: ArrayLike, b: ArrayLike, share: float) -> Array:
    """The unit vector a turned toward the unit vector b by this share of the angle between them."""
    a, b = unit(a), unit(b)
    angle = angle_between_rad(a, b)
    if angle < 1e-9:
        return a
    return unit((np.sin((1.0 - share) * angle) * a + np.sin(share * angle) * b) / np.sin(angle))
