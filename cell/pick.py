"""The pick sequence: each wicket the overview found measured pin by pin from the second capture
distance (re-centering, thesis sec. 5.3), both pins taken at once and the wicket hung on the conveyor.

The pieces it stands on: the motion (cell/motion.py), the captures (cell/captures.py), the overview
(cell/overview.py). The devices are the real drivers (a `Robot`, a `Camera`, the `PinGripper`).
The policies of cell.yaml decide what a pin not found and a grip not verified lead to: a re-shoot or
a retry, a skipped wicket (its reason recorded), or an error that holds the cell.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial

import numpy as np
import structlog

from cell.captures import CaptureStation, Keep, Shot, ShotKind
from cell.config import CellConfig, GripNotVerifiedPolicy
from cell.fingers import Fingers
from cell.journal import PickPhase
from cell.motion import Motion, Unreachable
from cell.overview import Found, Overview, OverviewSearch, Prediction, pin_not_found, reshoots
from cell.release import Hanging, plan_hanging
from cell.results import DELIVERED, PickResult, skipped
from cell.straighten import LeaningPin, PushPlan, Straightener, pivot_mm, plan_push
from cell.zones import NoLine, PalletZone, Zones
from drivers.camera import Camera
from drivers.errors import CommandRefused, GripError
from drivers.gripper import GripperSettings, PinGripper
from drivers.pitch_axis import PitchAxis
from drivers.robot import Robot
from vision.annotate import draw_pins
from vision.camera import CameraModel
from vision.geometry import Array, apply_transform, invert_transform, look_at, make_transform, rot_z, unit
from vision.grip import CommonGrip, FittedGrip, fit_grip, leaned_across
from vision.pins import PinMeasurement, measure_pins_and_hiding
from vision.recipes import Recipe
from vision.wickets import assign_predicted

log = structlog.get_logger("cell.pick")
LEANS_OFF_WALLS_DEG = (3.0, -3.0, 6.0, -6.0, 9.0, -9.0, 12.0, -12.0)  # a grip's approach leaned across the pin line
# What a pin leaning from the other makes bind, and a push upright frees: its axis off the approach, or,
# the approach tilted toward it, the gripping points off along the approach (the fingers meet one pin
# higher than the other).
LEANS_BIND = ("axis", "capture z")
APPROACH_MM = 120.0  # above the gripping point before and after the grip
CONVEYOR_EXIT_MM = 100.0  # above the approach, once released: the conveyor's zone is left there
# The words of the reasons a wicket is left for (`wicket-cell bench cell` counts its left wickets by them).
UNTAKEABLE = "no gripper pose takes both pins"
PUSH_INTO_WALL = "pushing it would take the tool into a wall"
PUSH_OUT_OF_REACH = "pushing it is out of the arm's reach in its working configuration"
FUTILE_PUSH = "pushed upright, it would still lean too far from the other for one grip"
TOUCHES_WALL = "the tool would touch a pallet wall"
PIVOT_MATCH_MM = 15.0  # a pushed pin's top stands this near the circle about its foot (the foot is an estimate)
RESHOOT_BACK_OFF = 1.5  # a close-up that found no pin is shot again from this much farther: a wider view

MeasuredPin = tuple[Array, Array]  # a pin's gripping point and axis, pallet frame
PhaseHook = Callable[[PickPhase, PickResult, "bool | None"], None]  # a pick's phase, its result, turned


@dataclass
class Carried:
    """A wicket in the gripper that has yet to be hung on the conveyor (the line may make it wait)."""

    result: PickResult
    turn: Array
    released: bool = False  # let go on the conveyor's holders (a stop may come before the cell saw the fingers open)


@dataclass(frozen=True)
class Measured:
    """Both pins measured from the second distance, and the best grip of them."""

    pins: tuple[MeasuredPin, MeasuredPin]  # A's, B's
    fit: FittedGrip

    def tops_mm(self, recipe: Recipe) -> tuple[Array, Array]:
        (grip_a, axis_a), (grip_b, axis_b) = self.pins
        offset = recipe.pin.grip_offset_mm
        return grip_a + offset * axis_a, grip_b + offset * axis_b


def _untakeable(fit: FittedGrip, pushes: int) -> str:
    after = f" after {pushes} push{'es' if pushes > 1 else ''}" if pushes else ""
    return (
        f"{UNTAKEABLE}{after}: the best needs {fit.share * 100:.0f} % of the {fit.limit} "
        "tolerance less its margin "
        f"(pins {fit.grip.spacing_mm:.1f} mm apart, the fingers {fit.finger_spacing_mm:.1f} mm; pin axes "
        f"{fit.grip.axes_apart_deg:.1f} deg apart, {max(fit.grip.axis_misalignment_deg):.1f} deg off the approach)"
    )


def assigned(
    seen: list[tuple[Array, PinMeasurement]],
    hiding: list[Array],
    T_pallet_camera: Array,
    prediction: Prediction,
    recipe: Recipe,
    camera: CameraModel,
) -> tuple[Array, PinMeasurement] | str | None:
    """Of a close-up's pins (each with its top in the pallet frame; `hiding`: what could hide one), the
    predicted pin's by the overview's own rule (vision/wickets.py `assign_predicted`), in the marker's
    frame as the overview measured it: None if none fits, the reason if it is ambiguous."""
    T_camera_pallet = invert_transform(T_pallet_camera)
    choice = assign_predicted(
        [pin for _, pin in seen],
        hiding,
        T_camera_pallet @ prediction.T_pallet_marker,
        prediction.side,
        apply_transform(T_camera_pallet, prediction.partner_mm),
        recipe,
        camera,
    )
    return seen[choice] if isinstance(choice, int) else choice


def pin_gripper(config: CellConfig, robot: Robot) -> PinGripper:
    g = config.file.gripper
    settings = GripperSettings(g.close_output, g.close_timeout_s, g.open_timeout_s)
    return PinGripper(robot, settings)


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
        axis: PitchAxis | None = None,
    ) -> None:
        """`phase` hears, before the cycle acts, that the tool goes down to the pins (`gripping`, with
        whether the grip is turned half round), that the grip is verified (`carrying`) and that the
        wicket is about to be released (`placing`). `axis`: the gripper's pitch axis, if it has one."""
        self.config = config
        self.zones = zones or NoLine()
        self.phase = phase
        self.motion = Motion(config, robot)
        self.station = CaptureStation(config, self.motion, camera, keep)
        self.pallet_zone = PalletZone(self.zones)
        self.search = OverviewSearch(config, self.station, self.pallet_zone)
        self.gripper = pin_gripper(config, robot)
        self.straightener = Straightener(config, self.motion)
        device = config.file.devices.pitch_axis
        self.fingers = Fingers(self.motion, axis, device.travel_mm if device is not None else None)
        self.carrying: Carried | None = None

    def overview(self, surface_z_mm: float, settled: list[Array] | None = None) -> Overview:
        return self.search.overview(surface_z_mm, settled)

    def back_out(self) -> None:
        """The tool up to transit height, and the line told it is out of the pallet zone."""
        self.motion.back_out()
        self.pallet_zone.backed_out()

    def fingers_to(self, spacing_mm: float) -> None:
        """The pitch axis sent to this spacing (fixed fingers stay); a tool down where the fingers on their
        way would meet a wall is lifted to transit height first."""
        if self.fingers.spreads_into_wall(spacing_mm):
            log.info("lifting_before_the_fingers_spread", to_mm=round(spacing_mm, 1))
            self.motion.back_out()
        self.fingers.start(spacing_mm)

    # ------------------------------------------------------------------ one wicket
    def measure_pin(
        self, estimate: Array, recipe: Recipe, name: str, prediction: Prediction | None = None
    ) -> MeasuredPin | str | None:
        """Re-center over the pin until its top is within tolerance of the image centre or the iteration
        limit: its grip point and axis. A pin the overview measured is the one nearest where the last shot
        put it, and it must stand within its search region of the estimate (else it is a neighbour's); a
        pin the marker's frame predicted (`prediction`) is assigned in its first close-up by the
        overview's rule (`assigned`), and the re-centres follow it. A shot that finds no such pin is taken
        again from farther back (a wider view) as often as the policy allows; None if the pin is still
        not found, the reason if the assignment is ambiguous."""
        distance = self.config.file.capture.second_distance_mm
        estimate = np.asarray(estimate, dtype=float)
        target = estimate
        reach = float(np.hypot(*recipe.pins.search_region_mm)) / 2  # the pin stands within its search region
        reshoots_left, back_off, recenters = reshoots(self.config), 1.0, 0
        while True:  # each pass re-centers once or spends a re-shoot: bounded
            image, T_pallet_camera = self.station.capture_from(self.close_up_view(target, distance * back_off))
            pins, hiding = self.station.timed(partial(measure_pins_and_hiding, image, self.config.camera, recipe.pin))
            seen = [(apply_transform(T_pallet_camera, p.top_center_mm), p) for p in pins]
            chosen: tuple[Array, PinMeasurement] | str | None
            if prediction is not None and not recenters:
                chosen = assigned(seen, hiding, T_pallet_camera, prediction, recipe, self.config.camera)
            else:
                nearest = min(seen, key=lambda tp: float(np.linalg.norm(tp[0] - target)), default=None)
                far = nearest is None or bool(np.linalg.norm(nearest[0][:2] - estimate[:2]) > reach)
                chosen = None if far else nearest  # none, or a neighbour's
            if isinstance(chosen, tuple):
                said = f"pin top at {np.round(chosen[0], 1).tolist()} mm"
            else:
                said = chosen or "no pin near the estimate"
            self.station.report(
                Shot(
                    f"{name}-{recenters + 1}",
                    T_pallet_camera,
                    said,
                    not isinstance(chosen, tuple),
                    partial(draw_pins, image, self.config.camera, pins),
                )
            )
            if isinstance(chosen, str):  # a wider view would not tell the candidates apart
                return chosen
            if chosen is None:
                if not reshoots_left:
                    return None
                reshoots_left, back_off = reshoots_left - 1, back_off * RESHOOT_BACK_OFF
                continue
            top, pin = chosen
            back_off, recenters, target = 1.0, recenters + 1, top
            centred = np.linalg.norm(pin.top_center_mm[:2]) < self.config.file.tolerances.recenter_mm
            if centred or recenters == self.config.file.iterations.recenter_max:
                return apply_transform(T_pallet_camera, pin.grip_point_mm), T_pallet_camera[:3, :3] @ pin.axis

    def close_up_view(self, target: Array, distance_mm: float) -> Array:
        """The camera `distance_mm` from `target`, looking at it from the close-up tilt off the vertical:
        seen from straight above, a nearly upright pin's head is a circle whose tilt the ellipse cannot
        tell (thesis: theta is good from 10 deg on), seen obliquely it is not. Of the four sides it can
        look from, and the four quarter turns about its axis, the first whose eye is inside the walls
        (looking over a wall, the wall hides a pin near it), that keeps the flange, the camera and the
        fingers off the walls (over a pin near a wall, the tool leans out) and that the arm reaches in its
        working configuration (a quarter turn may need the wrist flipped); then straight down, in
        its four quarter turns. None of them clear: Unreachable (the wicket is skipped, never a wall
        touched)."""
        self.fingers.narrow_if_arrived()
        tilt = np.radians(self.config.file.capture.close_up_tilt_deg)
        inner_x, inner_y = self.config.file.pallet.inner_mm
        eyes = [
            target
            + distance_mm * np.array([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth), np.cos(tilt)])
            for azimuth in np.arange(4) * np.pi / 2 + np.pi / 4
        ]
        for eye in [*eyes, target + [0.0, 0.0, distance_mm]]:
            if not (0.0 < eye[0] < inner_x and 0.0 < eye[1] < inner_y):
                continue
            for quarter in range(4):
                view = look_at(eye, target) @ make_transform(rot_z(quarter * np.pi / 2), np.zeros(3))
                tool = view @ invert_transform(self.config.T_tool_camera) @ self.motion.T_flange_tcp
                if self.motion.off_walls(tool) and self.motion.reachable(tool):
                    return view
        raise Unreachable(
            f"no close-up view of the pin at {np.round(target, 0).tolist()} mm keeps the tool off the walls in reach"
        )

    def pick(self, found: Found) -> PickResult:
        """Measure both pins, take them at once and hang the wicket on the conveyor."""
        result = PickResult(found.recipe.name, None, 0, marker_mm=found.marker_mm.tolist())
        self.fingers.fixed_for(found.recipe)
        self.fingers_to(found.recipe.type_spacing_mm)
        start = self.station.captures
        self.pallet_zone.enter()
        try:
            self._take(found, result, ShotKind.WICKET)
        except Unreachable as error:
            result.outcome = skipped(error)
        finally:  # raised, the tool may be anywhere: the zone stays told until a back-out lifts it
            result.captures = self.station.captures - start
        if self.motion.above_walls():  # a take ends at transit height; a skip at its last close-up
            self.pallet_zone.leave()
        if result.outcome is not None:
            result.ended_s = time.monotonic()
            return result
        return self.deliver()

    def _measure(self, found: Found, name: str) -> Measured | str:
        """Both pins measured from the second distance, and their best grip; or why there is none."""
        measured: list[MeasuredPin | None] = []
        for index, side in enumerate("AB"):
            pin = self.measure_pin(found.pin_tops_mm[index], found.recipe, f"{name}-pin{side}", found.prediction(index))
            if isinstance(pin, str):
                return pin_not_found(self.config, found.marker_mm, f"at the second distance: {pin}")
            measured.append(pin)
        if measured[0] is None or measured[1] is None:
            return pin_not_found(self.config, found.marker_mm, "at the second distance")
        return self._fitted(found, (measured[0], measured[1]))

    def _fitted(self, found: Found, pins: tuple[MeasuredPin, MeasuredPin]) -> Measured:
        (grip_a, axis_a), (grip_b, axis_b) = pins
        g = self.config.file.gripper
        fit = fit_grip(grip_a, axis_a, grip_b, axis_b, self.fingers.planned(found.recipe), *g.planned_tolerances)
        return Measured(pins, fit)

    def _leaned_off_walls(self, recipe: Recipe, measured: Measured) -> tuple[FittedGrip, tuple[Array, Array]] | None:
        """Where the tool's body would meet a wall over the grip (pins near a wall): the grip leaned across
        the pin line, least first, as far as it still takes both pins, and its clear pose and turn."""
        tolerances = self.config.file.gripper.planned_tolerances
        pins = (*measured.pins[0], *measured.pins[1])
        for lean in LEANS_OFF_WALLS_DEG:
            fit = leaned_across(measured.fit, pins, self.fingers.planned(recipe), *tolerances, lean)
            if not fit.takes:
                continue
            cleared = self._clear_grip(fit.grip, fit.finger_spacing_mm)
            if cleared is not None:
                log.info("grip_leaned_off_a_wall", lean_deg=lean)
                return fit, cleared
        return None

    def _hanging(self, found: Found, measured: Measured, fit: FittedGrip) -> Hanging:
        """How the wicket would hang on the conveyor, taken as measured with this grip (cell/release.py)."""
        surface_z = float(found.marker_mm[2])
        (grip_a, axis_a), (grip_b, axis_b) = measured.pins
        place = self.motion.T_pallet_base @ self.config.T_base_place
        return plan_hanging(
            (LeaningPin(grip_a, axis_a, surface_z), LeaningPin(grip_b, axis_b, surface_z)),
            found.recipe.pin,
            pivot_mm(self.config),
            make_transform(fit.grip.rotation, fit.grip.point_mm),
            fit.finger_spacing_mm,
            self.fingers.travel_mm if self.fingers.axis is not None else None,
            self.zones.holder_spacing_mm(found.recipe),
            place[:3, :3].T @ np.array([0.0, 0.0, 1.0]),
            self.config.file.holders,
        )

    def _unpushed(self, found: Found, measured: Measured, pushes: int) -> str | None:
        """What a push upright would mend, said as the reason the wicket would be left for: the pins leaning
        too far apart for one grip, or a pin that would lean off its hook once hung; None if neither."""
        fit = measured.fit
        if not fit.takes:
            return _untakeable(fit, pushes) if fit.limit in LEANS_BIND else None
        hanging = self._hanging(found, measured, fit)
        return hanging.why(self.config.file.holders) if hanging.leans_too_far(self.config.file.holders) else None

    def _straightened(self, found: Found, measured: Measured, result: PickResult, name: str) -> Measured | str:
        """While the pins lean too far apart for one grip, or a pin would lean off its hook once hung: the
        one leaning farther pushed upright and measured again, as often as straightening.pushes_per_wicket
        allows; the other pin measured again once the pushes are done (a finger may have brushed it)."""
        s = self.config.file.straightening
        brushed: int | None = None  # the pin not measured since the last push
        while True:
            mended = self._unpushed(found, measured, result.pushes)
            more = s.enabled and mended is not None and result.pushes < s.pushes_per_wicket
            if not more:
                if brushed is None:
                    return measured
                again = self._measured_again(found, measured, brushed, f"{name}-after-pushes")
                if isinstance(again, str):
                    return again
                measured, brushed = again, None
                continue
            plan = self._push_plan(found, measured)
            if isinstance(plan, str):
                log.info("pin_not_pushed", why=plan)
                return f"{mended}; not pushed: {plan}"
            self.fingers_to(plan.spacing_mm)
            self.fingers.settle(plan.spacing_mm)
            self.straightener.push(plan)
            result.pushes += 1
            again = self._measured_again(found, measured, plan.pin, f"{name}-push{result.pushes}", plan)
            if isinstance(again, str):
                return again
            measured, brushed = again, 1 - plan.pin

    def _measured_again(
        self, found: Found, measured: Measured, index: int, name: str, plan: PushPlan | None = None
    ) -> Measured | str:
        """One pin measured again and the grip fitted again: a pushed one where it should stand now (or, if
        it sprang back, where it stood), and only if it is the pin that turned about the pushed one's foot."""
        side = "AB"[index]
        grip, axis = measured.pins[index]
        before = grip + found.recipe.pin.grip_offset_mm * axis
        estimates = [before] if plan is None else [plan.expected_top_mm, before]
        again = next(
            (
                m
                for m in (self.measure_pin(e, found.recipe, f"{name}-pin{side}") for e in estimates)
                if m is not None and not isinstance(m, str)
            ),
            None,
        )
        if again is None:
            return pin_not_found(self.config, found.marker_mm, f"when pin {side} was measured again after a push")
        if plan is not None:
            top = again[0] + found.recipe.pin.grip_offset_mm * again[1]
            off = abs(float(np.linalg.norm(top - plan.foot_mm)) - plan.reach_mm)
            if off > PIVOT_MATCH_MM:
                return (
                    f"the pin measured after pin {side} was pushed is not the pushed one: its top is {off:.0f} mm off "
                    "the circle it can turn on"
                )
        pins = (again, measured.pins[1]) if index == 0 else (measured.pins[0], again)
        return self._fitted(found, pins)

    def _push_plan(self, found: Found, measured: Measured) -> PushPlan | str:
        """The push of the pin leaning farther that the tool can make off the walls and in reach (either finger
        pushing, at the type's spacing, else nearer the pitch axis' narrowest: the other finger off a wall
        the wide pair meets), else of the other."""
        recipe = found.recipe
        spacings = [recipe.type_spacing_mm]
        if self.fingers.travel_mm is not None and self.fingers.axis is not None:  # the other finger nearer
            narrowest = self.fingers.travel_mm[0]
            spacings += [(spacings[0] + narrowest) / 2, narrowest]
        tilts = [float(np.degrees(np.arccos(min(1.0, axis[2] / np.linalg.norm(axis))))) for _, axis in measured.pins]
        why: dict[str, str] = {}
        for index in sorted((0, 1), key=lambda i: -tilts[i]):
            grip, axis = measured.pins[index]
            for spacing, finger in itertools.product(spacings, (1, 2)):
                plan = plan_push(
                    index,
                    LeaningPin(grip, axis, float(found.marker_mm[2])),
                    recipe.pin,
                    spacing,
                    self.config,
                    finger,
                )
                side = "AB"[index]
                if isinstance(plan, str):
                    why[side] = plan
                    break
                poses = plan.poses
                if not all(self.motion.off_walls(pose, (spacing, spacing)) for pose in poses):
                    why[side] = PUSH_INTO_WALL
                elif not all(self.motion.reachable(pose) for pose in poses) or not self.motion.path_followable(poses):
                    why[side] = PUSH_OUT_OF_REACH
                elif "AB"[1 - index] in why and not self._takes_once_upright(found, measured, plan):
                    # the other pin leans too far for a push of its own, and too far for a grip with this one
                    # upright: the push would cost its seconds and mend nothing
                    why[side] = FUTILE_PUSH
                    break
                else:
                    return plan
        return "; ".join(f"pin {side}: {reason}" for side, reason in sorted(why.items()))

    def _takes_once_upright(self, found: Found, measured: Measured, plan: PushPlan) -> bool:
        """Whether a grip would take both pins with the pushed one where the push should leave it, the other
        as measured; a grip that takes them already (pushed for the hanging) is not in question."""
        if measured.fit.takes:
            return True
        pins = list(measured.pins)
        axis = unit(plan.expected_top_mm - plan.foot_mm)
        pins[plan.pin] = (plan.expected_top_mm - found.recipe.pin.grip_offset_mm * axis, axis)
        return self._fitted(found, (pins[0], pins[1])).fit.takes

    def _take(self, found: Found, result: PickResult, name: str) -> None:
        """Measure, grip (a grip not verified: let go, measure again, retry as the policy allows), lift out."""
        vision_before = self.station.vision_s
        retries = (
            self.config.file.iterations.grip_retries
            if self.config.file.policies.grip_not_verified == GripNotVerifiedPolicy.RETRY_THEN_HOLD
            else 0
        )
        for attempt in range(retries + 1):
            tried = f"{name}-try{attempt + 1}" if attempt else name
            measured = self._measure(found, tried)
            if not isinstance(measured, str):
                measured = self._straightened(found, measured, result, tried)
                if not isinstance(measured, str):  # a retry looks for the pins where they stand now
                    found = replace(found, pin_tops_mm=measured.tops_mm(found.recipe), predicted=(False, False))
            if isinstance(measured, str):
                result.outcome = skipped(measured)
                break
            if not measured.fit.takes:
                result.outcome = skipped(_untakeable(measured.fit, result.pushes))
                break
            fit = measured.fit
            cleared = self._clear_grip(fit.grip, fit.finger_spacing_mm)
            if cleared is None:
                leaned = self._leaned_off_walls(found.recipe, measured)
                if leaned is None:
                    result.outcome = skipped(TOUCHES_WALL)
                    break
                fit, cleared = leaned
            hanging = self._hanging(found, measured, fit)
            if not hanging.hangs:
                result.outcome = skipped(hanging.why(self.config.file.holders))
                break
            grip = fit.grip
            result.grip_mm = grip.point_mm.tolist()
            self.fingers_to(fit.finger_spacing_mm)  # the axis moves while the arm approaches
            T_pallet_tcp, turn = cleared
            # finger 1 is at the tool's +x: pin A's finger, or B's (the opposite offset) when turned
            a_offset = np.asarray(fit.finger_error_mm) * (1.0 if turn[0, 0] > 0 else -1.0)
            result.planned_error_mm = (turn[:3, :3].T @ a_offset).tolist()
            if self.phase is not None:
                self.phase(PickPhase.GRIPPING, result, bool(turn[0, 0] < 0))
            above = T_pallet_tcp.copy()
            above[:3, 3] -= APPROACH_MM * grip.rotation[:, 2]  # back along the approach
            if not self.motion.off_walls(above):  # the fingers on their way would meet a wall there: set them first
                self.fingers.settle(fit.finger_spacing_mm)
            try:  # from the last close-up, which is over the wicket already, if the line keeps off the walls
                if not self.motion.line_clear(self.motion.tool_pose(), above):
                    raise Unreachable("no straight line from the close-up: a wall in the way or a wrist flip")
                self.motion.straight(above)
            except Unreachable:  # no straight line from there: by way of transit height
                self.motion.straight(self.motion.at_transit(self.motion.tool_pose()))
                self.motion.move_tool(self.motion.at_transit(above))
                self.motion.straight(above)
            self.fingers.settle(fit.finger_spacing_mm)
            self.motion.straight(T_pallet_tcp)
            result.grip_attempts = attempt + 1
            try:
                self.gripper.close()
            except GripError as error:
                log.warning("grip_not_verified", attempt=attempt + 1, error=str(error))
                self.gripper.open()  # let go of whatever one finger may hold
                self.motion.straight_through([above, self.motion.at_transit(above)])
                if attempt == retries:
                    raise
                continue
            result.release_spacing_mm = hanging.spacing_mm if self.fingers.axis is not None else None
            self.carrying = Carried(result, turn)  # from here a wicket to hang, not to pick
            if self.phase is not None:
                self.phase(PickPhase.CARRYING, result, None)
            self.motion.payload(found.recipe.payload_kg)  # the arm carries the wicket from here: its dynamics must know
            self.motion.straight_through([above, self.motion.at_transit(above)])
            break
        result.vision_s = self.station.vision_s - vision_before

    def deliver(self) -> PickResult:
        """Hang the carried wicket on the conveyor, long side out, once the line lets the tool in."""
        carried = self.carrying
        assert carried is not None, "deliver() without a wicket in the gripper"
        if not all(self.gripper.holding()):
            self.carrying = None
            if carried.released:  # let go on the holders just before the cell stopped: it hangs there
                self.motion.payload(0.0)
                self.zones.leave_conveyor()
                carried.result.outcome = DELIVERED
            else:  # it fell while the cell was held, or a person took it out
                carried.result.outcome = skipped("the wicket was lost from the gripper")
            carried.result.ended_s = time.monotonic()
            return carried.result
        place = (
            self.motion.T_pallet_base @ self.config.T_base_place @ carried.turn
        )  # turned grips hang turned: long side out
        over_place = place.copy()
        over_place[2, 3] += APPROACH_MM
        recipe = self.config.recipes.by_name(carried.result.recipe)
        assert recipe is not None, f"a wicket of a recipe the cell does not know: {carried.result.recipe}"
        release_mm = carried.result.release_spacing_mm or self.fingers.release_as_held()
        if release_mm is not None:
            self.fingers_to(release_mm)  # the held pins spread (or close) to the holders' spacing
        self.zones.enter_conveyor(recipe)
        try:
            self.motion.transit(
                self.config.T_base_pallet
                @ self.motion.at_transit(over_place)
                @ invert_transform(self.motion.T_flange_tcp)
            )
            self.motion.straight(over_place)
            if release_mm is not None:
                self.fingers.settle(release_mm)
            self.motion.straight(place)
            if self.phase is not None:
                self.phase(PickPhase.PLACING, carried.result, None)
            carried.released = True
            self.gripper.open()
            self.motion.payload(0.0)
            clear = over_place.copy()  # the next joint move may sag below its ends: start it well above the hooks
            clear[2, 3] += CONVEYOR_EXIT_MM
            self.motion.straight_through([over_place, self.motion.at_transit(clear)])
        except Unreachable as error:  # the place pose is the cell's, not the wicket's: the cell must hold
            raise CommandRefused("robot", f"placing on the conveyor: {error}") from error
        self.carrying = None  # only now: a stop on the way out leaves a released wicket to be counted delivered
        self.zones.leave_conveyor()
        carried.result.outcome, carried.result.ended_s = DELIVERED, time.monotonic()
        return carried.result

    def carry(self, result: PickResult, turned: bool) -> None:
        """A wicket found in the gripper at start-up whose pick the journal knows: hung on the next Execute."""
        self.carrying = Carried(result, np.diag([-1.0, -1.0, 1.0, 1.0]) if turned else np.eye(4))
        recipe = self.config.recipes.by_name(result.recipe)
        self.motion.payload(recipe.payload_kg if recipe is not None else 0.0)

    def carry_nothing(self) -> None:
        """The payload of the gripper alone (at Reset: the arm may have been left set for a wicket)."""
        self.motion.payload(0.0)

    def _clear_grip(self, grip: CommonGrip, spacing_mm: float) -> tuple[Array, Array] | None:
        """The grip pose, or the same turned half round its approach (the fingers are alike), that keeps
        the tool off the walls at the grip and on the way in, the fingers at `spacing_mm` (where the axis
        stands before they go down: on the way there they may stand wider, and then the axis is waited
        for), with the turn (4 x 4) the place pose must take too; None if neither does."""
        for turn in (np.eye(4), np.diag([-1.0, -1.0, 1.0, 1.0])):
            pose = np.eye(4)
            pose[:3, :3], pose[:3, 3] = grip.rotation @ turn[:3, :3], grip.point_mm
            above = pose.copy()
            above[:3, 3] -= APPROACH_MM * pose[:3, 2]
            if all(self.motion.off_walls(p, (spacing_mm, spacing_mm)) for p in (pose, above)):
                return pose, turn
        return None
