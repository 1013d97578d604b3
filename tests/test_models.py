"""Closed-form checks of the vision models: camera, conics and circle poses, transforms, grip, thesis model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vision.camera import CameraModel, intersect_rays_plane
from vision.conic import Ellipse, circle_poses, conic_to_ellipse, fit_conic
from vision.geometry import (
    angle_between_rad,
    axis_angle_matrix,
    euler_zyx_deg,
    invert_transform,
    look_at,
    make_transform,
    rot_z,
    tilt_matrix,
)
from vision.grip import common_grip, fit_grip, leaned_across
from vision.pins import thesis_estimate
from vision.recipes import DEFAULT_PIN

F_PX = 2833.0
K = np.array([[F_PX, 0.0, 800.0], [0.0, F_PX, 600.0], [0.0, 0.0, 1.0]])
DISTORTION = [-0.06, 0.08, 0.001, -0.0005, 0.0]
CAMERA = CameraModel((1600, 1200), K, np.array(DISTORTION))
PIN_RADIUS_MM = 9.9


def ideal_corner_points(depth_mm: float) -> np.ndarray:
    """Camera-frame points at `depth_mm` whose distortion-free images are the four image corners and the centre."""
    pixels = np.array([[0.0, 0.0], [1599.0, 0.0], [0.0, 1199.0], [1599.0, 1199.0], [800.0, 600.0], [400.0, 900.0]])
    xy = (pixels - K[:2, 2]) / F_PX
    return np.column_stack([xy * depth_mm, np.full(len(xy), depth_mm)])


def angle_diff_deg(a: float, b: float) -> float:
    """Difference of two axis angles, which are only defined modulo 180 deg."""
    return abs((a - b + 90.0) % 180.0 - 90.0)


def ellipse_points(ellipse: Ellipse, count: int = 64) -> np.ndarray:
    """Exact points of an ellipse, for fits with a known answer."""
    a = np.linspace(0, 2 * math.pi, count, endpoint=False)
    phi = math.radians(ellipse.angle_deg)
    ca, sa = math.cos(phi), math.sin(phi)
    x = ellipse.axes[0] / 2 * np.cos(a)
    y = ellipse.axes[1] / 2 * np.sin(a)
    return np.column_stack([ellipse.center[0] + ca * x - sa * y, ellipse.center[1] + sa * x + ca * y])


# --- camera -------------------------------------------------------------------------------------


@pytest.mark.parametrize("depth_mm", [120.0, 300.0, 1200.0])
def test_project_backproject_round_trip_with_distortion(depth_mm: float) -> None:
    points = ideal_corner_points(depth_mm)
    pixels = CAMERA.project(points)
    # The distortion is strong enough at the corners that the round trip is not a pinhole one.
    pinhole = points[:, :2] / points[:, 2:] * F_PX + K[:2, 2]
    assert np.linalg.norm(pixels[0] - pinhole[0]) > 3.0
    assert np.all((pixels >= 0) & (pixels <= [1599, 1199]))
    back = CAMERA.backproject(pixels, points[:, 2])
    assert np.abs(back - points).max() < 1e-6


def test_raw_corner_pixels_round_trip() -> None:
    pixels = np.array([[0.5, 0.5], [1599.0, 0.0], [0.0, 1199.0], [1598.5, 1198.5], [3.0, 600.0]])
    points = CAMERA.backproject(pixels, 300.0)
    np.testing.assert_array_equal(points[:, 2], 300.0)
    assert np.abs(CAMERA.project(points) - pixels).max() < 1e-6


def test_optical_axis_projects_to_principal_point() -> None:
    pixels = CAMERA.project([[0.0, 0.0, 300.0], [0.0, 0.0, 1e4]])
    np.testing.assert_allclose(pixels, [[800.0, 600.0], [800.0, 600.0]], atol=1e-9)
    np.testing.assert_array_equal(CAMERA.principal_point, [800.0, 600.0])


def test_rays_are_unit_and_point_at_the_projected_points() -> None:
    points = ideal_corner_points(300.0)
    rays = CAMERA.rays(CAMERA.project(points))
    np.testing.assert_allclose(np.linalg.norm(rays, axis=1), 1.0, atol=1e-12)
    directions = points / np.linalg.norm(points, axis=1, keepdims=True)
    np.testing.assert_allclose(rays, directions, atol=1e-9)


def test_intersect_rays_plane_closed_form() -> None:
    directions = [[0.0, 0.0, 1.0], [1.0, 1.0, 1.0], [0.0, -3.0, -1.0]]
    # Plane z = 10 (normal not unit on purpose), rays from (1, 2, 3): t = 7, 7 and -7 along the z component.
    hits = intersect_rays_plane([1.0, 2.0, 3.0], directions, [5.0, -4.0, 10.0], [0.0, 0.0, 2.0])
    np.testing.assert_allclose(hits, [[1.0, 2.0, 10.0], [8.0, 9.0, 10.0], [1.0, 23.0, 10.0]], atol=1e-12)


def test_ray_parallel_to_plane_gives_nan() -> None:
    hits = intersect_rays_plane([0.0, 0.0, 0.0], [[1.0, 2.0, 0.0], [0.0, 0.0, 1.0]], [0.0, 0.0, 10.0], [0.0, 0.0, 1.0])
    assert np.isnan(hits[0]).all()
    np.testing.assert_allclose(hits[1], [0.0, 0.0, 10.0])


# --- conics and circle poses --------------------------------------------------------------------


@pytest.mark.parametrize(
    "ellipse",
    [
        Ellipse((812.5, 590.25), (240.0, 130.0), 35.0),
        Ellipse((-3.2, 7.5), (1.5, 1.2), 150.0),
        Ellipse((0.01, -0.02), (0.066, 0.02), 0.0),  # a pin head in normalised coordinates
    ],
)
def test_fit_conic_recovers_exact_ellipse(ellipse: Ellipse) -> None:
    fitted = conic_to_ellipse(fit_conic(ellipse_points(ellipse, 24)))
    np.testing.assert_allclose(fitted.center, ellipse.center, atol=1e-6)
    np.testing.assert_allclose(fitted.axes, ellipse.axes, atol=1e-6)
    assert angle_diff_deg(fitted.angle_deg, ellipse.angle_deg) < 1e-6


def test_fit_conic_needs_six_points() -> None:
    points = ellipse_points(Ellipse((0.0, 0.0), (4.0, 2.0), 10.0), 5)
    with pytest.raises(ValueError, match="at least 6 points"):
        fit_conic(points)


def random_circle(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre, camera-facing unit normal and exact rim points of a pin head at a random pose."""
    tilt = math.radians(rng.uniform(0.0, 80.0))
    rotation = tilt_matrix(tilt, rng.uniform(0.0, 2 * math.pi))
    center = np.array([rng.uniform(-40.0, 40.0), rng.uniform(-40.0, 40.0), rng.uniform(250.0, 350.0)])
    a = np.linspace(0.0, 2 * math.pi, 48, endpoint=False)
    rim = center + PIN_RADIUS_MM * (np.cos(a)[:, None] * rotation[:, 0] + np.sin(a)[:, None] * rotation[:, 1])
    normal = -rotation[:, 2]
    return center, (normal if normal @ center < 0 else -normal), rim


@pytest.mark.parametrize("seed", range(40))
def test_circle_poses_recovers_pose(seed: int) -> None:
    center, normal, rim = random_circle(np.random.default_rng(seed))
    poses = circle_poses(fit_conic(rim[:, :2] / rim[:, 2:]), PIN_RADIUS_MM)
    assert 1 <= len(poses) <= 2
    errors = [
        (float(np.linalg.norm(p.center - center)), math.degrees(angle_between_rad(p.normal, normal))) for p in poses
    ]
    assert any(c < 1e-4 and n < 1e-4 for c, n in errors), errors
    for pose in poses:
        assert pose.normal @ pose.center < 0
        assert np.linalg.norm(pose.normal) == pytest.approx(1.0, abs=1e-12)


# --- geometry -----------------------------------------------------------------------------------


def test_invert_transform_undoes_transform() -> None:
    transform = make_transform(axis_angle_matrix([0.3, -1.0, 2.0], 1.1), [120.0, -45.0, 610.0])
    np.testing.assert_allclose(invert_transform(transform) @ transform, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(transform @ invert_transform(transform), np.eye(4), atol=1e-12)


@pytest.mark.parametrize(
    ("tilt_deg", "azimuth_deg"), [(0.0, 0.0), (30.0, 0.0), (45.0, 90.0), (80.0, 225.0), (12.5, -60.0)]
)
def test_tilt_matrix_tips_z_toward_azimuth(tilt_deg: float, azimuth_deg: float) -> None:
    t, az = math.radians(tilt_deg), math.radians(azimuth_deg)
    rotation = tilt_matrix(t, az)
    expected = [math.sin(t) * math.cos(az), math.sin(t) * math.sin(az), math.cos(t)]
    np.testing.assert_allclose(rotation @ [0.0, 0.0, 1.0], expected, atol=1e-12)
    assert math.degrees(angle_between_rad(rotation[:, 2], [0.0, 0.0, 1.0])) == pytest.approx(tilt_deg, abs=1e-9)
    np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-12)


def test_look_at_straight_down() -> None:
    pose = look_at([0.0, 0.0, 500.0], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(pose[:3, 0], [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(pose[:3, 1], [0.0, -1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(pose[:3, 2], [0.0, 0.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(pose[:3, 3], [0.0, 0.0, 500.0], atol=1e-12)
    assert np.linalg.det(pose[:3, :3]) == pytest.approx(1.0, abs=1e-12)


def test_euler_zyx_of_pure_yaw() -> None:
    assert euler_zyx_deg(rot_z(math.radians(30.0))) == pytest.approx((30.0, 0.0, 0.0), abs=1e-12)


# --- grip ---------------------------------------------------------------------------------------


def test_common_grip_of_two_upright_pins() -> None:
    down_to_camera = [0.0, 0.0, -1.0]
    grip = common_grip([140.0, 0.0, 300.0], down_to_camera, [-140.0, 0.0, 300.0], down_to_camera)
    np.testing.assert_allclose(grip.point_mm, [0.0, 0.0, 300.0], atol=1e-12)
    assert grip.spacing_mm == pytest.approx(280.0, abs=1e-12)
    assert grip.axes_apart_deg == pytest.approx(0.0, abs=1e-9)
    assert grip.axis_misalignment_deg == pytest.approx((0.0, 0.0), abs=1e-9)
    np.testing.assert_allclose(grip.rotation.T @ grip.rotation, np.eye(3), atol=1e-12)
    assert np.linalg.det(grip.rotation) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(grip.rotation[:, 0], [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(grip.rotation[:, 2], [0.0, 0.0, 1.0], atol=1e-12)
    assert grip.euler_zyx_deg == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)


def test_a_grip_tilted_along_ab_takes_pins_leaning_beyond_the_axis_tolerance() -> None:
    lean = tilt_matrix(math.radians(12.0), 0.0) @ np.array([0.0, 0.0, 1.0])  # both pins lean 12 deg along AB
    assert common_grip([95.0, 0.0, 0.0], lean, [-95.0, 0.0, 0.0], lean).axis_misalignment_deg == pytest.approx(
        (12.0, 12.0)
    )
    fit = fit_grip([95.0, 0.0, 0.0], lean, [-95.0, 0.0, 0.0], lean, 190.0, 5.0, 10.0)
    assert fit.takes and fit.limit == "capture z"  # tilted toward the axes, at the cost of some z error
    assert max(fit.grip.axis_misalignment_deg) < 10.0 and abs(fit.finger_error_mm[2]) < 5.0
    np.testing.assert_allclose(fit.grip.rotation.T @ fit.grip.rotation, np.eye(3), atol=1e-12)


def test_a_fitted_grip_of_upright_pins_at_the_finger_spacing_is_the_common_grip() -> None:
    up = [0.0, 0.0, 1.0]
    fit = fit_grip([95.0, 0.0, 0.0], up, [-95.0, 0.0, 0.0], up, 190.0, 5.0, 10.0)
    assert fit.share == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(
        fit.grip.rotation, common_grip([95.0, 0.0, 0.0], up, [-95.0, 0.0, 0.0], up).rotation, atol=1e-12
    )


def test_pins_too_far_apart_for_any_pose_are_not_taken_and_say_why() -> None:
    up = [0.0, 0.0, 1.0]
    fit = fit_grip([110.0, 0.0, 0.0], up, [-110.0, 0.0, 0.0], up, 190.0, 5.0, 10.0)  # 15 mm per finger
    assert not fit.takes and fit.share > 1.0 and fit.limit in ("capture x", "capture z")


def test_a_pitch_axis_sets_the_spacing_to_the_pins_within_its_travel() -> None:
    up = [0.0, 0.0, 1.0]
    fit = fit_grip([110.0, 0.0, 0.0], up, [-110.0, 0.0, 0.0], up, (100.0, 700.0), 5.0, 10.0)
    assert fit.takes and fit.finger_spacing_mm == pytest.approx(220.0, abs=1e-9)
    assert fit.finger_error_mm == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    short = fit_grip([40.0, 0.0, 0.0], up, [-40.0, 0.0, 0.0], up, (100.0, 700.0), 5.0, 10.0)
    assert short.finger_spacing_mm == 100.0 and not short.takes  # 80 mm apart: 10 mm short per finger


def test_a_grip_leaned_across_the_pin_line_keeps_the_fingers_on_the_pins_at_the_cost_of_axis_margin() -> None:
    up = [0.0, 0.0, 1.0]
    pins = ([95.0, 0.0, 0.0], up, [-95.0, 0.0, 0.0], up)
    fit = fit_grip(*pins, (100.0, 700.0), 5.0, 10.0)
    leaned = leaned_across(fit, pins, (100.0, 700.0), 5.0, 10.0, 6.0)
    assert leaned.takes and leaned.limit == "axis" and leaned.share == pytest.approx(0.6, abs=1e-9)
    assert leaned.finger_error_mm == pytest.approx((0.0, 0.0, 0.0), abs=1e-9) and leaned.finger_spacing_mm == 190.0
    np.testing.assert_allclose(leaned.grip.rotation[:, 0], fit.grip.rotation[:, 0], atol=1e-12)  # about its x
    assert leaned.grip.rotation[1, 2] == pytest.approx(math.sin(math.radians(6.0)), abs=1e-12)  # approach leaned
    assert not leaned_across(fit, pins, (100.0, 700.0), 5.0, 10.0, 12.0).takes  # beyond the axis tolerance


# --- the thesis' scaling model ------------------------------------------------------------------


def test_thesis_estimate_at_image_centre() -> None:
    major = F_PX * DEFAULT_PIN.top_diameter_mm / 300.0
    ellipse = Ellipse((800.0, 600.0), (major, major * math.cos(math.radians(30.0))), 0.0)
    estimate = thesis_estimate(CAMERA.with_distortion(np.zeros(5)), ellipse, DEFAULT_PIN)
    np.testing.assert_allclose(estimate.top_center_mm, [0.0, 0.0, 300.0], atol=1e-9)
    assert estimate.theta_deg == pytest.approx(30.0, abs=1e-9)
    expected_grip_z = 300.0 + DEFAULT_PIN.grip_offset_mm * math.cos(math.radians(30.0))
    np.testing.assert_allclose(estimate.grip_point_mm, [0.0, 0.0, expected_grip_z], atol=1e-9)
