"""Moving the tool in the cell without touching it: joint solutions in one working configuration,
joint moves inside the walls checked off them, straight lines, transits between zones at transit
height. Poses are planned in the pallet frame and sent in the base frame; the robot's TCP is its
flange, the tool (the gripping point) is cell.yaml's `gripper.T_flange_tcp` from it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import structlog

from cell.config import CellConfig
from drivers.errors import CommandRefused, MotionInterrupted
from drivers.robot import Robot
from drivers.ur_kinematics import (
    MODELS,
    forward,
    half_turn_wrapped,
    inverse,
    leading_speed,
    nearest,
    singularity,
)
from vision.geometry import (
    Array,
    apply_transform,
    axis_angle_matrix,
    invert_transform,
    make_transform,
    rot_z,
    rotation_vector,
    scaled,
)

log = structlog.get_logger("cell.motion")
WORKING_CONFIGURATION_RAD = (-np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2)  # shoulder, elbow, wrist 1, wrist 2
PATH_CHECKS = 10  # points along a joint move inside the walls whose tool pose is checked off the walls, at least
PATH_STEP_MM = 15.0  # and as many more as keep the tool's far end within half a wall's thickness between two
PATH_LEVER_MM = 300.0  # the reach of the tool's far end about the wrist, beyond half the finger spacing
TRANSIT_SLACK_MM = 1.0  # a tool this little below transit height stands there (the arm's stopping accuracy)
# Two straight lines in line are one move where the pose between them is passed this close: the arm's own
# path accuracy over a line (a UR's repeatability is 0.05 mm, its path some tenths of a millimetre).
LINE_MERGE_MM = 0.5
TRANSIT_RAISES = 2  # times a direct transit's goal is raised to keep its joint move at transit height
WALL_MARGIN_MM = 10.0  # each part of the tool keeps this far from a wall beyond its own half width
# The most any joint may turn between two checked points of a straight line (at most PATH_STEP_MM apart):
# following a line, the joints turn a few hundredths of a radian per step; a wrist flipping through
# its singularity turns by up to half a turn, and the controller refuses such a line and stops the program.
LINE_JOINT_STEP_RAD = 0.3
# A UR refuses a straight line that passes within some hundredths of a radian of a singularity (the wrist's,
# the stretched elbow's, the wrist over the base) and stops its program: the cell keeps its lines farther off.
SINGULAR_MARGIN = 0.05
# The farthest a joint move's goal may put the shoulder, elbow, wrist 1 and wrist 2 below and above their
# angles in the working configuration. Beyond 1.6 rad the shoulder, the elbow or wrist 2 has gone over to
# another branch (the shoulder or the elbow flipped, wrist 2 through its singularity at 0), or wrist 1
# turns the tool up, and a move there sweeps the arm wide. Near the base, where the arm folds, a tool
# tilted back toward the base (a push's lifted finger) needs wrist 1 up to some 2.4 rad below its angle:
# the same branch, the tool still pointing down.
WORKING_SPREAD_RAD = (np.array([1.6, 1.6, 2.6, 1.6]), np.array([1.6, 1.6, 1.6, 1.6]))
JOINT_NAMES = ("shoulder", "elbow", "wrist 1", "wrist 2")
# The base stays within +-180 deg: the cell is laid out so that no swing between the pallet and the
# conveyor crosses 180 deg, and the short way round may (from a third of the twin's pallet it passes
# over the conveyor's far end, where a finger touched it). The last wrist turns the nearest way, but keeps
# within this of its angle at the conveyor's place pose: every pose has a wrist angle within half a turn
# of it, so the way to the conveyor and back is the short one (or an eighth of a turn longer near the
# window's edge, where the close-ups of one wicket may stray across it), and it never winds toward its
# +-360 deg limit, where it would have to unwind by most of a turn (seen on the twin: 4.8 rad, 1.5 s of a
# cycle).
WRIST_WINDOW_RAD = 1.25 * np.pi


def facing_base(T_base_flange: Array) -> float:
    """The base joint's angle (within +-180 deg) that faces the flange in the working configuration: a UR's
    arm there reaches out opposite the base joint's zero (14 deg off at the UR10e's shoulder offset: near
    enough)."""
    return float(half_turn_wrapped(np.arctan2(T_base_flange[1, 3], T_base_flange[0, 3]) - np.pi))


class Unreachable(Exception):
    """A planned pose the arm cannot reach: the wicket is skipped, not forced."""


class Motion:
    def __init__(self, config: CellConfig, robot: Robot) -> None:
        self.config = config
        self.robot = robot
        self.T_flange_tcp = np.asarray(config.file.gripper.T_flange_tcp, dtype=float)
        self.T_pallet_base = invert_transform(config.T_base_pallet)
        self.arm = MODELS[config.file.devices.robot.model]
        # Where the fingers may stand, from narrowest to widest: one spacing at rest, the span of a move
        # while the pitch axis makes it; before the cell knows the type, any type's.
        spacings = [r.type_spacing_mm for r in config.recipes.recipes] or [0.0]
        self.finger_span_mm = (min(spacings), max(spacings))
        T_base_place_flange = config.T_base_place @ invert_transform(self.T_flange_tcp)
        place = self.solve(T_base_place_flange, [facing_base(T_base_place_flange), *WORKING_CONFIGURATION_RAD, 0.0])
        # the last wrist's angle at the conveyor, the centre of its window (WRIST_WINDOW_RAD)
        self.place_wrist_rad = 0.0 if place is None else float(half_turn_wrapped(place[5]))
        self._halted: str | None = None  # why the motion was stopped from outside the cycle, until resumed

    def halt(self, why: str) -> None:
        """Stop the arm now and refuse every further move until `resume` (an interlock broken under the
        tool): callable from any thread. The move under way ends short; the cycle's next move, had it
        been about to start, is refused."""
        self._halted = why
        self.robot.stop()

    def resume(self) -> None:
        self._halted = None

    def _may_move(self) -> None:
        if self._halted is not None:
            raise MotionInterrupted(self.robot.device, f"halted: {self._halted}")

    def tool_pose(self) -> Array:
        """Where the tool is now, pallet frame."""
        return self.T_pallet_base @ self.robot.tcp_pose() @ self.T_flange_tcp

    def at_transit(self, T_pallet_tcp: Array) -> Array:
        """The same tool pose lifted to the height at which it may cross the walls."""
        lifted = T_pallet_tcp.copy()
        lifted[2, 3] = max(lifted[2, 3], self.config.file.pallet.transit_z_mm)
        return lifted

    def above_walls(self) -> bool:
        """Whether the tool stands at transit height, above the line's pallet zone."""
        return bool(self.tool_pose()[2, 3] >= self.config.file.pallet.transit_z_mm - TRANSIT_SLACK_MM)

    def go_to(self, T_base_flange: Array) -> None:
        """The flange there: across at transit height from outside the walls, checked inside them."""
        (self.transit if self._away() else self.within_pallet)(T_base_flange)

    def move_flange(self, T_base_flange: Array) -> None:
        self.move_joints(self.commanded(T_base_flange, self.joints_for(T_base_flange)))

    def solve(self, T_base_flange: Array, near: list[float]) -> Array | None:
        """The joints nearest `near` that put the flange at this pose, by UR's published kinematics of the
        arm, or None: a plan tries hundreds of poses, and each of the controller's answers is a round trip
        of milliseconds; its calibrated arm differs by about a millimetre, well within the walls' margin."""
        return nearest(inverse(self.arm, scaled(T_base_flange, 0.001)), np.asarray(near, dtype=float))

    def flange_at(self, joints: Array) -> Array:
        """The flange's pose (base frame, mm) at these joints, by the published kinematics (as `solve`)."""
        return scaled(forward(self.arm, joints), 1000.0)

    def commanded(self, T_base_flange: Array, planned: Array) -> Array:
        """The joints a joint move is sent to: the controller's own solution near the planned one, so that its
        calibrated arm ends at the pose itself (the same branch: the plan's checks hold)."""
        joints = self.robot.inverse_kinematics(T_base_flange, planned.tolist())
        if joints is None:
            raise Unreachable("the pose is out of the arm's reach")
        return joints

    def move_joints(self, joints: Array) -> None:
        """A joint move at the configured speed of its leading joint, or slower where another joint would
        exceed its rated speed (the controller's speed is the leading joint's)."""
        speeds = self.config.file.speeds
        speed = leading_speed(self.arm, self.robot.joints(), joints, speeds.joint_rad_s)
        self._may_move()
        self.robot.move_joints(joints, speed, speeds.joint_rad_s2)
        self._may_move()  # halted as the move began: it ran on, but the cycle goes no further

    def move_tool(self, T_pallet_tcp: Array) -> None:
        self.move_flange(self.config.T_base_pallet @ T_pallet_tcp @ invert_transform(self.T_flange_tcp))

    def joints_for(self, T_base_flange: Array) -> Array:
        """The joints of a joint move, always in the cell's working configuration (elbow up, wrist down), so
        that no move flips the arm through its other branches (a flip sweeps the links wide, through the
        conveyor or a wall). The solution is asked for near that configuration turned toward the goal,
        with the last wrist as it is, half a turn round (the branches differ there by half a turn) or a
        whole turn back (wound near its limit, the wrist finds no solution on its side); the one nearest
        the working configuration is taken, and none near it is Unreachable."""
        current = self.robot.joints()
        base = facing_base(T_base_flange)
        solutions = [
            q
            for q in (
                self.solve(T_base_flange, [base, *WORKING_CONFIGURATION_RAD, current[5] + turn])
                # half turns either way, and whole ones: near its +-360 deg limit the last wrist must come back
                for turn in (0.0, np.pi, -np.pi, 2 * np.pi, -2 * np.pi)
                if abs(current[5] + turn) <= 2 * np.pi
            )
            if q is not None
        ]
        if not solutions:
            raise Unreachable("the pose is out of the arm's reach")

        def spread(q: Array) -> Array:
            """Each of the four joints' distance from the working configuration, as a share of its limit."""
            off = q[1:5] - WORKING_CONFIGURATION_RAD
            below, above = WORKING_SPREAD_RAD
            return np.abs(off) / np.where(off < 0, below, above)

        def unwound(q: Array) -> bool:
            return abs(q[5] - self.place_wrist_rad) <= WRIST_WINDOW_RAD

        best = min(
            solutions,
            key=lambda q: (round(float(np.max(spread(q))), 1), not unwound(q), abs(q[5] - current[5])),
        )
        shares = spread(best)
        farthest = int(np.argmax(shares))
        if shares[farthest] > 1.0:
            off = abs(best[1 + farthest] - WORKING_CONFIGURATION_RAD[farthest])
            raise Unreachable(
                f"the pose needs the {JOINT_NAMES[farthest]} {off:.1f} rad from the working configuration "
                "(another branch)"
            )
        return best

    def reachable(self, T_pallet_tcp: Array) -> bool:
        """Whether a joint move can take the tool to this pose in the working configuration."""
        try:
            self.joints_for(self.config.T_base_pallet @ T_pallet_tcp @ invert_transform(self.T_flange_tcp))
        except Unreachable:
            return False
        return True

    def within_pallet(self, T_base_flange: Array) -> None:
        """A joint move between two poses inside the walls. A joint move is a straight line in joint
        space; down between the walls a wrist turning through it can swing the tool into a wall, so the
        line is checked (the arm's kinematics at points along it) and, when it is not clear,
        the tool goes up to transit height, across there, and straight down."""
        start, joints = self.robot.joints(), self.joints_for(T_base_flange)
        checks = self._joint_path_checks(start, joints)
        clear = all(
            self.off_walls(self.T_pallet_base @ self.flange_at(start + share * (joints - start)) @ self.T_flange_tcp)
            for share in np.linspace(0.0, 1.0, checks + 2)[1:-1]
        )
        if clear:
            self.move_joints(self.commanded(T_base_flange, joints))
            return
        log.info("by_way_of_transit_height")
        goal = self.T_pallet_base @ T_base_flange @ self.T_flange_tcp
        self.straight(self.at_transit(self.tool_pose()))
        self.move_tool(self.at_transit(goal))
        self.straight(goal)

    def straight(self, T_pallet_tcp: Array, speed_mm_s: float | None = None) -> None:
        """A straight line of the tool (into and out of the pallet, onto and off the holders), at the linear
        speed or slower."""
        speeds = self.config.file.speeds
        self._may_move()
        try:
            self.robot.move_linear(
                self.config.T_base_pallet @ T_pallet_tcp @ invert_transform(self.T_flange_tcp),
                min(speed_mm_s or speeds.linear_mm_s, speeds.linear_mm_s),
                speeds.linear_mm_s2,
            )
        except CommandRefused as refusal:
            raise Unreachable(f"a straight move was refused: {refusal}") from refusal

    def straight_through(self, T_pallet_tcps: Sequence[Array]) -> None:
        """Straight lines through these tool poses, one after the other; where one runs on in line with the
        last (its pose passed within LINE_MERGE_MM of the longer line, the tool not turning), the two are one
        move: a stop between them costs the arm's braking and starting again (some 0.25 s)."""
        start = self.tool_pose()
        poses = list(T_pallet_tcps)
        for i, pose in enumerate(poses):
            following = poses[i + 1] if i + 1 < len(poses) else None
            if following is not None and _in_line(start, pose, following):
                continue
            self.straight(pose)
            start = pose

    def transit(self, T_base_flange: Array) -> None:
        """Cross between zones at transit height: the goal lifted to transit height, then straight down to
        the goal, so that no joint move sweeps the tool low through what lies between. The joint move goes
        there directly where the gripping point keeps at transit height all the way; else by way of a pose
        halfway round the base, at the larger of the two radii (a stop there costs some 0.4 s)."""
        start = self.robot.tcp_pose()  # the robot's TCP is its flange
        transit_z = (self.config.T_base_pallet @ [0.0, 0.0, self.config.file.pallet.transit_z_mm, 1.0])[2]
        lifted = T_base_flange.copy()
        # the gripping point at transit height
        lifted[2, 3] += max(0.0, transit_z - (T_base_flange @ self.T_flange_tcp)[2, 3])
        start_joints = self.robot.joints()
        direct = self._direct_transit(start_joints, lifted, transit_z)
        if direct is not None:
            self.move_joints(self.commanded(*direct))
        else:
            lifted_joints = self.joints_for(lifted)
            # halfway round the way the base joint will turn (within +-180 deg, the long way where the short
            # one crosses 180 deg): a via the other way round sends the base a whole turn back after it
            swing = float(lifted_joints[0] - start_joints[0])
            a0, a1 = (np.arctan2(t[1, 3], t[0, 3]) for t in (start, T_base_flange))
            turn = swing + half_turn_wrapped(a1 - a0 - swing)
            radius = max(np.hypot(start[0, 3], start[1, 3]), np.hypot(T_base_flange[0, 3], T_base_flange[1, 3]))
            middle = a0 + turn / 2
            via = lifted.copy()
            via[:3, 3] = [radius * np.cos(middle), radius * np.sin(middle), max(start[2, 3], lifted[2, 3])]
            via[:3, :3] = rot_z(turn / 2) @ start[:3, :3]
            for pose in (via, lifted):
                self.move_flange(pose)
        # straight down at last: a joint move there may swing the tool's far end (a wide finger pair) into a wall
        self.straight(self.T_pallet_base @ T_base_flange @ self.T_flange_tcp)

    def _joint_path_checks(self, start: Array, goal: Array) -> int:
        """How many points of a joint move between these joints to check: PATH_CHECKS at least, and as many as
        keep the tool's far end (the outer finger, or the housing out on the arm) within PATH_STEP_MM of the
        last."""
        lever_mm = self.finger_span_mm[1] / 2 + PATH_LEVER_MM
        return max(PATH_CHECKS, int(np.ceil(float(np.max(np.abs(goal - start))) * lever_mm / PATH_STEP_MM)))

    def _direct_transit(self, start: Array, lifted: Array, transit_z: float) -> tuple[Array, Array] | None:
        """The goal and joints of a direct joint move to the lifted goal that keeps the gripping point at
        transit height (base frame z) all the way, or None. A joint move between two poses at that height
        sags between them (some millimetres over a half turn of the base), so the goal is raised by twice
        the sag and checked again, up to TRANSIT_RAISES times: the straight line down takes the rest."""
        goal = lifted.copy()
        for _ in range(TRANSIT_RAISES + 1):
            joints = self.joints_for(goal)
            sag = self._transit_sag(start, joints, transit_z)
            if sag is None:
                return None
            if sag <= TRANSIT_SLACK_MM:
                return goal, joints
            goal[2, 3] += 2 * sag
        return None

    def _transit_sag(self, start: Array, goal: Array, transit_z: float) -> float | None:
        """How far the gripping point sinks below transit height (base frame z) along the joint move between
        these joints, or None if the tool passes nearer the base than the nearer end (where the arm folds
        toward itself)."""
        checks = self._joint_path_checks(start, goal)
        flanges = [self.flange_at(start + share * (goal - start)) for share in np.linspace(0.0, 1.0, checks + 2)]
        radii = [float(np.hypot(T[0, 3], T[1, 3])) for T in flanges]
        if min(radii) < min(radii[0], radii[-1]) - TRANSIT_SLACK_MM:
            return None
        return max(0.0, transit_z - min(float((T @ self.T_flange_tcp)[2, 3]) for T in flanges))

    def back_out(self) -> None:
        """Lift the tool straight up to transit height if it is below it (after a restart, a stop or a
        hold the arm may stand anywhere: down at the pins, on the holders), so the next joint move
        sweeps nothing."""
        if self.above_walls():
            return
        T_pallet_tcp = self.tool_pose()
        log.info("backing_out", z_mm=round(float(T_pallet_tcp[2, 3]), 1))
        try:
            self.straight(self.at_transit(T_pallet_tcp))
        except Unreachable as error:
            raise CommandRefused("robot", f"backing out to transit height: {error}") from error

    def payload(self, wicket_kg: float) -> None:
        """The payload the arm carries: the gripper, and a wicket held at the gripping point."""
        g = self.config.file.gripper
        total = g.mass_kg + wicket_kg
        self.robot.set_payload(total, (g.mass_kg * np.asarray(g.cog_mm) + wicket_kg * self.T_flange_tcp[:3, 3]) / total)

    def line_clear(self, T_from: Array, T_to: Array) -> bool:
        """Whether a straight move between these tool poses (pallet frame) keeps the tool off the walls all the
        way, and the arm can follow it without a wrist flip. The controller moves its TCP, the flange, along
        the line and turns it about one axis as it goes: the gripping point, 180 mm out, swings off the
        line, and a wide finger pair can swing through a wall that neither end touches."""
        along = self._along(T_from, T_to)
        return all(self.off_walls(T) for T in along[:-1]) and self._followable(along, self.robot.joints())

    def path_followable(self, T_pallet_tcps: Sequence[Array]) -> bool:
        """Whether the arm, brought by a joint move to the first of these tool poses, can follow straight lines
        through the rest (a push's way down and along) off its singularities and without a flip."""
        try:
            joints = self.joints_for(self.config.T_base_pallet @ T_pallet_tcps[0] @ invert_transform(self.T_flange_tcp))
        except Unreachable:
            return False
        legs = zip(T_pallet_tcps, T_pallet_tcps[1:], strict=False)
        return self._followable([T for a, b in legs for T in self._along(a, b)], joints)

    def _along(self, T_from: Array, T_to: Array) -> list[Array]:
        """The tool's poses where the controller's straight move from the one to the other puts them, the
        tool's far end at most PATH_STEP_MM apart: after the start, up to the end."""
        tool = invert_transform(self.T_flange_tcp)
        F_from, F_to = T_from @ tool, T_to @ tool
        turn = rotation_vector(F_from[:3, :3].T @ F_to[:3, :3])
        lever_mm = self.finger_span_mm[1] / 2 + PATH_LEVER_MM
        span = max(float(np.linalg.norm(turn)) * lever_mm, float(np.linalg.norm(F_to[:3, 3] - F_from[:3, 3])))
        checks = max(PATH_CHECKS, int(np.ceil(span / PATH_STEP_MM)))
        along = []
        for share in np.linspace(0.0, 1.0, checks + 2)[1:]:
            angle = float(np.linalg.norm(turn)) * share
            rotation = F_from[:3, :3] @ (axis_angle_matrix(turn, angle) if angle > 0 else np.eye(3))
            flange = make_transform(rotation, F_from[:3, 3] + share * (F_to[:3, 3] - F_from[:3, 3]))
            along.append(flange @ self.T_flange_tcp)
        return along

    def _followable(self, T_pallet_tcps: list[Array], joints: Array) -> bool:
        """Whether the joints follow these close tool poses from `joints` without a jump (a flip through a
        singularity), a pose near a singularity or out of reach, by the arm's published kinematics (`solve`)."""
        for T_pallet_tcp in T_pallet_tcps:
            T_base_flange = self.config.T_base_pallet @ T_pallet_tcp @ invert_transform(self.T_flange_tcp)
            following = self.solve(T_base_flange, joints.tolist())
            if following is None or float(np.max(np.abs(following - joints))) > LINE_JOINT_STEP_RAD:
                return False
            if singularity(self.arm, following, SINGULAR_MARGIN):
                return False
            joints = following
        return True

    def off_walls(self, T_pallet_tcp: Array, span_mm: tuple[float, float] | None = None) -> bool:
        """Every part of the tool (housing, camera, both fingers anywhere in their span) inside the walls or
        above them, by its own half width and the margin. Each part is checked at points at most the
        margin apart: a tilted finger can cross a wall's top edge between its root above the wall and
        its tip inside it, and a tilted pair's wider spacing is no cover for its narrower one (the outer
        finger rises over the wall that the inner one meets). `span_mm`: the fingers' span then, if not now's."""
        pallet, g = self.config.file.pallet, self.config.file.gripper
        flange = T_pallet_tcp @ invert_transform(self.T_flange_tcp)
        root = float(self.T_flange_tcp[2, 3]) - g.finger_root_mm  # the fingers' root above the TCP, tool z
        narrow, wide = (spacing / 2 for spacing in span_mm or self.finger_span_mm)
        camera = self.config.T_tool_camera[:3, 3]
        parts = [
            (_sampled(flange, [0.0, 0.0, 0.0], [0.0, 0.0, g.finger_root_mm]), g.housing_radius_mm),
            (apply_transform(flange, np.array([camera])), g.camera_radius_mm),
            *(
                (_sampled(T_pallet_tcp, [sign * narrow, 0.0, -root], [sign * wide, 0.0, 0.0]), g.finger_radius_mm)
                for sign in (1.0, -1.0)
            ),
        ]
        x, y = pallet.inner_mm
        for points, radius in parts:
            keep = radius + WALL_MARGIN_MM
            above = points[:, 2] > pallet.wall_height_mm + keep
            inside = (
                (keep < points[:, 0]) & (points[:, 0] < x - keep) & (keep < points[:, 1]) & (points[:, 1] < y - keep)
            )
            if not np.all(above | inside):
                return False
        return True

    def _away(self) -> bool:
        """Whether the flange is outside the pallet's walls (over the conveyor, or beside the cell)."""
        x, y, _ = apply_transform(self.T_pallet_base @ self.robot.tcp_pose(), np.zeros(3))
        inner_x, inner_y = self.config.file.pallet.inner_mm
        return not (0.0 <= x <= inner_x and 0.0 <= y <= inner_y)


def _in_line(start: Array, middle: Array, end: Array) -> bool:
    """Whether the middle tool pose lies on the straight line from start to end (within LINE_MERGE_MM, between
    them) with the same orientation as both."""
    a, b, m = start[:3, 3], end[:3, 3], middle[:3, 3]
    length = float(np.linalg.norm(b - a))
    if length == 0.0:
        return False
    along = float(np.dot(m - a, b - a)) / length
    off_line = float(np.linalg.norm(np.cross(m - a, b - a))) / length
    same_turn = all(np.allclose(T[:3, :3], middle[:3, :3], atol=1e-6) for T in (start, end))
    return 0.0 <= along <= length and off_line <= LINE_MERGE_MM and same_turn


def _sampled(T: Array, low: list[float], high: list[float]) -> Array:
    """Points of the box from `low` to `high` (a segment where they differ in one coordinate, a rectangle
    in two) in frame T, at most WALL_MARGIN_MM apart along each edge."""
    low_, high_ = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
    axes = [np.linspace(a, b, int(np.ceil(abs(b - a) / WALL_MARGIN_MM)) + 1) for a, b in zip(low_, high_, strict=True)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return apply_transform(T, grid)
