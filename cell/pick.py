"""The pick cycle: find the wickets from the first capture distance, measure each pin from the second
(re-centering, thesis sec. 5.3), take both pins at once and hang the wicket on the conveyor.

The devices are the real drivers (a `Robot`, a `Camera`, the `PinGripper`, the `RingLight`); poses
are planned in the pallet frame and sent in the base frame. Every capture is taken only once the
arm is at rest, with the pose read at that moment.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import structlog

from cell.config import CellConfig
from drivers.camera import Camera, CameraSettings, RingLight
from drivers.gripper import GripperSettings, PinGripper
from drivers.robot import Robot
from vision.errors import CommandRefused
from vision.geometry import Array, apply_transform, invert_transform, look_at, rot_z
from vision.grip import CommonGrip, common_grip
from vision.pins import measure_pins
from vision.recipes import Recipe
from vision.wickets import find_wickets

log = structlog.get_logger("cell.pick")
APPROACH_MM = 120.0  # above the gripping point before and after the grip
SAME_WICKET_MM = 40.0  # markers closer than this in the pallet frame are one wicket seen twice


@dataclass(frozen=True)
class Found:
    """A wicket found from the first capture distance, in the pallet frame."""

    recipe: Recipe
    marker_mm: Array
    pin_tops_mm: tuple[Array, Array]  # at +a, at -a


@dataclass
class PickResult:
    recipe: str
    outcome: str  # delivered | skipped: <reason> | failed: <reason>
    captures: int
    grip_mm: list[float] | None = None


def configure_camera(camera: Camera, config: CellConfig) -> None:
    """The capture settings of cell.yaml, over the whole sensor the camera model describes."""
    c = config.file.capture
    width, height = config.camera.image_size
    camera.configure(CameraSettings(exposure_us=c.exposure_us, gain=c.gain, region=(0, 0, width, height)))


class Zones(Protocol):
    """The interlocks with the line: told before the tool enters a zone and after it has left it."""

    def enter_pallet(self) -> None: ...

    def leave_pallet(self) -> None: ...

    def enter_conveyor(self) -> None: ...  # waits until the conveyor may take a wicket

    def leave_conveyor(self) -> None: ...  # after the release: the wicket is on the conveyor


class NoLine:
    """No line around the cell (a bench, a test of the motion alone): every zone is free."""

    def enter_pallet(self) -> None: ...

    def leave_pallet(self) -> None: ...

    def enter_conveyor(self) -> None: ...

    def leave_conveyor(self) -> None: ...


class PickCycle:
    def __init__(self, config: CellConfig, robot: Robot, camera: Camera, zones: Zones | None = None) -> None:
        self.config = config
        self.robot = robot
        self.camera = camera
        self.zones = zones or NoLine()
        self._in_pallet = False
        f = config.file
        self.light = RingLight(robot, f.capture.light_output)
        self.gripper = PinGripper(robot, GripperSettings(close_output=f.gripper.close_output,
                                                         close_timeout_s=f.gripper.close_timeout_s,
                                                         open_timeout_s=f.gripper.open_timeout_s))
        self.T_flange_tcp = np.asarray(f.gripper.T_flange_tcp, dtype=float)
        self.T_pallet_base = invert_transform(config.T_base_pallet)
        self.captures = 0
        self.vision_s = 0.0  # computation time of the vision, for the cycle-time account

    # ------------------------------------------------------------------ motion and capture
    def _move_flange(self, T_base_flange: Array) -> None:
        joints = self.robot.inverse_kinematics(T_base_flange)
        if joints is None:
            raise _Unreachable("the pose is out of the arm's reach")
        speeds = self.config.file.speeds
        self.robot.move_joints(joints, speeds.joint_rad_s, speeds.joint_rad_s2)

    def _move_tool(self, T_pallet_tcp: Array) -> None:
        self._move_flange(self.config.T_base_pallet @ T_pallet_tcp @ invert_transform(self.T_flange_tcp))

    def _straight(self, T_pallet_tcp: Array) -> None:
        """A straight line of the tool (into and out of the pallet, onto and off the holders)."""
        speeds = self.config.file.speeds
        try:
            self.robot.move_linear(self.config.T_base_pallet @ T_pallet_tcp @ invert_transform(self.T_flange_tcp),
                                   speeds.linear_mm_s, speeds.linear_mm_s2)
        except CommandRefused as refusal:
            raise _Unreachable(f"a straight move was refused: {refusal}") from refusal

    def _transit(self, T_pallet_tcp: Array) -> None:
        """Cross between zones at transit height: by way of a pose halfway round the base, at the larger
        of the two radii, so that the joint moves do not sweep the tool low through what lies between."""
        start = self.robot.tcp_pose() @ self.T_flange_tcp  # the robot's TCP is its flange: the gripping point
        goal = self.config.T_base_pallet @ T_pallet_tcp
        a0, a1 = (np.arctan2(t[1, 3], t[0, 3]) for t in (start, goal))
        turn = (a1 - a0 + np.pi) % (2 * np.pi) - np.pi
        radius = max(np.hypot(start[0, 3], start[1, 3]), np.hypot(goal[0, 3], goal[1, 3]))
        middle = a0 + turn / 2
        via = goal.copy()
        via[:3, 3] = [radius * np.cos(middle), radius * np.sin(middle), max(start[2, 3], goal[2, 3])]
        via[:3, :3] = rot_z(turn / 2) @ start[:3, :3]
        self._move_tool(self.T_pallet_base @ via)
        self._move_tool(T_pallet_tcp)

    def _at_transit(self, T_pallet_tcp: Array) -> Array:
        """The same tool pose lifted to the height at which it may cross the walls."""
        lifted = T_pallet_tcp.copy()
        lifted[2, 3] = max(lifted[2, 3], self.config.file.pallet.transit_z_mm)
        return lifted

    def capture_from(self, T_pallet_camera: Array) -> tuple[np.ndarray, Array]:
        """Move the camera there, wait for rest, capture lit; the image and the pose it was taken from."""
        self._move_flange(self.config.T_base_pallet @ T_pallet_camera @ invert_transform(self.config.T_tool_camera))
        steady = self.robot.wait_steady(self.config.file.tolerances.steady_timeout_s)
        frame = self.light.capture(self.camera, self.config.file.capture.timeout_s)
        self.captures += 1
        return frame.image, self.T_pallet_base @ steady.T_base_tool @ self.config.T_tool_camera

    def _into_pallet(self) -> None:
        if not self._in_pallet:
            self.zones.enter_pallet()
            self._in_pallet = True

    def _out_of_pallet(self) -> None:
        if self._in_pallet:
            self.zones.leave_pallet()
            self._in_pallet = False

    # ------------------------------------------------------------------ the cycle's steps
    def overview(self, height_mm: float) -> list[Found]:
        """Four shots, one over each quarter of the pallet, from `height_mm` above its floor."""
        x, y = self.config.file.pallet.inner_mm
        found: list[Found] = []
        self._into_pallet()
        for cx, cy in ((x / 4, y / 4), (3 * x / 4, y / 4), (x / 4, 3 * y / 4), (3 * x / 4, 3 * y / 4)):
            image, T_pallet_camera = self.capture_from(look_at([cx, cy, height_mm], [cx, cy, 0.0]))
            started = time.perf_counter()
            search = find_wickets(image, self.config.camera, self.config.recipes)
            self.vision_s += time.perf_counter() - started
            for wicket in search.wickets:
                marker = apply_transform(T_pallet_camera, wicket.marker.center_mm)
                if any(np.linalg.norm(marker - f.marker_mm) < SAME_WICKET_MM for f in found):
                    continue
                tops = tuple(apply_transform(T_pallet_camera, p.top_center_mm) for p in wicket.pins)
                found.append(Found(wicket.recipe, marker, tops))  # type: ignore[arg-type]
        self._out_of_pallet()  # the shots are taken above the transit height
        log.info("overview_done", wickets=len(found), captures=self.captures)
        return sorted(found, key=lambda f: -f.marker_mm[2])  # topmost first

    def measure_pin(self, estimate: Array, recipe: Recipe) -> tuple[Array, Array] | None:
        """Re-center over the pin until its top is within tolerance of the image centre: its grip point and axis."""
        distance = self.config.file.capture.second_distance_mm
        target = np.asarray(estimate, dtype=float)
        for _ in range(self.config.file.iterations.recenter_max):
            image, T_pallet_camera = self.capture_from(look_at(target + [0.0, 0.0, distance], target))
            started = time.perf_counter()
            pins = measure_pins(image, self.config.camera, recipe.pin)
            self.vision_s += time.perf_counter() - started
            if not pins:
                return None
            pin = pins[0]  # nearest the image centre
            target = apply_transform(T_pallet_camera, pin.top_center_mm)
            grip = apply_transform(T_pallet_camera, pin.grip_point_mm)
            axis = T_pallet_camera[:3, :3] @ pin.axis
            if np.linalg.norm(pin.top_center_mm[:2]) < self.config.file.tolerances.recenter_mm:
                break
        return grip, axis

    def pick(self, found: Found) -> PickResult:
        """Measure both pins, take them at once and hang the wicket on the conveyor."""
        start = self.captures
        self._into_pallet()
        try:
            return self._pick(found, start)
        finally:
            self._out_of_pallet()  # every way out of _pick ends at transit height, or raised

    def _pick(self, found: Found, start: int) -> PickResult:
        measured = [self.measure_pin(top, found.recipe) for top in found.pin_tops_mm]
        if any(m is None for m in measured):
            return PickResult(found.recipe.name, "skipped: a pin was not found at the second distance", self.captures - start)
        (grip_a, axis_a), (grip_b, axis_b) = measured  # type: ignore[misc]
        grip = common_grip(grip_a, axis_a, grip_b, axis_b)
        reason = self._cannot_take(grip, found.recipe)
        if reason:
            return PickResult(found.recipe.name, f"skipped: {reason}", self.captures - start, grip.point_mm.tolist())
        cleared = self._clear_grip(grip)
        if cleared is None:
            return PickResult(found.recipe.name, "skipped: the tool would touch a pallet wall", self.captures - start,
                              grip.point_mm.tolist())
        T_pallet_tcp, turn = cleared
        above = T_pallet_tcp.copy()
        above[:3, 3] -= APPROACH_MM * grip.rotation[:, 2]  # back along the approach
        try:
            self._move_tool(self._at_transit(above))  # over the wicket, clear of the walls
            self._straight(above)
            self._straight(T_pallet_tcp)
            self.gripper.close()
            self._straight(above)
            self._straight(self._at_transit(above))
            place = self.T_pallet_base @ self.config.T_base_place @ turn  # turned grips hang turned: long side out
            over_place = place.copy()
            over_place[2, 3] += APPROACH_MM
            self._out_of_pallet()
            self.zones.enter_conveyor()
            self._transit(self._at_transit(over_place))
            self._straight(over_place)
            self._straight(place)
            self.gripper.open()
            self._straight(over_place)
            self._straight(self._at_transit(over_place))
            self.zones.leave_conveyor()
        except _Unreachable as error:
            return PickResult(found.recipe.name, f"skipped: {error}", self.captures - start, grip.point_mm.tolist())
        return PickResult(found.recipe.name, "delivered", self.captures - start, grip.point_mm.tolist())

    def _clear_grip(self, grip: CommonGrip) -> tuple[Array, Array] | None:
        """The grip pose, or the same turned half round its approach (the fingers are alike), that keeps
        the flange and the camera off the walls at the grip and on the way in, with the turn (4 x 4)
        the place pose must take too; None if neither does."""
        for turn in (np.eye(4), np.diag([-1.0, -1.0, 1.0, 1.0])):
            pose = np.eye(4)
            pose[:3, :3], pose[:3, 3] = grip.rotation @ turn[:3, :3], grip.point_mm
            above = pose.copy()
            above[:3, 3] -= APPROACH_MM * pose[:3, 2]
            if all(self._off_walls(p) for p in (pose, above)):
                return pose, turn
        return None

    def _off_walls(self, T_pallet_tcp: Array) -> bool:
        """The tool's flange, camera and gripping point inside the walls or above them."""
        pallet = self.config.file.pallet
        flange = T_pallet_tcp @ invert_transform(self.T_flange_tcp)
        points = [T_pallet_tcp[:3, 3], flange[:3, 3], apply_transform(flange, self.config.T_tool_camera[:3, 3])]
        x, y = pallet.inner_mm
        margin = 20.0
        return all(p[2] > pallet.wall_height_mm + margin or (margin < p[0] < x - margin and margin < p[1] < y - margin)
                   for p in points)

    def _cannot_take(self, grip: CommonGrip, recipe: Recipe) -> str:
        """Why no single gripper pose takes these two pins ('' if one does)."""
        g = self.config.file.gripper
        spacing = recipe.finger_spacing_mm or recipe.pin_spacing_mm
        if abs(grip.spacing_mm - spacing) / 2 > g.capture_tolerance_mm:
            return f"pins {grip.spacing_mm:.1f} mm apart, the fingers {spacing:.1f} mm"
        if max(grip.axis_misalignment_deg) > g.axis_tolerance_deg:
            return f"pin axes {max(grip.axis_misalignment_deg):.1f} deg off the approach, the fingers take {g.axis_tolerance_deg:g}"
        return ""


class _Unreachable(Exception):
    """A planned pose the arm cannot reach: the wicket is skipped, not forced."""
