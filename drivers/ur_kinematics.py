"""Forward and analytic inverse kinematics of the UR e-Series arms, from UR's published DH parameters: the
UR simulator's arm, and the cell's own check of a path before it asks the controller to move it.

Standard DH: T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i). Poses are of the flange (no TCP offset) in
the base frame, metres, as the controller reports them. The inverse is the closed form for the
UR's geometry (three parallel middle joints, a spherical-free wrist): up to eight solutions,
shoulder left/right x elbow up/down x wrist flipped or not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from vision.geometry import Array, invert_transform

ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)
_COS_ALPHA, _SIN_ALPHA = tuple(math.cos(a) for a in ALPHA), tuple(math.sin(a) for a in ALPHA)
JOINT_LIMIT_RAD = 2 * math.pi  # every e-Series joint turns +-360 deg


@dataclass(frozen=True)
class ArmModel:
    name: str
    d: tuple[float, float, float, float, float, float]
    a: tuple[float, float, float, float, float, float]
    reach_m: float
    # each joint's rated top speed, base to last wrist (UR's technical specifications of the arm)
    joint_speed_rad_s: tuple[float, float, float, float, float, float]


# UR's "DH parameters for calculations of kinematics and dynamics" (universal-robots.com), and the rated
# joint speeds of each arm's technical specifications: 180 and 360 deg/s (UR3e), 180 deg/s (UR5e),
# 120 deg/s for the base and shoulder and 180 deg/s for the rest (UR10e, UR16e).
_DEG_S = math.pi / 180.0
MODELS = {
    "ur3e": ArmModel(
        "ur3e",
        (0.15185, 0.0, 0.0, 0.13105, 0.08535, 0.0921),
        (0.0, -0.24355, -0.2132, 0.0, 0.0, 0.0),
        0.500,
        (180 * _DEG_S,) * 3 + (360 * _DEG_S,) * 3,
    ),
    "ur5e": ArmModel(
        "ur5e",
        (0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996),
        (0.0, -0.425, -0.3922, 0.0, 0.0, 0.0),
        0.850,
        (180 * _DEG_S,) * 6,
    ),
    "ur10e": ArmModel(
        "ur10e",
        (0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655),
        (0.0, -0.6127, -0.57155, 0.0, 0.0, 0.0),
        1.300,
        (120 * _DEG_S,) * 2 + (180 * _DEG_S,) * 4,
    ),
    "ur16e": ArmModel(
        "ur16e",
        (0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655),
        (0.0, -0.4784, -0.36, 0.0, 0.0, 0.0),
        0.900,
        (120 * _DEG_S,) * 2 + (180 * _DEG_S,) * 4,
    ),
}


def half_turn_wrapped(angles: Any) -> Any:
    """The same angles (radians) within +-pi: the short way round."""
    return np.arctan2(np.sin(angles), np.cos(angles))


def leading_speed(model: ArmModel, start: Array, target: Array, speed: float) -> float:
    """The speed of a joint move's leading joint (the one that turns farthest; all turn in step, as movej's
    `v`), at most `speed`, at which no joint exceeds its rated speed: a wrist-led move may go faster than a
    base-led one."""
    turns = np.abs(np.asarray(target, dtype=float) - np.asarray(start, dtype=float))
    leading = float(np.max(turns))
    if leading == 0.0:
        return speed
    moving = turns > 0.0
    return min(speed, float(np.min(np.asarray(model.joint_speed_rad_s)[moving] * leading / turns[moving])))


def _link(model: ArmModel, i: int, q: float) -> Array:
    c, s = math.cos(q), math.sin(q)
    ca, sa = _COS_ALPHA[i], _SIN_ALPHA[i]
    return np.array(
        [
            [c, -s * ca, s * sa, model.a[i] * c],
            [s, c * ca, -c * sa, model.a[i] * s],
            [0.0, sa, ca, model.d[i]],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def forward(model: ArmModel, joints: Array) -> Array:
    """T_base_flange (4 x 4, metres) for six joint angles (radians)."""
    return link_frames(model, joints)[-1]


def link_frames(model: ArmModel, joints: Array) -> list[Array]:
    """The frame at the end of each of the six links in the base frame (metres): shoulder, elbow, wrist 1,
    wrist 2, wrist 3, flange."""
    frames, transform = [], np.eye(4)
    for i, q in enumerate(joints):
        transform = transform @ _link(model, i, float(q))
        frames.append(transform)
    return frames


Branch = tuple[float, float, float]  # shoulder, wrist and elbow signs of one of the eight solutions
BRANCHES: tuple[Branch, ...] = tuple((s, w, e) for s in (1.0, -1.0) for w in (1.0, -1.0) for e in (1.0, -1.0))


def inverse(model: ArmModel, T_base_flange: Array, tolerance: float = 1e-9) -> list[Array]:
    """Every joint solution (each in (-pi, pi]) that puts the flange at this pose; [] if unreachable."""
    return [q for q in (solve_branch(model, T_base_flange, b, tolerance) for b in BRANCHES) if q is not None]


def solve_branch(model: ArmModel, T_base_flange: Array, branch: Branch, tolerance: float = 1e-9) -> Array | None:
    """The one solution of a branch (shoulder left/right, wrist flipped or not, elbow up/down), or None.

    Following a path, the branch of the previous joints is the only one worth solving: an eighth
    of the work of `inverse`.
    """
    shoulder, wrist_sign, elbow = branch
    t = np.asarray(T_base_flange, dtype=float)
    d4, d6 = model.d[3], model.d[5]
    a2, a3 = model.a[1], model.a[2]
    wrist = t[:3, 3] - d6 * t[:3, 2]  # origin of frame 5
    radius = math.hypot(wrist[0], wrist[1])
    if radius < abs(d4) - tolerance:
        return None  # the wrist inside the cylinder the shoulder offset sweeps
    q1 = (
        math.atan2(wrist[1], wrist[0])
        + shoulder * math.acos(max(-1.0, min(1.0, d4 / max(radius, 1e-12))))
        + math.pi / 2
    )
    s1, c1 = math.sin(q1), math.cos(q1)
    cos5 = (t[0, 3] * s1 - t[1, 3] * c1 - d4) / d6
    if abs(cos5) > 1.0 + tolerance:
        return None
    q5 = wrist_sign * math.acos(max(-1.0, min(1.0, cos5)))
    s5 = math.sin(q5)
    if abs(s5) < 1e-10:
        q6 = 0.0  # wrist singular: q4 and q6 turn about one axis; take q6 = 0
    else:
        q6 = math.atan2(-(t[0, 1] * s1 - t[1, 1] * c1) / s5, (t[0, 0] * s1 - t[1, 0] * c1) / s5)
    t14 = invert_transform(_link(model, 0, q1)) @ t @ invert_transform(_link(model, 4, q5) @ _link(model, 5, q6))
    p13 = t14 @ np.array([0.0, -d4, 0.0, 1.0])
    x, y = p13[0], p13[1]
    cos3 = (x * x + y * y - a2 * a2 - a3 * a3) / (2 * a2 * a3)
    if abs(cos3) > 1.0 + tolerance:
        return None
    q3 = elbow * math.acos(max(-1.0, min(1.0, cos3)))
    q2 = math.atan2(y, x) - math.atan2(a3 * math.sin(q3), a2 + a3 * math.cos(q3))
    t34 = invert_transform(_link(model, 1, q2) @ _link(model, 2, q3)) @ t14
    q4 = math.atan2(t34[1, 0], t34[0, 0])
    joints = np.array([q1, q2, q3, q4, q5, q6])
    solution = half_turn_wrapped(joints)
    # np.allclose(forward, t, atol=1e-6) written out: a moveL solves this for every 5 mm of its line
    return solution if bool(np.all(np.abs(forward(model, solution) - t) <= 1e-6 + 1e-5 * np.abs(t))) else None


def singularity(model: ArmModel, q: Array, margin: float) -> str:
    """Why these joints are within `margin` (rad, or m for the shoulder) of one of the arm's singularities,
    or '': wrist 2 at 0 or half a turn (wrist 1 and 3 in line), the elbow stretched or folded, the wrist
    over the base's axis. A UR refuses a straight line that passes one."""
    if abs(math.sin(q[4])) < margin:
        return "wrist singularity"
    if abs(math.sin(q[2])) < margin:
        return "elbow singularity"
    flange = forward(model, q)
    wrist = flange[:3, 3] - model.d[5] * flange[:3, 2]
    if math.hypot(wrist[0], wrist[1]) < abs(model.d[3]) + margin:
        return "shoulder singularity"
    return ""


def branch_of(model: ArmModel, joints: Array) -> Branch:
    """The branch whose solution for these joints' own pose is these joints."""
    pose = forward(model, joints)
    wrapped = half_turn_wrapped(joints)
    for branch in BRANCHES:
        q = solve_branch(model, pose, branch)
        if q is not None and np.allclose(half_turn_wrapped(q - wrapped), 0.0, atol=1e-6):
            return branch
    raise ValueError("no branch reproduces these joints (a singular configuration)")


def nearest(solutions: list[Array], current: Array) -> Array | None:
    """The solution closest to the current joints, each joint taken within +-360 deg the short way."""
    best, best_distance = None, math.inf
    current = np.asarray(current, dtype=float)
    for solution in solutions:
        wrapped = current + half_turn_wrapped(solution - current)
        if np.any(np.abs(wrapped) > JOINT_LIMIT_RAD):
            wrapped = np.where(np.abs(wrapped) > JOINT_LIMIT_RAD, wrapped - np.sign(wrapped) * 2 * math.pi, wrapped)
        distance = float(np.max(np.abs(wrapped - current)))
        if distance < best_distance:
            best, best_distance = wrapped, distance
    return best
