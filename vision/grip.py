"""The common gripping point of a wicket's two pins (thesis eq. 3.6) and the gripper's rotation (outlook 2)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from vision.geometry import Array, angle_between_rad, euler_zyx_deg, unit


@dataclass(frozen=True)
class CommonGrip:
    point_mm: Array  # O, the midpoint of the two gripping points
    rotation: Array  # 3 x 3: columns are the gripper's x (from pin B to pin A), y, z (approach, down the pins)
    euler_zyx_deg: tuple[float, float, float]
    spacing_mm: float  # |AB|
    axes_apart_deg: float  # angle between the two pin axes
    axis_misalignment_deg: tuple[float, float]  # each pin axis against the gripper's approach (-z)


def common_grip(grip_a: ArrayLike, axis_a: ArrayLike, grip_b: ArrayLike, axis_b: ArrayLike) -> CommonGrip:
    """Gripper pose that takes pin A (at +a) and pin B (at -a) at once.

    The gripper's x runs along BA; its approach z runs down the mean pin axis, made orthogonal to x.
    """
    a, b = np.asarray(grip_a, float), np.asarray(grip_b, float)
    na, nb = unit(axis_a), unit(axis_b)
    x = unit(a - b)
    z = -unit(na + nb)
    z = unit(z - (z @ x) * x)
    y = np.cross(z, x)
    rotation = np.column_stack([x, y, z])
    return CommonGrip(
        point_mm=(a + b) / 2.0,
        rotation=rotation,
        euler_zyx_deg=euler_zyx_deg(rotation),
        spacing_mm=float(np.linalg.norm(a - b)),
        axes_apart_deg=math.degrees(angle_between_rad(na, nb)),
        axis_misalignment_deg=(math.degrees(angle_between_rad(na, -z)), math.degrees(angle_between_rad(nb, -z))),
    )
