"""Rotation vectors, the form every commanded UR pose takes: exact to rounding at any angle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vision.geometry import axis_angle_matrix, pose_transform, rotation_vector, transform_pose

TURN_ERROR_RAD = 1e-12  # rounding: a quaternion read off the largest of its four squares


def _round_trip_error_rad(rotation: np.ndarray) -> float:
    vector = rotation_vector(rotation)
    back = axis_angle_matrix(vector, float(np.linalg.norm(vector)))
    return float(np.linalg.norm(back - rotation)) / math.sqrt(2.0)  # the angle between them, to first order


@pytest.mark.parametrize("short_of_half_turn_rad", [0.0, 1e-9, 1e-7, 1.07e-6, 3e-6, 1e-5, 1e-4, 1e-3, 0.1])
def test_rotations_near_a_half_turn_come_back_whole(short_of_half_turn_rad: float) -> None:
    """A tool pointing down with a small tilt is a rotation just short of a half turn: the old reading of
    the axis off the skew part lost 1.6e-3 rad 1.07e-6 rad short of it."""
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(200):
        axis = rng.normal(size=3)
        rotation = axis_angle_matrix(axis / np.linalg.norm(axis), math.pi - short_of_half_turn_rad)
        worst = max(worst, _round_trip_error_rad(rotation))
    assert worst < TURN_ERROR_RAD


def test_small_and_general_rotations_keep_their_axis_and_angle() -> None:
    rng = np.random.default_rng(8)
    for angle in (0.0, 1e-8, 0.3, 2.0, 3.0):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        assert rotation_vector(axis_angle_matrix(axis, angle)) == pytest.approx(axis * angle, abs=1e-15)


def test_a_ur_pose_survives_the_trip_through_a_transform() -> None:
    pose = np.array([0.4, -0.2, 0.3, 0.0, math.pi - 2e-6, 1e-3])  # metres, the tool pointing down, tilted
    back = transform_pose(pose_transform(pose))
    assert back[:3] == pytest.approx(pose[:3], abs=1e-12)
    assert float(np.linalg.norm(pose_transform(back) - pose_transform(pose))) < TURN_ERROR_RAD
