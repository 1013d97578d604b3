"""Where the gripper's fingers stand: fixed, at each wicket type's spacing (a gripper set up for the type
at changeover), or set for each grip by a pitch axis (docs/pitch-axis.md), which moves while the arm
does. The motion keeps the fingers off the walls wherever they may stand: at their spacing, or anywhere
between where the axis was and where it goes while it moves."""

from __future__ import annotations

import structlog

from cell.motion import Motion
from drivers.axis_interface import DriveState
from drivers.pitch_axis import AxisNotHomed, PitchAxis
from vision.recipes import Recipe

log = structlog.get_logger("cell.fingers")
ARRIVED_MM = 0.5  # the axis at rest this near its goal has got there (it stops on its set-point to 0.01 mm)


class Fingers:
    def __init__(
        self,
        motion: Motion,
        axis: PitchAxis | None,
        travel_mm: tuple[float, float] | None,
    ) -> None:
        self.motion = motion
        self.axis = axis
        self.travel_mm = travel_mm
        self._goal_mm: float | None = None  # where the axis was last sent

    def ready(self, holding: bool = False) -> None:
        """At Reset, Unhold and Clear: the axis enabled (a fault acknowledged: the command is the operator's),
        and homed once. Homing runs the carriage to its end of travel: with a wicket `holding` in the
        fingers it would tear the pins apart or together, so an axis that lost its position then is
        refused, for a person to take the wicket out first."""
        if self.axis is None:
            return
        if self.axis.status().state in (DriveState.FAULT, DriveState.FAULT_REACTION_ACTIVE):
            self.axis.reset()
        else:
            self.axis.enable()
        if not self.axis.homed:
            if holding:
                raise AxisNotHomed(
                    self.axis.device,
                    "lost its position with a wicket in the fingers: homing would tear the pins; take the wicket "
                    "out with the gripper's manual valve, then Reset homes the axis",
                )
            self.axis.home()
        here = self.axis.status().position_mm
        self.motion.finger_span_mm = (here, here)

    def planned(self, recipe: Recipe) -> float | tuple[float, float]:
        """What a grip may plan with: the type's fixed spacing, or the axis' travel."""
        if self.axis is None or self.travel_mm is None:
            return recipe.type_spacing_mm
        return self.travel_mm

    def fixed_for(self, recipe: Recipe) -> None:
        """Before the close-ups of a wicket: fixed fingers stand at its type's spacing (set at changeover);
        a pitch axis is sent there by `start`."""
        if self.axis is None:
            self.motion.finger_span_mm = (recipe.type_spacing_mm, recipe.type_spacing_mm)

    def _span_to(self, spacing_mm: float) -> tuple[float, float]:
        """Where the fingers may stand while the axis moves from where it may be now to this spacing."""
        narrow, wide = self.motion.finger_span_mm
        return min(narrow, spacing_mm), max(wide, spacing_mm)

    def spreads_into_wall(self, spacing_mm: float) -> bool:
        """Whether the fingers, on their way to this spacing, would meet a wall where the tool stands (down at
        a close-up, wider fingers reach into it)."""
        if self.axis is None:
            return False
        span = self._span_to(spacing_mm)
        return span != self.motion.finger_span_mm and not self.motion.off_walls(self.motion.tool_pose(), span)

    def release_as_held(self) -> float | None:
        """Where the release sets held pins whose release was not planned (a restart found them in the
        fingers before the plan was written): where they are, so that they turn no farther (None: fixed)."""
        return None if self.axis is None else self.axis.status().position_mm

    def start(self, spacing_mm: float) -> None:
        """Send the axis to this spacing; until it stands there the fingers may be anywhere on the way."""
        if self.axis is None:
            return
        span = self._span_to(spacing_mm)
        self.axis.start_move(spacing_mm)
        self._goal_mm = spacing_mm
        log.info("fingers_moving", to_mm=round(spacing_mm, 1))
        self.motion.finger_span_mm = span

    def settle(self, spacing_mm: float) -> None:
        """Wait until the axis stands at this spacing (before the fingers reach the pins or the holders)."""
        if self.axis is None:
            return
        self.axis.wait_until_there(spacing_mm)
        self.motion.finger_span_mm = (spacing_mm, spacing_mm)

    def narrow_if_arrived(self) -> None:
        """Before a pose is planned: an axis that has got where it was sent narrows the span to its spacing
        again (one read of the drive), so that a move long done does not keep the tool from poses near a wall."""
        if self.axis is None or self._goal_mm is None or self.motion.finger_span_mm == (self._goal_mm, self._goal_mm):
            return
        status = self.axis.status()
        if not status.moving and abs(status.position_mm - self._goal_mm) <= ARRIVED_MM:
            self.motion.finger_span_mm = (self._goal_mm, self._goal_mm)
