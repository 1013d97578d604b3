"""The head's silhouette model against brute force, and its fit against known poses."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vision.geometry import circle_points, tilt_matrix
from vision.outline import HeadShape, exact_directions, fit, outline_samples, residuals

K = np.array([[2833.0, 0.0, 800.0], [0.0, 2833.0, 600.0], [0.0, 0.0, 1.0]])
SHAPE = HeadShape(radius_mm=9.9, thickness_mm=2.0)


def pose(tilt_deg: float, azimuth_rad: float, center=(12.0, -9.0, 300.0)) -> tuple[np.ndarray, np.ndarray]:
    """A head whose upper face points back at the camera, tilted from the camera's -z."""
    normal = tilt_matrix(math.radians(tilt_deg), azimuth_rad) @ np.array([0.0, 0.0, -1.0])
    return np.array(center), normal / np.linalg.norm(normal)


def projected_rims(center: np.ndarray, normal: np.ndarray, count: int = 20000) -> np.ndarray:
    rims = np.vstack(
        [
            circle_points(center, normal, SHAPE.radius_mm, count),
            circle_points(center - SHAPE.thickness_mm * normal, normal, SHAPE.radius_mm, count),
        ]
    )
    return (rims[:, :2] / rims[:, 2:3]) * K[0, 0] + K[:2, 2]


@pytest.mark.parametrize("tilt_deg", [0.0, 3.0, 11.5, 40.0, 80.0])
def test_support_function_is_the_hull_of_both_rims(tilt_deg: float) -> None:
    """h(u) in closed form equals the largest u.x over densely sampled, projected rims."""
    center, normal = pose(tilt_deg, 0.7)
    pixels = projected_rims(center, normal)
    angles = np.linspace(0, 2 * math.pi, 37)
    u = np.column_stack([np.cos(angles), np.sin(angles)])
    brute = (pixels @ u.T).max(axis=0)
    # residuals of the origin are -h(u)
    model = -residuals(K, SHAPE, center, normal, np.zeros((len(u), 2)), u)
    assert np.allclose(model, brute, atol=2e-3)


@pytest.mark.parametrize("tilt_deg", [2.0, 30.0, 75.0])
def test_outline_samples_lie_on_the_outline(tilt_deg: float) -> None:
    center, normal = pose(tilt_deg, 2.1)
    points, normals = outline_samples(K, SHAPE, center, normal)
    assert len(points) > 100
    gaps = np.linalg.norm(np.diff(np.vstack([points, points[:1]]), axis=0), axis=1)
    assert gaps.max() < 3.1  # at most twice the spacing: no stretch left out, the straight tangents included
    assert np.abs(residuals(K, SHAPE, center, normal, points, normals)).max() < 0.005
    assert np.allclose(np.linalg.norm(normals, axis=1), 1.0)


def test_exact_directions_turn_wrong_normals_into_distances() -> None:
    """Points on the outline read as 0 px away once their directions are refined; with directions
    10 deg off they would read as inside."""
    center, normal = pose(70.0, 0.3)
    points, normals = outline_samples(K, SHAPE, center, normal)
    turn = math.radians(10.0)
    rotation = np.array([[math.cos(turn), -math.sin(turn)], [math.sin(turn), math.cos(turn)]])
    wrong = normals @ rotation.T
    assert residuals(K, SHAPE, center, normal, points, wrong).min() < -0.5
    refined = exact_directions(K, SHAPE, center, normal, points, wrong)
    assert np.abs(residuals(K, SHAPE, center, normal, points, refined)).max() < 0.01


@pytest.mark.parametrize("tilt_deg", [6.0, 30.0, 70.0])
def test_fit_recovers_the_pose_from_noisy_edges(tilt_deg: float) -> None:
    center, normal = pose(tilt_deg, 1.3)
    points, normals = outline_samples(K, SHAPE, center, normal)
    rng = np.random.default_rng(4)
    noisy = points + normals * rng.normal(0.0, 0.1, (len(points), 1))
    start_center = center + np.array([0.8, -0.6, 6.0])
    start_normal = tilt_matrix(math.radians(3.0), 0.4) @ normal
    result = fit(K, SHAPE, start_center[None], start_normal[None], noisy, normals)
    assert np.linalg.norm(result.centers[0] - center) < 0.15
    assert math.degrees(math.acos(min(1.0, float(result.normals[0] @ normal)))) < 0.3
    assert 0.05 < result.rms_px[0] < 0.15  # the added noise, not more


def test_fit_is_run_from_every_start() -> None:
    center, normal = pose(20.0, 0.0)
    points, normals = outline_samples(K, SHAPE, center, normal)
    mirrored = normal * np.array([-1.0, -1.0, 1.0])
    result = fit(K, SHAPE, np.array([center, center]), np.array([normal, mirrored]), points, normals)
    assert result.costs[0] < 1e-3 and result.costs[1] > 1.0  # the wrong side's outline does not fit
