"""Pushing a leaning pin upright with a finger before the grip (docs/straightening.md).

The fingers take both pins at once only if the pins' axes stand within the axis tolerance of one
approach; two pins leaning apart cannot be taken so. A pin turns about its foot, under the stack: the
cell brings one finger down beside the pin on the side it leans to, the tool tilted so that the other
finger stays above the bags, and pushes it over past upright by what it will give back when let go
(the springback an integrator measured), then backs off; the close-up measures it again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import structlog

from cell.config import CellConfig
from cell.motion import Motion
from vision.geometry import Array, closest_points, make_transform, turned_toward, unit
from vision.recipes import PinSpec

log = structlog.get_logger("cell.straighten")
UP = np.array([0.0, 0.0, 1.0])
MIN_TILT_DEG = 2.0  # a pin this near upright is not pushed: a push would not bring it nearer
MAX_TOOL_TILT_DEG = 40.0  # the tool tilted at most this much to lift the other finger
SHAFT_BELOW_GRIP_MM = 20.0  # the shaft a finger may meet: from this far below the gripping point up to the head
DESCENT_MM = 120.0  # the finger comes straight down beside the pin from this high over where it pushes
START_STEP_MM, END_STEP_MM = 2.0, 0.5  # the finger's start and end are searched at these steps
TOO_STEEP = "more than straightening.max_tilt_deg"  # how the reason for a pin too steep to push reads
SEARCH_MM = 200.0  # and no farther than this from the pin


@dataclass(frozen=True)
class PushPlan:
    """One push: the tool (pallet frame TCP poses) above the start, down at the start beside the pin, at the
    end of the push; and where the pin's top should stand once it has sprung back."""

    pin: int  # 0: pin A, 1: pin B
    tilt_deg: float
    spacing_mm: float  # where the fingers stand for it
    foot_mm: Array  # where the pin turns, and how far its top is from there
    reach_mm: float
    above: Array
    start: Array
    end: Array
    expected_top_mm: Array

    @property
    def poses(self) -> tuple[Array, ...]:
        """Every pose of its way: above, down beside the pin, the push's end."""
        return self.above, self.start, self.end

    @property
    def path(self) -> tuple[Array, ...]:
        """Its way: down, the push, back off the same way, up."""
        return self.above, self.start, self.end, self.start, self.above


@dataclass(frozen=True)
class LeaningPin:
    """A measured pin: its gripping point and axis (pallet frame), the stack's surface it stands in."""

    grip_mm: Array
    axis: Array
    surface_z_mm: float

    def foot(self, spec: PinSpec, pivot_mm: float) -> tuple[Array, float]:
        """Where the pin turns when a finger moves it, on its axis `pivot_mm` below the stack's surface (its
        foot in the base plate), and how far its top stands from there."""
        axis = unit(self.axis)
        top = self.grip_mm + spec.grip_offset_mm * axis
        reach = (float(top[2]) - self.surface_z_mm + pivot_mm) / float(axis[2])
        return top - reach * axis, reach


def pivot_mm(config: CellConfig) -> float:
    """How far below a stack's surface its pins turn (straightening.pivot_below_surface_mm, else a layer's
    height: their feet in the base plate)."""
    return config.file.straightening.pivot_below_surface_mm or config.file.pallet.layer_height_mm or 0.0


def plan_push(
    index: int,
    pin: LeaningPin,
    spec: PinSpec,
    spacing_mm: float,
    config: CellConfig,
    finger: int = 1,
) -> PushPlan | str:
    """The push that stands this pin upright once it has sprung back, or why there is none. The fingers
    line up along the push in the plane the pin turns in, the other one ahead of the pushing one
    (`finger`, 1 at the tool's +x or 2) and higher: the pushing finger leans back from the pin, its tip
    under the shaft, and presses it only in that plane. (Behind it, the pushing finger would lean over
    the pin and meet its head first, and a round finger on a round head rolls off it.) Finger 2
    pushing is the same push with the tool turned half round: another wrist, another reach."""
    s = config.file.straightening
    g = config.file.gripper
    axis = unit(pin.axis)
    tilt_deg = math.degrees(math.acos(min(1.0, float(axis[2]))))
    if tilt_deg < MIN_TILT_DEG:
        return f"the pin leans {tilt_deg:.1f} deg: nothing to push"
    if tilt_deg > s.max_tilt_deg:
        return f"the pin leans {tilt_deg:.0f} deg, {TOO_STEEP} ({s.max_tilt_deg:g})"
    foot, reach = pin.foot(spec, pivot_mm(config))
    lean = unit(axis - float(axis[2]) * UP)  # the way its top leans: the finger pushes from there
    over = math.radians(tilt_deg) * s.springback / (1.0 - s.springback)  # past upright by what it gives back
    pushed = math.cos(over) * UP - math.sin(over) * lean
    lift = math.asin(min(s.lift_mm / spacing_mm, math.sin(math.radians(MAX_TOOL_TILT_DEG))))
    side = 1.0 if finger == 1 else -1.0  # where the pushing finger stands on the tool's x
    other = -lean * math.cos(lift) + math.sin(lift) * UP  # from the pushing finger to the other, ahead
    x = -side * other
    z = unit(-UP + float(UP @ x) * x)  # down the fingers
    rotation = np.column_stack([x, np.cross(z, x), z])
    finger_mm = float(g.T_flange_tcp[2][3]) - g.finger_root_mm
    # Under the leaning pin's gripping point, and the upright one's: a steep pin's head lies low, and the
    # finger must come from under it, not over it.
    tip_z = float(foot[2]) + (reach - spec.grip_offset_mm) * min(math.cos(over), float(axis[2]))
    on_line = foot + (tip_z - float(foot[2])) / float(axis[2]) * axis  # the leaning pin's axis at that height

    def clearance(tip: Array, pin_axis: Array) -> float:
        return _clearance(tip, tip - finger_mm * z, foot, reach, pin_axis, spec) - g.finger_radius_mm

    def tip_at(offset_mm: float) -> Array:
        return np.array([*(on_line[:2] + offset_mm * lean[:2]), tip_z])

    start_mm = next(
        (
            d
            for d in np.arange(0.0, SEARCH_MM, START_STEP_MM)
            if all(clearance(tip_at(d) + h * UP, axis) >= s.clearance_mm for h in np.linspace(0.0, DESCENT_MM, 9))
        ),
        None,
    )
    if start_mm is None:
        return "no way down beside the pin keeps the finger off it"
    end_mm = next(
        (d for d in np.arange(start_mm, -SEARCH_MM, -END_STEP_MM) if clearance(tip_at(d), pushed) <= 0.0), None
    )
    if end_mm is None:
        return "the finger would not reach the pin"
    springs_back = turned_toward(pushed, axis, s.springback)

    def tool_at(tip: Array) -> Array:
        return make_transform(rotation, tip - side * spacing_mm / 2 * x)

    start = tool_at(tip_at(start_mm))
    above = tool_at(tip_at(start_mm) + DESCENT_MM * UP)
    return PushPlan(
        index, tilt_deg, spacing_mm, foot, reach, above, start, tool_at(tip_at(end_mm)), foot + reach * springs_back
    )


def _clearance(root: Array, tip: Array, foot: Array, reach: float, axis: Array, spec: PinSpec) -> float:
    """How far the finger's line (root to tip) stands off the pin's shaft and head, less their radii."""
    top = foot + reach * axis
    grip = top - spec.grip_offset_mm * axis
    head_low = top - spec.head_thickness_mm * axis
    parts = (
        (grip - SHAFT_BELOW_GRIP_MM * axis, head_low, spec.shaft_diameter_mm / 2),
        (head_low, top, spec.top_diameter_mm / 2),
    )
    return min(float(np.linalg.norm(np.subtract(*closest_points(root, tip, a, b)))) - radius for a, b, radius in parts)


class Straightener:
    """The pushes of one cycle, on its motion."""

    def __init__(self, config: CellConfig, motion: Motion) -> None:
        self.config = config
        self.motion = motion

    def push(self, plan: PushPlan) -> None:
        """Above the start, straight down beside the pin, the push, back off, and up again. Only the push is
        slow (a finger that meets the pin fast would knock it rather than turn it); backing off, the finger
        leaves a pin that springs back by its own stiffness, whatever the finger's speed."""
        s = self.config.file.straightening
        log.info(
            "pushing_pin",
            pin="AB"[plan.pin],
            tilt_deg=round(plan.tilt_deg, 1),
            spacing_mm=round(plan.spacing_mm, 1),
            expected_top_mm=np.round(plan.expected_top_mm, 1).tolist(),
        )
        above, start, end, back, up = plan.path
        if not self.motion.line_clear(self.motion.tool_pose(), above):
            self.motion.straight(self.motion.at_transit(self.motion.tool_pose()))
            self.motion.move_tool(self.motion.at_transit(above))
        self.motion.straight(above)
        self.motion.straight(start)
        self.motion.straight(end, s.push_speed_mm_s)
        self.motion.straight_through([back, up])
