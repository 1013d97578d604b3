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


@dataclass(frozen=True)
class FittedGrip:
    """The gripper pose that takes both pins with the most margin, and how much margin that is."""

    grip: CommonGrip  # its rotation is the fitted one
    # finger A's offset to its gripping point, tool axes (B's is the opposite)
    finger_error_mm: tuple[float, float, float]
    share: float  # the worst error as a share of its tolerance: at most 1 takes the wicket
    limit: str  # which tolerance binds: "capture x", "capture y", "capture z" or "axis"
    finger_spacing_mm: float  # where the fingers stand: the fixed spacing, or the one chosen within the range

    @property
    def takes(self) -> bool:
        return self.share <= 1.0


def fit_grip(
    grip_a: ArrayLike,
    axis_a: ArrayLike,
    grip_b: ArrayLike,
    axis_b: ArrayLike,
    finger_spacing_mm: float | tuple[float, float],
    capture_tolerance_mm: float,
    axis_tolerance_deg: float,
    max_tilt_deg: float = 15.0,
    step_deg: float = 0.1,
) -> FittedGrip:
    """The common grip tilted about its own y (pins leaning along AB, or standing wider or closer than
    the fingers) as far as it gains margin: tilting moves the fingers off the pins along z by
    |AB|/2 sin(tilt) but brings the approach onto the axes. Fingers are at +-spacing/2 on the tool's x
    around the midpoint, so both fingers' errors are equal and opposite; the tilt is searched on a grid.

    `finger_spacing_mm` a (low, high) range: a pitch axis sets the spacing, chosen for each tilt where
    the fingers meet the pins along x (within the range)."""
    base = common_grip(grip_a, axis_a, grip_b, axis_b)
    x0, y0, z0 = base.rotation.T
    best: FittedGrip | None = None
    for tilt in np.radians(np.arange(-max_tilt_deg, max_tilt_deg + step_deg / 2, step_deg)):
        x = math.cos(tilt) * x0 - math.sin(tilt) * z0
        z = math.sin(tilt) * x0 + math.cos(tilt) * z0
        fitted = judge_grip(
            np.column_stack([x, y0, z]),
            (grip_a, axis_a, grip_b, axis_b),
            finger_spacing_mm,
            capture_tolerance_mm,
            axis_tolerance_deg,
        )
        if best is None or fitted.share < best.share - 1e-12:
            best = fitted
    assert best is not None
    return best


def judge_grip(
    rotation: Array,
    pins: tuple[ArrayLike, ArrayLike, ArrayLike, ArrayLike],
    finger_spacing_mm: float | tuple[float, float],
    capture_tolerance_mm: float,
    axis_tolerance_deg: float,
) -> FittedGrip:
    """The grip at the pins' midpoint with this rotation (x toward pin A), the fingers at the spacing (or
    the one within the range where they meet the pins along x): how near each tolerance it comes."""
    grip_a, axis_a, grip_b, axis_b = pins
    low, high = finger_spacing_mm if isinstance(finger_spacing_mm, tuple) else (finger_spacing_mm, finger_spacing_mm)
    a, b = np.asarray(grip_a, float), np.asarray(grip_b, float)
    na, nb = unit(axis_a), unit(axis_b)
    z = rotation[:, 2]
    half = rotation.T @ ((a - b) / 2.0)
    spacing = min(max(2.0 * float(half[0]), low), high)
    error = half - np.array([spacing / 2.0, 0.0, 0.0])
    misaligned = (math.degrees(angle_between_rad(na, -z)), math.degrees(angle_between_rad(nb, -z)))
    shares = [*(np.abs(error) / capture_tolerance_mm), max(misaligned) / axis_tolerance_deg]
    worst = int(np.argmax(shares))
    grip = CommonGrip(
        (a + b) / 2.0,
        rotation,
        euler_zyx_deg(rotation),
        float(np.linalg.norm(a - b)),
        math.degrees(angle_between_rad(na, nb)),
        misaligned,
    )
    return FittedGrip(
        grip,
        (float(error[0]), float(error[1]), float(error[2])),
        float(shares[worst]),
        ("capture x", "capture y", "capture z", "axis")[worst],
        spacing,
    )


def leaned_across(
    fit: FittedGrip,
    pins: tuple[ArrayLike, ArrayLike, ArrayLike, ArrayLike],
    finger_spacing_mm: float | tuple[float, float],
    capture_tolerance_mm: float,
    axis_tolerance_deg: float,
    lean_deg: float,
) -> FittedGrip:
    """The fitted grip turned about its own x (the line between the fingers) by `lean_deg`: its approach
    leans across the pin line, the tool's body away from a wall it would meet upright, at the cost of
    the margin on the pins' axes (the fingers stay on the pins)."""
    angle = math.radians(lean_deg)
    c, s = math.cos(angle), math.sin(angle)
    about_x = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    return judge_grip(fit.grip.rotation @ about_x, pins, finger_spacing_mm, capture_tolerance_mm, axis_tolerance_deg)
