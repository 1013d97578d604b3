"""The pick cycle: find the wickets from the first capture distance, measure each pin from the second
(re-centering, thesis sec. 5.3), take both pins at once and hang the wicket on the conveyor.

The devices are the real drivers (a `Robot`, a `Camera`, the `PinGripper`, the `RingLight`); poses
are planned in the pallet frame and sent in the base frame. Every capture is taken only once the
arm is at rest, with the pose read at that moment. The policies of cell.yaml decide what a pin not
found, a marker naming no recipe, a grip not verified and a camera timeout lead to: a re-shoot or a
retry, a skipped wicket (its reason recorded), or an error that holds the cell.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum
from functools import partial
from typing import Protocol, TypeVar

import numpy as np
import structlog

from cell.config import CellConfig, GripNotVerifiedPolicy, MarkerUnreadablePolicy, PinNotFoundPolicy
from cell.journal import PickPhase
from drivers.camera import Camera, CameraSettings, RingLight
from drivers.errors import CommandRefused, DeviceTimeout, GripError
from drivers.gripper import GripperSettings, PinGripper
from drivers.robot import Robot
from vision.annotate import draw_pins, draw_search
from vision.errors import MarkerUnreadable, PinNotFound
from vision.geometry import Array, apply_transform, invert_transform, look_at, make_transform, rot_z
from vision.grip import CommonGrip, fit_grip
from vision.pins import measure_pins
from vision.recipes import Recipe
from vision.wickets import IncompleteWicket, find_wickets, search_regions

log = structlog.get_logger("cell.pick")
T = TypeVar("T")
APPROACH_MM = 120.0  # above the gripping point before and after the grip
SAME_WICKET_MM = 40.0  # markers closer than this in the pallet frame are one wicket seen twice
RESHOOT_BACK_OFF = 1.5  # a close-up that found no pin is shot again from this much farther: a wider view
WORKING_CONFIGURATION_RAD = (-np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2)  # shoulder, elbow, wrist 1, wrist 2
PATH_CHECKS = 10  # points along a joint move inside the walls whose tool pose is checked off the walls
CAMERA_RETRIES = 1  # a capture that timed out is taken once more before the cell holds


@dataclass(frozen=True)
class Shot:
    """One capture as the cycle judged it: for the journal, the folder of failed captures and reports."""

    name: str  # what it was taken for: overview-2, wicket-pinA-1, reference, ...
    T_pallet_camera: Array  # where it was taken from, read at the exposure
    result: str  # what the vision made of it
    failed: bool  # it did not give what it was taken for
    annotate: Callable[[], np.ndarray]  # the image with what the vision found drawn in (drawn when asked for)


Keep = Callable[[Shot], None]  # hears of every capture
PhaseHook = Callable[[PickPhase, "PickResult", "bool | None"], None]  # a pick's phase, its result, turned


class ShotKind(StrEnum):
    """What a capture is taken for: the first word of its name (the journal keeps the name)."""

    OVERVIEW = "overview"  # the shots over the pallet, and their re-shoots
    WICKET = "wicket"  # the close-ups of one wicket's pins
    REFERENCE = "reference"  # the calibration check's marker

    @classmethod
    def of(cls, name: str) -> ShotKind | None:
        word = name.split("-", 1)[0]
        return cls(word) if word in cls._value2member_map_ else None


@dataclass(frozen=True)
class Found:
    """A wicket found from the first capture distance, in the pallet frame."""

    recipe: Recipe
    marker_mm: Array
    pin_tops_mm: tuple[Array, Array]  # at +a, at -a


class OutcomeKind(StrEnum):
    DELIVERED = "delivered"  # hung on the conveyor
    SKIPPED = "skipped"  # left on the pallet, for a reason a person can read
    FAILED = "failed"  # the error that held or aborted the cell during this pick: tried again


@dataclass(frozen=True)
class Outcome:
    """How a pick ended; written as "delivered", "skipped: <reason>" or "failed: <error>" (the journal's)."""

    kind: OutcomeKind
    reason: str = ""

    def __str__(self) -> str:
        return f"{self.kind}: {self.reason}" if self.reason else str(self.kind)


DELIVERED = Outcome(OutcomeKind.DELIVERED)


def skipped(reason: object) -> Outcome:
    return Outcome(OutcomeKind.SKIPPED, str(reason))


def failed(reason: object) -> Outcome:
    return Outcome(OutcomeKind.FAILED, str(reason))


@dataclass
class PickResult:
    recipe: str
    outcome: Outcome | None  # None while the pick is under way
    captures: int
    grip_mm: list[float] | None = None
    marker_mm: list[float] | None = None  # where the wicket's marker was seen, pallet frame
    grip_attempts: int = 0
    started_s: float = field(default_factory=time.monotonic)  # monotonic clock, for the cycle-time account
    ended_s: float = 0.0
    vision_s: float = 0.0


@dataclass(frozen=True)
class Overview:
    """What one pass of shots over the pallet found: the wickets to pick, and those it could not complete."""

    found: list[Found]
    skipped: list[PickResult]
    surface_z_mm: float | None  # the topmost marker seen: the layer the next pass shoots from above


@dataclass
class Carried:
    """A wicket in the gripper that has yet to be hung on the conveyor (the line may make it wait)."""

    result: PickResult
    turn: Array
    released: bool = False  # let go on the conveyor's holders (a stop may come before the cell saw the fingers open)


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
    """The cycle over one pallet; it lives from Reset to Complete, so a wicket carried when the cell
    was suspended or held is still known when Execute resumes."""

    def __init__(
        self,
        config: CellConfig,
        robot: Robot,
        camera: Camera,
        zones: Zones | None = None,
        keep: Keep | None = None,
        phase: PhaseHook | None = None,
    ) -> None:
        """`phase` hears, before the cycle acts, that the tool goes down to the pins (`gripping`, with
        whether the grip is turned half round), that the grip is verified (`carrying`) and that the
        wicket is about to be released (`placing`)."""
        self.config = config
        self.robot = robot
        self.camera = camera
        self.zones = zones or NoLine()
        self.keep = keep
        self.phase = phase
        self._in_pallet = False
        f = config.file
        self.light = RingLight(robot, f.capture.light_output)
        self.gripper = PinGripper(
            robot,
            GripperSettings(
                close_output=f.gripper.close_output,
                close_timeout_s=f.gripper.close_timeout_s,
                open_timeout_s=f.gripper.open_timeout_s,
            ),
        )
        self.T_flange_tcp = np.asarray(f.gripper.T_flange_tcp, dtype=float)
        self.T_pallet_base = invert_transform(config.T_base_pallet)
        self.reference_key = (f.reference_marker.dictionary, f.reference_marker.id)
        self.captures = 0
        self.vision_s = 0.0  # computation time of the vision, for the cycle-time account
        self.carrying: Carried | None = None

    # ------------------------------------------------------------------ motion and capture
    def _move_flange(self, T_base_flange: Array) -> None:
        self._move_joints(self._joints_for(T_base_flange))

    def _move_joints(self, joints: Array) -> None:
        speeds = self.config.file.speeds
        self.robot.move_joints(joints, speeds.joint_rad_s, speeds.joint_rad_s2)

    def _joints_for(self, T_base_flange: Array) -> Array:
        """The joints of a joint move, always in the cell's working configuration (elbow up, wrist down), so that no
        move flips the arm through its other branches (a flip sweeps the links wide, through the
        conveyor or a wall). The solution is asked for near that configuration turned toward the goal,
        with the last wrist as it is or half a turn round (the branches differ there by half a turn);
        the one nearest the working configuration is taken."""
        current = self.robot.joints()
        # A UR's arm in this configuration reaches out opposite the base joint's zero (14 deg off at the
        # UR10e's shoulder offset: near enough). The base stays within +-180 deg, so it swings back the
        # way it came and never winds up: the cell is laid out so that no swing crosses 180 deg.
        base = (np.arctan2(T_base_flange[1, 3], T_base_flange[0, 3]) + 2 * np.pi) % (2 * np.pi) - np.pi
        solutions = [
            q
            for q in (
                self.robot.inverse_kinematics(T_base_flange, [base, *WORKING_CONFIGURATION_RAD, current[5] + turn])
                for turn in (0.0, np.pi, -np.pi)
            )
            if q is not None
        ]
        if not solutions:
            raise _Unreachable("the pose is out of the arm's reach")
        return min(
            solutions,
            key=lambda q: (round(float(np.max(np.abs(q[1:5] - WORKING_CONFIGURATION_RAD))), 1), abs(q[5] - current[5])),
        )

    def _within_pallet(self, T_base_flange: Array) -> None:
        """A joint move between two poses inside the walls. A joint move is a straight line in joint
        space; down between the walls a wrist turning through it can swing the tool into a wall, so the
        line is checked (the controller's kinematics at points along it) and, when it is not clear,
        the tool goes up to transit height, across there, and straight down."""
        start, joints = self.robot.joints(), self._joints_for(T_base_flange)
        clear = all(
            self._off_walls(
                self.T_pallet_base @ self.robot.forward_kinematics(start + share * (joints - start)) @ self.T_flange_tcp
            )
            for share in np.linspace(0.0, 1.0, PATH_CHECKS + 2)[1:-1]
        )
        if clear:
            self._move_joints(joints)
            return
        log.info("by_way_of_transit_height")
        goal = self.T_pallet_base @ T_base_flange @ self.T_flange_tcp
        self._straight(self._at_transit(self.T_pallet_base @ self.robot.tcp_pose() @ self.T_flange_tcp))
        self._move_tool(self._at_transit(goal))
        self._straight(goal)

    def _move_tool(self, T_pallet_tcp: Array) -> None:
        self._move_flange(self.config.T_base_pallet @ T_pallet_tcp @ invert_transform(self.T_flange_tcp))

    def _straight(self, T_pallet_tcp: Array) -> None:
        """A straight line of the tool (into and out of the pallet, onto and off the holders)."""
        speeds = self.config.file.speeds
        try:
            self.robot.move_linear(
                self.config.T_base_pallet @ T_pallet_tcp @ invert_transform(self.T_flange_tcp),
                speeds.linear_mm_s,
                speeds.linear_mm_s2,
            )
        except CommandRefused as refusal:
            raise _Unreachable(f"a straight move was refused: {refusal}") from refusal

    def _transit(self, T_base_flange: Array) -> None:
        """Cross between zones at transit height: by way of a pose halfway round the base, at the larger
        of the two radii, then the goal lifted to transit height, then the goal, so that the joint moves
        do not sweep the tool low through what lies between."""
        start = self.robot.tcp_pose()  # the robot's TCP is its flange
        transit_z = (self.config.T_base_pallet @ [0.0, 0.0, self.config.file.pallet.transit_z_mm, 1.0])[2]
        a0, a1 = (np.arctan2(t[1, 3], t[0, 3]) for t in (start, T_base_flange))
        turn = (a1 - a0 + np.pi) % (2 * np.pi) - np.pi
        radius = max(np.hypot(start[0, 3], start[1, 3]), np.hypot(T_base_flange[0, 3], T_base_flange[1, 3]))
        middle = a0 + turn / 2
        lifted = T_base_flange.copy()
        lifted[2, 3] += max(
            0.0, transit_z - (T_base_flange @ self.T_flange_tcp)[2, 3]
        )  # the gripping point at transit height
        via = lifted.copy()
        via[:3, 3] = [radius * np.cos(middle), radius * np.sin(middle), max(start[2, 3], lifted[2, 3])]
        via[:3, :3] = rot_z(turn / 2) @ start[:3, :3]
        for pose in (via, lifted, T_base_flange):
            self._move_flange(pose)

    def _away(self) -> bool:
        """Whether the flange is outside the pallet's walls (over the conveyor, or beside the cell)."""
        x, y, _ = apply_transform(self.T_pallet_base @ self.robot.tcp_pose(), np.zeros(3))
        inner_x, inner_y = self.config.file.pallet.inner_mm
        return not (0.0 <= x <= inner_x and 0.0 <= y <= inner_y)

    def _at_transit(self, T_pallet_tcp: Array) -> Array:
        """The same tool pose lifted to the height at which it may cross the walls."""
        lifted = T_pallet_tcp.copy()
        lifted[2, 3] = max(lifted[2, 3], self.config.file.pallet.transit_z_mm)
        return lifted

    def capture_from(self, T_pallet_camera: Array) -> tuple[np.ndarray, Array]:
        """Move the camera there, wait for rest, capture lit; the image and the pose it was taken from."""
        image, T_base_flange = self.capture_at(self.flange_for(T_pallet_camera))
        return image, self.T_pallet_base @ T_base_flange @ self.config.T_tool_camera

    def flange_for(self, T_pallet_camera: Array) -> Array:
        """The flange pose (base frame) that puts the camera there, by cell.yaml's hand-eye transform."""
        return self.config.T_base_pallet @ T_pallet_camera @ invert_transform(self.config.T_tool_camera)

    def capture_at(self, T_base_flange: Array) -> tuple[np.ndarray, Array]:
        """Move the flange there, wait for rest, capture lit; the image and the flange pose read at rest.

        A capture that times out is taken again; a second timeout is the cell's to hold on."""
        (self._transit if self._away() else self._within_pallet)(T_base_flange)
        steady = self.robot.wait_steady(self.config.file.tolerances.steady_timeout_s)
        for attempt in range(CAMERA_RETRIES + 1):
            try:
                frame = self.light.capture(self.camera, self.config.file.capture.timeout_s)
                break
            except DeviceTimeout as error:
                if attempt == CAMERA_RETRIES:
                    raise
                log.warning("capture_retried", error=str(error))
        self.captures += 1
        return frame.image, steady.T_base_tool

    def shoot(self, T_pallet_camera: Array) -> tuple[np.ndarray, Array]:
        """A capture the cell cannot do without (an overview shot, the reference marker): a pose out
        of reach is the cell's configuration at fault, refused, not a wicket to skip."""
        try:
            return self.capture_from(T_pallet_camera)
        except _Unreachable as error:
            raise CommandRefused(
                "robot", f"camera pose {np.round(T_pallet_camera[:3, 3]).tolist()} mm: {error}"
            ) from error

    def shoot_at(self, T_base_flange: Array) -> tuple[np.ndarray, Array]:
        """`shoot` by the flange pose (base frame): the calibrations, which do not trust the hand-eye transform."""
        try:
            return self.capture_at(T_base_flange)
        except _Unreachable as error:
            raise CommandRefused(
                "robot", f"flange pose {np.round(T_base_flange[:3, 3]).tolist()} mm (base frame): {error}"
            ) from error

    def report(self, shot: Shot) -> None:
        if self.keep is not None:
            self.keep(shot)

    def _timed(self, analyse: Callable[[], T]) -> T:
        started = time.perf_counter()
        try:
            return analyse()
        finally:
            self.vision_s += time.perf_counter() - started

    def _into_pallet(self) -> None:
        if not self._in_pallet:
            self.zones.enter_pallet()
            self._in_pallet = True

    def _out_of_pallet(self) -> None:
        if self._in_pallet:
            self.zones.leave_pallet()
            self._in_pallet = False

    # ------------------------------------------------------------------ the overview
    def overview(self, surface_z_mm: float, settled: list[Array] | None = None) -> Overview:
        """Four shots, one over each quarter of the pallet, from the first capture distance above
        `surface_z_mm` (the top of the layer being worked); then, by the policies, a shot centred on each
        marker whose wicket no shot completed, and the markers that name no recipe. Markers near one
        in `settled` (wickets already skipped) are left alone."""
        x, y = self.config.file.pallet.inner_mm
        height = surface_z_mm + self.config.file.capture.first_distance_mm
        found: list[Found] = []
        incomplete: list[tuple[Array, str, Recipe | None]] = []
        seen: list[Array] = []  # every marker of a wicket, pallet frame
        self._into_pallet()
        for shot, (cx, cy) in enumerate(
            ((x / 4, y / 4), (3 * x / 4, y / 4), (x / 4, 3 * y / 4), (3 * x / 4, 3 * y / 4))
        ):
            self._search(
                look_at([cx, cy, height], [cx, cy, 0.0]), f"{ShotKind.OVERVIEW}-{shot + 1}", found, incomplete, seen
            )
        skipped = []
        for index, (marker, reason, recipe) in enumerate(incomplete):
            if _near([f.marker_mm for f in found] + (settled or []), marker):
                continue
            if recipe is None:
                skipped.append(_skipped("", self._unreadable(marker, reason), marker))
                continue
            for reshoot in range(self._reshoots()):
                over = marker + [0.0, 0.0, self.config.file.capture.first_distance_mm]
                self._search(
                    look_at(over, marker),
                    f"{ShotKind.OVERVIEW}-reshoot{index + 1}-{reshoot + 1}",
                    found,
                    [],
                    [],
                    marker,
                )
                if _near([f.marker_mm for f in found], marker):
                    break
            else:
                skipped.append(_skipped(recipe.name, self._pin_not_found(marker, f"in the overview: {reason}"), marker))
        self._out_of_pallet()  # the shots are taken above the transit height
        log.info("overview_done", wickets=len(found), skipped=len(skipped), captures=self.captures)
        surface = max((float(m[2]) for m in seen), default=None)
        to_pick = [f for f in found if not _near(settled or [], f.marker_mm)]
        return Overview(sorted(to_pick, key=lambda f: -f.marker_mm[2]), skipped, surface)  # topmost first

    def _search(
        self,
        T_pallet_camera: Array,
        name: str,
        found: list[Found],
        incomplete: list[tuple[Array, str, Recipe | None]],
        seen: list[Array],
        wanted: Array | None = None,
    ) -> None:
        """One shot: its complete wickets added to `found` (each once), the others to `incomplete`. The
        shot failed if a marker named no recipe, or (a re-shoot) the `wanted` wicket is still not complete."""
        image, T_pallet_camera = self.shoot(T_pallet_camera)
        search = self._timed(lambda: find_wickets(image, self.config.camera, self.config.recipes))
        for wicket in search.wickets:
            marker = apply_transform(T_pallet_camera, wicket.marker.center_mm)
            if not _near([f.marker_mm for f in found], marker):
                plus, minus = (apply_transform(T_pallet_camera, p.top_center_mm) for p in wicket.pins)
                found.append(Found(wicket.recipe, marker, (plus, minus)))
        for item in search.incomplete:
            marker = apply_transform(T_pallet_camera, item.marker.center_mm)
            if (item.marker.dictionary, item.marker.marker_id) == self.reference_key or _near(
                [f.marker_mm for f in found], marker
            ):
                continue
            recipe = item.marker.recipe
            beyond = self._beyond_the_image(item, recipe) if recipe is not None else None
            if recipe is not None and beyond is not None:  # the close-ups find the pins outside this shot
                plus, minus = (apply_transform(T_pallet_camera, t) for t in beyond)
                found.append(Found(recipe, marker, (plus, minus)))
            elif not _near([m for m, _, _ in incomplete], marker):
                incomplete.append((marker, item.reason, item.marker.recipe))
        seen.extend(
            apply_transform(T_pallet_camera, m.center_mm)
            for m in search.markers
            if (m.dictionary, m.marker_id) != self.reference_key
        )
        failed = any(item.marker.recipe is None for item in search.incomplete) or (
            wanted is not None and not _near([f.marker_mm for f in found], wanted)
        )
        self.report(
            Shot(
                name,
                T_pallet_camera,
                f"{len(search.wickets)} wickets, {len(search.incomplete)} incomplete",
                failed,
                lambda: draw_search(image, self.config.camera, search),
            )
        )

    def _beyond_the_image(self, item: IncompleteWicket, recipe: Recipe) -> tuple[Array, Array] | None:
        """The pin tops (camera frame) of a wicket whose missing pins lie outside the image: the measured
        ones and, for the others, where the marker's frame puts them; None if a pin is missing in view."""
        camera = self.config.camera
        tops = []
        for region, pin in zip(search_regions(item.marker, recipe, camera), item.pins, strict=True):
            u, v = camera.project(region.center_mm)[0]
            if pin is not None:
                tops.append(pin.top_center_mm)
            elif not (0 <= u < camera.width and 0 <= v < camera.height):
                tops.append(region.center_mm)
            else:
                return None
        return tops[0], tops[1]

    def _reshoots(self) -> int:
        policy = self.config.file.policies.pin_not_found
        return self.config.file.iterations.reshoots if policy == PinNotFoundPolicy.RESHOOT_THEN_SKIP else 0

    def _pin_not_found(self, marker: Array, why: str) -> str:
        """The policy's answer to a pin not found: the reason the wicket is skipped, or PinNotFound to hold."""
        if self.config.file.policies.pin_not_found == PinNotFoundPolicy.HOLD:
            raise PinNotFound(f"wicket at {np.round(marker).tolist()} mm: a pin was not found {why}")
        return f"a pin was not found {why}"

    def _unreadable(self, marker: Array, reason: str) -> str:
        if self.config.file.policies.marker_unreadable == MarkerUnreadablePolicy.HOLD:
            raise MarkerUnreadable(f"marker at {np.round(marker).tolist()} mm: {reason}")
        return reason

    # ------------------------------------------------------------------ one wicket
    def measure_pin(self, estimate: Array, recipe: Recipe, name: str) -> tuple[Array, Array] | None:
        """Re-center over the pin until its top is within tolerance of the image centre or the iteration
        limit: its grip point and axis. The pin is the one nearest where the last shot put it, and it
        must stand within its search region of the estimate (else it is a neighbour's). A shot that
        finds no such pin is taken again from farther back (a wider view) as often as the policy
        allows; None if the pin is still not found."""
        distance = self.config.file.capture.second_distance_mm
        estimate = np.asarray(estimate, dtype=float)
        target = estimate
        reach = float(np.hypot(*recipe.pins.search_region_mm)) / 2  # the pin stands within its search region
        reshoots_left, back_off, recenters = self._reshoots(), 1.0, 0
        while True:  # each pass re-centers once or spends a re-shoot: bounded
            image, T_pallet_camera = self.capture_from(self._close_up(target, distance * back_off))
            pins = self._timed(partial(measure_pins, image, self.config.camera, recipe.pin))
            seen = [(apply_transform(T_pallet_camera, p.top_center_mm), p) for p in pins]
            top, pin = min(seen, key=lambda tp: float(np.linalg.norm(tp[0] - target)), default=(None, None))
            missed = top is None or bool(np.linalg.norm(top[:2] - estimate[:2]) > reach)  # none, or a neighbour's
            self.report(
                Shot(
                    f"{name}-{recenters + 1}",
                    T_pallet_camera,
                    "no pin near the estimate"
                    if missed or top is None
                    else f"pin top at {np.round(top, 1).tolist()} mm",
                    missed,
                    partial(draw_pins, image, self.config.camera, pins),
                )
            )
            if missed or top is None or pin is None:
                if not reshoots_left:
                    return None
                reshoots_left, back_off = reshoots_left - 1, back_off * RESHOOT_BACK_OFF
                continue
            back_off, recenters, target = 1.0, recenters + 1, top
            centred = np.linalg.norm(pin.top_center_mm[:2]) < self.config.file.tolerances.recenter_mm
            if centred or recenters == self.config.file.iterations.recenter_max:
                return apply_transform(T_pallet_camera, pin.grip_point_mm), T_pallet_camera[:3, :3] @ pin.axis

    def _close_up(self, target: Array, distance_mm: float) -> Array:
        """The camera `distance_mm` from `target`, looking at it from the close-up tilt off the vertical:
        seen from straight above, a nearly upright pin's head is a circle whose tilt the ellipse cannot
        tell (thesis: theta is good from 10 deg on), seen obliquely it is not. Of the four sides it can
        look from, and the four quarter turns about its axis, the first whose eye is inside the walls
        (looking over a wall, the wall hides a pin near it) and that keeps the flange, the camera and
        the fingers off the walls (over a pin near a wall, the tool leans out); straight down if none."""
        tilt = np.radians(self.config.file.capture.close_up_tilt_deg)
        inner_x, inner_y = self.config.file.pallet.inner_mm
        for side in range(4):
            azimuth = side * np.pi / 2 + np.pi / 4
            eye = target + distance_mm * np.array(
                [np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth), np.cos(tilt)]
            )
            if not (0.0 < eye[0] < inner_x and 0.0 < eye[1] < inner_y):
                continue
            for quarter in range(4):
                view = look_at(eye, target) @ make_transform(rot_z(quarter * np.pi / 2), np.zeros(3))
                if self._off_walls(view @ invert_transform(self.config.T_tool_camera) @ self.T_flange_tcp):
                    return view
        return look_at(target + [0.0, 0.0, distance_mm], target)

    def pick(self, found: Found) -> PickResult:
        """Measure both pins, take them at once and hang the wicket on the conveyor."""
        result = PickResult(found.recipe.name, None, 0, marker_mm=found.marker_mm.tolist())
        start = self.captures
        self._into_pallet()
        try:
            self._take(found, result, ShotKind.WICKET)
        except _Unreachable as error:
            result.outcome = skipped(error)
        finally:
            self._out_of_pallet()  # every way out of _take ends at transit height, or raised
            result.captures = self.captures - start
        if result.outcome is not None:
            result.ended_s = time.monotonic()
            return result
        return self.deliver()

    def _measure(self, found: Found, name: str) -> CommonGrip | str:
        """Both pins measured from the second distance: their common grip, or why there is none."""
        measured = [
            self.measure_pin(top, found.recipe, f"{name}-pin{side}")
            for side, top in zip("AB", found.pin_tops_mm, strict=True)
        ]
        both = [m for m in measured if m is not None]
        if len(both) < 2:
            return self._pin_not_found(found.marker_mm, "at the second distance")
        (grip_a, axis_a), (grip_b, axis_b) = both
        g = self.config.file.gripper
        spacing = found.recipe.finger_spacing_mm or found.recipe.pin_spacing_mm
        fit = fit_grip(grip_a, axis_a, grip_b, axis_b, spacing, *g.planned_tolerances)
        if not fit.takes:
            return (
                f"no gripper pose takes both pins: the best needs {fit.share * 100:.0f} % of the {fit.limit} "
                "tolerance less its margin "
                f"(pins {fit.grip.spacing_mm:.1f} mm apart, the fingers {spacing:.1f} mm; pin axes "
                f"{fit.grip.axes_apart_deg:.1f} deg apart, "
                f"{max(fit.grip.axis_misalignment_deg):.1f} deg off the approach)"
            )
        return fit.grip

    def _take(self, found: Found, result: PickResult, name: str) -> None:
        """Measure, grip (a grip not verified: let go, measure again, retry as the policy allows), lift out."""
        vision_before = self.vision_s
        retries = (
            self.config.file.iterations.grip_retries
            if self.config.file.policies.grip_not_verified == GripNotVerifiedPolicy.RETRY_THEN_HOLD
            else 0
        )
        for attempt in range(retries + 1):
            grip = self._measure(found, f"{name}-try{attempt + 1}" if attempt else name)
            if isinstance(grip, str):
                result.outcome = skipped(grip)
                break
            result.grip_mm = grip.point_mm.tolist()
            cleared = self._clear_grip(grip)
            if cleared is None:
                result.outcome = skipped("the tool would touch a pallet wall")
                break
            T_pallet_tcp, turn = cleared
            if self.phase is not None:
                self.phase(PickPhase.GRIPPING, result, bool(turn[0, 0] < 0))
            above = T_pallet_tcp.copy()
            above[:3, 3] -= APPROACH_MM * grip.rotation[:, 2]  # back along the approach
            try:  # from the last close-up, which is over the wicket already
                self._straight(above)
            except _Unreachable:  # no straight line from there: by way of transit height
                self._move_tool(self._at_transit(above))
                self._straight(above)
            self._straight(T_pallet_tcp)
            result.grip_attempts = attempt + 1
            try:
                self.gripper.close()
            except GripError as error:
                log.warning("grip_not_verified", attempt=attempt + 1, error=str(error))
                self.gripper.open()  # let go of whatever one finger may hold
                self._straight(above)
                self._straight(self._at_transit(above))
                if attempt == retries:
                    raise
                continue
            self.carrying = Carried(result, turn)  # from here whatever fails leaves a wicket to hang, not to pick again
            if self.phase is not None:
                self.phase(PickPhase.CARRYING, result, None)
            self._payload(found.recipe.payload_kg)  # the arm carries the wicket from here: its dynamics must know
            self._straight(above)
            self._straight(self._at_transit(above))
            break
        result.vision_s = self.vision_s - vision_before

    def deliver(self) -> PickResult:
        """Hang the carried wicket on the conveyor, long side out, once the line lets the tool in."""
        carried = self.carrying
        assert carried is not None, "deliver() without a wicket in the gripper"
        if not all(self.gripper.holding()):
            self.carrying = None
            if carried.released:  # let go on the holders just before the cell stopped: it hangs there
                self._payload(0.0)
                self.zones.leave_conveyor()
                carried.result.outcome = DELIVERED
            else:  # it fell while the cell was held, or a person took it out
                carried.result.outcome = skipped("the wicket was lost from the gripper")
            carried.result.ended_s = time.monotonic()
            return carried.result
        place = self.T_pallet_base @ self.config.T_base_place @ carried.turn  # turned grips hang turned: long side out
        over_place = place.copy()
        over_place[2, 3] += APPROACH_MM
        self.zones.enter_conveyor()
        try:
            self._transit(
                self.config.T_base_pallet @ self._at_transit(over_place) @ invert_transform(self.T_flange_tcp)
            )
            self._straight(over_place)
            self._straight(place)
            if self.phase is not None:
                self.phase(PickPhase.PLACING, carried.result, None)
            carried.released = True
            self.gripper.open()
            self._payload(0.0)
            self._straight(over_place)
            self._straight(self._at_transit(over_place))
        except _Unreachable as error:  # the place pose is the cell's, not the wicket's: the cell must hold
            raise CommandRefused("robot", f"placing on the conveyor: {error}") from error
        self.carrying = None  # only now: a stop on the way out leaves a released wicket to be counted delivered
        self.zones.leave_conveyor()
        carried.result.outcome, carried.result.ended_s = DELIVERED, time.monotonic()
        return carried.result

    def back_out(self) -> None:
        """Lift the tool straight up to transit height if it is below it (after a restart, a stop or a
        hold the arm may stand anywhere: down at the pins, on the holders), so the next joint move
        sweeps nothing."""
        T_pallet_tcp = self.T_pallet_base @ self.robot.tcp_pose() @ self.T_flange_tcp
        if T_pallet_tcp[2, 3] < self.config.file.pallet.transit_z_mm - 1.0:
            log.info("backing_out", z_mm=round(float(T_pallet_tcp[2, 3]), 1))
            try:
                self._straight(self._at_transit(T_pallet_tcp))
            except _Unreachable as error:
                raise CommandRefused("robot", f"backing out to transit height: {error}") from error

    def carry(self, result: PickResult, turned: bool) -> None:
        """A wicket found in the gripper at start-up whose pick the journal knows: hung on the next Execute."""
        self.carrying = Carried(result, np.diag([-1.0, -1.0, 1.0, 1.0]) if turned else np.eye(4))
        recipe = self.config.recipes.by_name(result.recipe)
        self._payload(recipe.payload_kg if recipe is not None else 0.0)

    def carry_nothing(self) -> None:
        """The payload of the gripper alone (at Reset: the arm may have been left set for a wicket)."""
        self._payload(0.0)

    def _payload(self, wicket_kg: float) -> None:
        """The payload the arm carries: the gripper, and a wicket held at the gripping point."""
        g = self.config.file.gripper
        total = g.mass_kg + wicket_kg
        self.robot.set_payload(total, (g.mass_kg * np.asarray(g.cog_mm) + wicket_kg * self.T_flange_tcp[:3, 3]) / total)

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
        return all(
            p[2] > pallet.wall_height_mm + margin or (margin < p[0] < x - margin and margin < p[1] < y - margin)
            for p in points
        )


def _skipped(recipe: str, why: str, marker: Array) -> PickResult:
    """A wicket skipped from the overview, without a move of its own."""
    return PickResult(recipe, skipped(why), 0, marker_mm=marker.tolist(), ended_s=time.monotonic())


def _near(markers: list[Array], marker: Array) -> bool:
    """Whether `marker` is one of `markers` seen again (pallet frame)."""
    return any(np.linalg.norm(marker - m) < SAME_WICKET_MM for m in markers)


class _Unreachable(Exception):
    """A planned pose the arm cannot reach: the wicket is skipped, not forced."""
