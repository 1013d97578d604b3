"""The cell's motion planning against the UR controller model in this process: the straight line from a
close-up is checked as the controller moves it, and no joint move goes to another branch of the arm."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest

from cell.config import load_cell
from cell.motion import Motion, Unreachable
from cell.straighten import LeaningPin, plan_push
from simulators.inprocess.robot import ModelRobot
from simulators.ur.controller import Controller
from tests.sims import ROOT
from vision.geometry import axis_angle_matrix, invert_transform, make_transform


@pytest.fixture()
def motion() -> Motion:
    config = load_cell(ROOT / "config" / "cell-twin.yaml")
    controller = Controller("ur10e")
    controller.q = np.array([-1.69, -0.68, 1.91, -2.44, -1.31, 0.5])  # the tool down over the pallet
    return Motion(config, ModelRobot(controller))


def test_a_turning_line_is_checked_where_the_controller_moves_the_flange(motion, monkeypatch) -> None:
    """The controller moves its TCP, the flange, straight and turns it: the gripping point 180 mm out swings off
    the straight line between its ends, and that swing is what may touch a wall."""
    start = motion.tool_pose()
    goal = start.copy()
    goal[:3, :3] = start[:3, :3] @ axis_angle_matrix(np.array([0.0, 1.0, 0.0]), np.radians(40.0))
    goal[:3, 3] += [30.0, -20.0, -60.0]
    checked: list[np.ndarray] = []

    def clear(T: np.ndarray) -> bool:
        checked.append(T)
        return True

    monkeypatch.setattr(motion, "off_walls", clear)
    assert motion.line_clear(start, goal)
    assert len(checked) >= 10
    tool = invert_transform(motion.T_flange_tcp)
    a, b = (start @ tool)[:3, 3], (goal @ tool)[:3, 3]
    for T in checked:
        flange = (T @ tool)[:3, 3]
        off_line = np.linalg.norm(np.cross(flange - a, b - a)) / np.linalg.norm(b - a)
        assert off_line < 1e-6  # every checked flange on the straight line
    tcp_a, tcp_b = start[:3, 3], goal[:3, 3]
    swing = max(
        np.linalg.norm(np.cross(T[:3, 3] - tcp_a, tcp_b - tcp_a)) / np.linalg.norm(tcp_b - tcp_a) for T in checked
    )
    assert swing > 5.0  # while the gripping point leaves it


def test_a_pose_only_another_branch_of_the_arm_reaches_is_refused_and_a_working_one_is_not(motion) -> None:
    working = motion.robot.forward_kinematics([-1.45, -0.6, 1.72, -2.97, -1.91, 1.59])
    joints = motion.joints_for(working)
    np.testing.assert_allclose(motion.robot.forward_kinematics(joints), working, atol=1e-6)
    assert motion.reachable(motion.T_pallet_base @ working @ motion.T_flange_tcp)
    upward = working.copy()
    upward[:3, :3] = working[:3, :3] @ np.diag([1.0, -1.0, -1.0])  # the tool pointing up: the wrist must flip
    with pytest.raises(Unreachable, match="another branch"):
        motion.joints_for(upward)
    assert not motion.reachable(motion.T_pallet_base @ upward @ motion.T_flange_tcp)


def test_a_push_near_the_base_tilts_the_tool_back_on_the_working_branch(motion) -> None:
    """Near the base the arm folds, and a push's tool tilted back toward it turns wrist 1 some 2 rad below
    its working angle: the same branch, reachable; its joints still elbow up, wrist 2 down."""
    config = motion.config
    recipe = config.recipes.by_name("s4-medium")
    lean = np.radians(20.0)
    pin = LeaningPin(np.array([565.0, 120.0, 65.0]), np.array([np.sin(lean), 0.0, np.cos(lean)]), 80.0)
    plan = plan_push(0, pin, recipe.pin, 190.0, config)
    assert not isinstance(plan, str), plan
    for pose in plan.poses:
        joints = motion.joints_for(config.T_base_pallet @ pose @ invert_transform(motion.T_flange_tcp))
        assert joints[2] > 0 and joints[4] < 0 and joints[3] < -np.pi / 2 - 1.6  # beyond the old 1.6 rad
        assert motion.reachable(pose)


def test_a_last_wrist_wound_near_its_limit_comes_back_rather_than_flip_the_arm(motion) -> None:
    """Wound to 6.06 rad, the wrist finds no solution on its side of the +-360 deg limit near the working
    configuration; the cell asked only half turns round and took a shoulder-and-wrist flip that swept the
    forearm through the pallet's near wall."""
    motion.robot.controller.q = np.array([-1.69, -0.68, 1.91, -2.44, -1.31, 6.06])
    goal = motion.robot.forward_kinematics([-4.13, -3.96, 1.27, 1.02, -2.0, 3.65])
    joints = motion.joints_for(goal)
    assert np.max(np.abs(joints[1:5] - np.array([-np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2]))) < 1.0
    assert abs(joints[0] + 1.41) < 0.1  # the base stays on the pallet's side
    np.testing.assert_allclose(motion.robot.forward_kinematics(joints), goal, atol=1e-6)


def test_a_line_through_a_wrist_flip_is_not_taken(motion) -> None:
    """A line along which the joints jump (a wrist flipping) is one the controller refuses, stopping its
    program: the cell checks the joints along it and never sends it. The goal itself is reachable, so what
    refuses the jump is the check, not the reach."""
    start = motion.tool_pose()
    flip_rotation = start[:3, :3] @ axis_angle_matrix(np.array([0.0, 0.0, 1.0]), np.pi)
    turned = make_transform(flip_rotation, start[:3, 3])
    far_joints = motion.robot.inverse_kinematics(
        motion.config.T_base_pallet @ turned @ invert_transform(motion.T_flange_tcp)
    )
    assert far_joints is not None
    # turning the tool half round about its own axis turns the last wrist by pi: followed in small steps, fine
    assert motion._followable(
        [
            start @ make_transform(axis_angle_matrix(np.array([0.0, 0.0, 1.0]), s * np.pi), np.zeros(3))
            for s in np.linspace(0.05, 1.0, 20)
        ],
        motion.robot.joints(),
    )
    # but a jump of half a turn between two neighbouring points is a flip
    assert not motion._followable([turned], motion.robot.joints())


def test_a_line_that_passes_near_a_singularity_is_not_taken(motion) -> None:
    """A UR refuses a straight line that passes a singularity and stops its program, even where the joints do
    not jump: the cell keeps its lines off them. Tool poses along which wrist 2 turns toward 0 (wrists 1
    and 3 in line) are followed while it stays a fifth of a radian off, and refused once it comes nearer."""
    start = motion.robot.joints()

    def poses(to_rad: float) -> list[np.ndarray]:
        joints = [np.array([*start[:4], q5, start[5]]) for q5 in np.linspace(start[4], to_rad, 60)[1:]]
        return [motion.T_pallet_base @ motion.flange_at(q) @ motion.T_flange_tcp for q in joints]

    assert motion._followable(poses(-0.2), start)
    assert not motion._followable(poses(-0.03), start)


def test_a_push_whose_way_cannot_be_followed_is_not_planned(motion) -> None:
    """A push's way (down beside the pin, along it) is straight lines from a joint move to its first pose:
    checked as one, the legs from where the joint move leaves the arm."""
    start = motion.tool_pose()
    down = start @ make_transform(np.eye(3), np.array([0.0, 0.0, 60.0]))
    assert motion.path_followable([start, down])
    q = motion.robot.joints()
    near_wrist = np.array([*q[:4], -0.03, q[5]])  # wrist 2 near 0: the second leg ends by a singularity
    assert not motion.path_followable(
        [start, down, motion.T_pallet_base @ motion.flange_at(near_wrist) @ motion.T_flange_tcp]
    )


def _tool(x_axis: list[float], z_axis: list[float], tcp_mm: list[float]) -> np.ndarray:
    x, z = np.asarray(x_axis, dtype=float), np.asarray(z_axis, dtype=float)
    return make_transform(np.column_stack([x, np.cross(z, x), z]), np.asarray(tcp_mm, dtype=float))


def test_a_finger_crossing_a_walls_top_edge_between_its_root_and_tip_is_not_off_the_walls(motion) -> None:
    """The tool leaning out over the x = max wall (1130 mm inside, 250 mm high): finger 1's tip is inside
    the wall below its top and its root is above the wall outside it, both allowed; between them the
    finger goes through the wall's top edge."""
    b = np.radians(40.0)
    x_axis, z_axis = [np.cos(b), 0.0, -np.sin(b)], [-np.sin(b), 0.0, -np.cos(b)]
    motion.finger_span_mm = (100.0, 100.0)
    leaning = _tool(x_axis, z_axis, [1061.7, 365.0, 272.1])  # finger 1's tip at (1100, 365, 240)
    assert not motion.off_walls(leaning)
    inward = _tool(x_axis, z_axis, [1031.7, 365.0, 272.1])  # 30 mm further in: the whole finger clears the edge
    assert motion.off_walls(inward)


def test_a_wider_spacing_is_no_cover_for_a_narrower_one_while_the_axis_moves(motion) -> None:
    """A tool tilted about y near the x = max wall: at 640 mm finger 1 stands high over the wall, at 190 mm
    it is inside it below its top. While the axis moves between the two, it may be at either."""
    a = np.radians(18.0)
    tilted = _tool([np.cos(a), 0.0, np.sin(a)], [np.sin(a), 0.0, -np.cos(a)], [1032.0, 365.0, 233.0])
    motion.finger_span_mm = (640.0, 640.0)
    assert motion.off_walls(tilted)
    motion.finger_span_mm = (190.0, 190.0)
    assert not motion.off_walls(tilted)
    motion.finger_span_mm = (190.0, 640.0)
    assert not motion.off_walls(tilted)


class AskedRobot(ModelRobot):
    """The controller model, counting the kinematics questions the cell sends it."""

    def __init__(self, controller: Controller) -> None:
        super().__init__(controller)
        self.asked: list[str] = []

    def inverse_kinematics(self, T_base_tool: np.ndarray, near: Sequence[float] | None = None) -> np.ndarray | None:
        self.asked.append("inverse")
        return super().inverse_kinematics(T_base_tool, near)

    def forward_kinematics(self, joints: Sequence[float]) -> np.ndarray:
        self.asked.append("forward")
        return super().forward_kinematics(joints)


def test_plans_are_checked_without_asking_the_controller_and_each_joint_move_asks_it_once(motion, monkeypatch) -> None:
    """Each kinematics question to a UR is a round trip of milliseconds, and a plan asks hundreds: the cell plans
    with the arm's published kinematics, which give the controller's own answers, and asks the controller
    only for the joints of a move it sends."""
    robot = AskedRobot(motion.robot.controller)
    planning = Motion(motion.config, robot)
    start = planning.tool_pose()
    goal = start.copy()
    goal[:3, 3] += [40.0, -30.0, -50.0]
    T_base_flange = motion.config.T_base_pallet @ goal @ invert_transform(motion.T_flange_tcp)
    assert planning.reachable(goal) and planning.line_clear(start, goal)
    planned = planning.joints_for(T_base_flange)
    assert robot.asked == []
    np.testing.assert_allclose(planning.solve(T_base_flange, planned.tolist()), planned, atol=1e-9)
    controllers = robot.inverse_kinematics(T_base_flange, planned.tolist())
    np.testing.assert_allclose(controllers, planned, atol=1e-6)  # the controller's answer, on the same branch
    robot.asked.clear()
    sent: list[np.ndarray] = []
    monkeypatch.setattr(planning, "move_joints", sent.append)
    planning.within_pallet(T_base_flange)
    assert robot.asked == ["inverse"] and len(sent) == 1
    np.testing.assert_allclose(robot.forward_kinematics(sent[0].tolist()), T_base_flange, atol=1e-6)


def _transit_to_the_place(motion: Motion, monkeypatch: pytest.MonkeyPatch) -> list[np.ndarray]:
    """The joints of each joint move a transit to the conveyor's place pose sends (the straight line down
    not made, no move made)."""
    sent: list[np.ndarray] = []
    monkeypatch.setattr(motion, "move_joints", sent.append)
    monkeypatch.setattr(motion, "straight", lambda pose: None)
    motion.transit(motion.config.T_base_place @ invert_transform(motion.T_flange_tcp))
    return sent


@pytest.mark.parametrize("base_rad", [-2.3, -1.0])
def test_a_transit_turns_the_base_one_way_by_way_of_a_pose_on_that_way(motion, monkeypatch, base_rad) -> None:
    """The base stays within +-180 deg, so from the pallet to the conveyor it may have to turn the long way
    round; the transit's pose halfway round must lie on that way, or the base turns to it and then a whole
    turn back (seen on the twin: 1.4 rad out, 4.9 rad back, 2 s of a 15 s cycle)."""
    motion.robot.controller.q[0] = base_rad  # over the pallet's one end or the other
    assert not motion.above_walls()  # low in the pallet: no direct joint move keeps at transit height
    start_joints = motion.robot.joints()
    sent = _transit_to_the_place(motion, monkeypatch)
    assert len(sent) == 2
    via, goal = (float(q[0]) for q in sent)
    swing = goal - start_joints[0]
    assert abs(swing) > 2.0  # the place lies across the pallet from here
    assert abs(via - start_joints[0]) + abs(goal - via) == pytest.approx(abs(swing), abs=1e-6)
    assert abs(via - start_joints[0]) == pytest.approx(abs(swing) / 2, abs=0.3)


def test_a_joint_move_led_by_the_base_is_sent_at_the_base_joints_rated_speed(motion, monkeypatch) -> None:
    """The twin's cell asks 3.14 rad/s of the leading joint, which a UR10e's wrists may turn and its base may not."""
    sent: list[float] = []
    monkeypatch.setattr(motion.robot, "move_joints", lambda joints, speed, acceleration: sent.append(speed))
    start = motion.robot.joints()
    motion.move_joints(start + np.array([1.5, 0.0, 0.0, 0.0, 0.0, 0.3]))
    motion.move_joints(start + np.array([0.3, 0.0, 0.0, 0.0, 0.0, 1.5]))
    assert sent == pytest.approx([np.radians(120.0), motion.config.file.speeds.joint_rad_s])
    assert motion.config.file.speeds.joint_rad_s > np.radians(120.0)


@pytest.mark.parametrize("wound_rad", [2 * np.pi - 0.8, -2 * np.pi + 0.8])
def test_the_last_wrist_goes_to_the_conveyor_unwound(motion, wound_rad) -> None:
    """Each wicket's yaw has a wrist angle within half a turn of the conveyor's: the wrist is brought to the
    conveyor at that angle, not a turn further the nearest way, so that it never winds up toward its limit
    (where it must unwind by most of a turn, 1.5 s of a cycle on the twin)."""
    centre = motion.place_wrist_rad
    motion.robot.controller.q[5] = centre + wound_rad  # wound most of a turn past it, in either direction
    place = motion.joints_for(motion.config.T_base_place @ invert_transform(motion.T_flange_tcp))
    assert place[5] == pytest.approx(centre, abs=1e-6)
    # and from there a pose within the window is reached the short way, even across half a turn
    motion.robot.controller.q = place
    turned = motion.config.T_base_place @ make_transform(
        axis_angle_matrix(np.array([0.0, 0.0, 1.0]), np.radians(170.0)), np.zeros(3)
    )
    q = motion.joints_for(turned @ invert_transform(motion.T_flange_tcp))
    assert abs(q[5] - place[5]) == pytest.approx(np.radians(170.0), abs=1e-3)


def test_a_transit_from_transit_height_goes_straight_there_in_one_joint_move_that_keeps_up(motion, monkeypatch) -> None:
    """From over the pallet at transit height, the direct joint move to the conveyor keeps the gripping point
    at transit height all the way (checked by the arm's kinematics): no stop halfway round."""
    config = motion.config
    lifted = motion.at_transit(motion.tool_pose())
    motion.robot.controller.q = motion.joints_for(config.T_base_pallet @ lifted @ invert_transform(motion.T_flange_tcp))
    start_joints = motion.robot.joints()
    sent = _transit_to_the_place(motion, monkeypatch)
    assert len(sent) == 1
    transit_z = (config.T_base_pallet @ [0.0, 0.0, config.file.pallet.transit_z_mm, 1.0])[2]
    for share in np.linspace(0.0, 1.0, 101):
        flange = motion.robot.forward_kinematics((start_joints + share * (sent[0] - start_joints)).tolist())
        assert (flange @ motion.T_flange_tcp)[2, 3] >= transit_z - 1.0
    assert abs(sent[0][0] - start_joints[0]) > 2.0  # a long swing of the base, in one move
    # a move that ends 300 mm lower sinks below transit height on its way
    low = motion.robot.forward_kinematics(sent[0].tolist())
    low[2, 3] -= 300.0
    sag = motion._transit_sag(start_joints, motion.joints_for(low), transit_z)
    assert sag is not None and sag > 250.0


def test_straight_lines_in_line_are_one_move_and_a_corner_is_two(motion, monkeypatch) -> None:
    """Off the conveyor's holders the tool goes up to the approach height and on up to leave the zone: in line,
    one move, with no stop between (the arm's braking and starting again)."""
    moved: list[np.ndarray] = []
    monkeypatch.setattr(motion, "straight", lambda pose, speed_mm_s=None: moved.append(pose))
    start = motion.tool_pose()
    up, higher = start.copy(), start.copy()
    up[2, 3] += 120.0
    higher[2, 3] += 320.0
    motion.straight_through([up, higher])
    assert len(moved) == 1 and np.allclose(moved[0], higher)
    moved.clear()
    aside = higher.copy()
    aside[0, 3] += 2.0  # 2 mm off the line up: a corner, taken as two lines
    motion.straight_through([up, aside])
    assert len(moved) == 2
    moved.clear()
    turned = higher.copy()
    turned[:3, :3] = higher[:3, :3] @ axis_angle_matrix(np.array([0.0, 0.0, 1.0]), 0.1)
    motion.straight_through([up, turned])  # the tool turns on the second line only: two moves
    assert len(moved) == 2
    moved.clear()
    motion.straight_through([higher, up])  # back down past the first pose: not in line between them
    assert len(moved) == 2


@pytest.mark.parametrize("base_rad", [-2.6, -2.0, -1.0, -0.5])
def test_the_base_stays_within_half_a_turn_either_way_even_where_the_short_way_crosses_it(motion, base_rad) -> None:
    """The cell is laid out so that no swing between the pallet and the conveyor crosses 180 deg; from a third
    of the twin's pallet the short way does, over the conveyor's far end (a base turned the short way there,
    a finger touched the conveyor). To the conveyor and back, the base stays within +-180 deg."""
    motion.robot.controller.q[0] = base_rad
    over_pallet = motion.robot.tcp_pose()
    place_flange = motion.config.T_base_place @ invert_transform(motion.T_flange_tcp)
    motion.robot.controller.q = place = motion.joints_for(place_flange)
    assert abs(place[0]) <= np.pi
    there = motion.joints_for(over_pallet)
    np.testing.assert_allclose(motion.robot.forward_kinematics(there.tolist()), over_pallet, atol=1e-6)
    assert there[0] == pytest.approx(base_rad, abs=1e-6)
