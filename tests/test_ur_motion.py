"""Trapezoidal profiles of moveJ and moveL: durations in closed form, paths that end on target."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.ur_kinematics import MODELS, leading_speed
from simulators.ur.controller import Controller
from simulators.ur.motion import JointMove, LinearMove, Trapezoid
from vision.geometry import axis_angle_matrix, transform_pose


def test_trapezoid_and_triangle_durations() -> None:
    # 1 m at 0.5 m/s and 1 m/s^2: 0.5 s up, 1.5 s cruising, 0.5 s down.
    assert Trapezoid.plan(1.0, 0.5, 1.0).duration == pytest.approx(2.5)
    # 0.1 m cannot reach 1 m/s at 1 m/s^2: a triangle of 2 sqrt(0.1) s.
    triangle = Trapezoid.plan(0.1, 1.0, 1.0)
    assert triangle.speed == pytest.approx(math.sqrt(0.1)) and triangle.duration == pytest.approx(2 * math.sqrt(0.1))
    assert Trapezoid.plan(0.0, 1.0, 1.0).duration == 0.0
    with pytest.raises(ValueError):
        Trapezoid.plan(1.0, 0.0, 1.0)


@pytest.mark.parametrize(("distance", "speed", "acceleration"), [(1.0, 0.5, 1.0), (0.1, 1.0, 1.0), (2.0, 1.05, 1.4)])
def test_profile_is_continuous_monotonic_and_symmetric(distance: float, speed: float, acceleration: float) -> None:
    profile = Trapezoid.plan(distance, speed, acceleration)
    t = np.linspace(0, profile.duration, 2001)
    s = np.array([profile.fraction(x) for x in t])
    assert s[0] == 0.0 and s[-1] == 1.0 and np.all(np.diff(s) >= -1e-12)
    velocity = np.diff(s) * distance / np.diff(t)
    assert velocity.max() <= profile.speed * 1.001 and np.abs(np.diff(velocity)).max() < 0.01 * distance + 1e-3
    assert profile.fraction(profile.duration / 2) == pytest.approx(0.5)


def test_move_j_is_timed_by_the_joint_that_travels_farthest() -> None:
    start = np.zeros(6)
    target = np.array([0.2, -1.0, 0.5, 0.0, 0.1, 0.0])
    move = JointMove.plan(start, target, speed=1.0, acceleration=2.0)
    assert move.duration == pytest.approx(Trapezoid.plan(1.0, 1.0, 2.0).duration)
    assert np.allclose(move.at(move.duration), target) and np.allclose(move.at(0.0), start)
    middle = move.at(move.duration / 2)
    assert np.allclose(middle, target / 2)  # all joints in step


def test_no_joint_of_a_move_j_goes_faster_than_its_rating() -> None:
    """movej's speed is its leading joint's: a UR10e's wrists may turn at 180 deg/s, its base at 120 deg/s; the
    controller's move is timed so that neither exceeds its rating, and the cell asks for that speed itself."""
    ur10e = MODELS["ur10e"]
    controller = Controller("ur10e")
    start = controller.q.copy()
    wrist_led = start + np.array([0.5, 0.0, 0.0, 0.0, 0.0, 2.0])
    base_led = start + np.array([2.0, 0.0, 0.0, 0.0, 0.0, 0.5])
    assert leading_speed(ur10e, start, wrist_led, 3.1) == pytest.approx(3.1)
    assert leading_speed(ur10e, start, base_led, 3.1) == pytest.approx(math.radians(120.0))
    assert leading_speed(ur10e, start, base_led, 1.0) == pytest.approx(1.0)
    # the base turning a quarter of the leading wrist's way may go 4 x 120 deg/s: the wrist binds
    assert leading_speed(ur10e, start, wrist_led, 9.0) == pytest.approx(math.radians(180.0))
    fast, slow = (controller.plan_move("moveJ", target, 3.1, 8.0).move for target in (wrist_led, base_led))
    assert fast.duration == pytest.approx(Trapezoid.plan(2.0, 3.1, 8.0).duration)
    assert slow.duration == pytest.approx(Trapezoid.plan(2.0, math.radians(120.0), 8.0).duration)


def test_move_l_keeps_the_tool_on_a_straight_line_and_turns_it_in_step() -> None:
    start = np.eye(4)
    target = np.eye(4)
    target[:3, 3] = [0.3, -0.2, 0.1]
    target[:3, :3] = axis_angle_matrix([0.0, 0.0, 1.0], math.radians(40.0))
    move = LinearMove.plan(start, target, speed=0.25, acceleration=1.2)
    assert move.duration == pytest.approx(Trapezoid.plan(math.sqrt(0.14), 0.25, 1.2).duration)
    for t in np.linspace(0, move.duration, 9):
        pose = move.at(t)
        offset = pose[:3, 3]
        assert np.linalg.norm(np.cross(offset, target[:3, 3])) < 1e-12  # on the line
        turned = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(pose[:3, :3]) - 1) / 2))))
        assert turned == pytest.approx(40.0 * np.linalg.norm(offset) / np.linalg.norm(target[:3, 3]), abs=1e-6)
    assert np.allclose(move.at(move.duration), target)


def test_move_l_that_only_turns_is_timed_by_the_angle() -> None:
    start = np.eye(4)
    target = np.eye(4)
    target[:3, :3] = axis_angle_matrix([1.0, 0.0, 0.0], 1.0)
    move = LinearMove.plan(start, target, speed=0.5, acceleration=1.0)
    assert move.duration == pytest.approx(Trapezoid.plan(1.0, 0.5, 1.0).duration)
    assert np.allclose(move.at(move.duration), target)


def test_a_short_line_that_turns_the_tool_far_is_followed_and_timed_by_the_turning_wrist() -> None:
    """64 mm with the tool turned 150 deg about its axis: the last wrist turns 2.6 rad, some 0.2 rad per 5 mm
    of the line. Followed in steps of 5 mm alone that looked like a flip, and timed by the translation alone
    the wrist would have turned at 11 rad/s; followed in steps of the turn too, and slowed to the wrist's
    rating, it takes what the wrist needs."""
    controller = Controller("ur10e")
    controller.q = np.array([-1.69, -0.68, 1.91, -2.44, -1.31, 0.5])
    start = controller.tcp_transform()
    end = start.copy()
    end[:3, 3] += [0.06, 0.02, -0.01]
    end[:3, :3] = start[:3, :3] @ axis_angle_matrix([0.0, 0.0, 1.0], math.radians(150.0))
    plan = controller.plan_move("moveL", transform_pose(end), 0.75, 3.0)
    wrist_turn = abs(plan.joints[-1][5] - plan.joints[0][5])
    assert wrist_turn > 2.5
    assert plan.move.duration >= wrist_turn / MODELS["ur10e"].joint_speed_rad_s[5]
    steps = np.abs(np.diff(plan.joints, axis=0))
    assert float(np.max(steps)) < 0.05  # followed closely all the way
