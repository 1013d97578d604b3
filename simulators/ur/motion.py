"""Trapezoidal motion profiles of the UR controller's moveJ (joint space) and moveL (tool space).

A move accelerates at `a` up to `v`, cruises, and decelerates at `a`; a short move that cannot reach
`v` is a triangle. moveJ moves all joints in step, timed by the joint that travels farthest (with
the speed and acceleration in rad/s and rad/s^2, as URScript's movej); moveL moves the tool along a
straight line with its orientation turned about one axis in step, timed by the translation (speed
in m/s), or by the rotation (in rad/s) when the tool only turns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vision.geometry import Array, axis_angle_matrix


@dataclass(frozen=True)
class Trapezoid:
    distance: float
    speed: float  # reached cruising speed (below the commanded one for a triangle)
    acceleration: float

    @staticmethod
    def plan(distance: float, speed: float, acceleration: float) -> Trapezoid:
        if speed <= 0 or acceleration <= 0:
            raise ValueError("speed and acceleration must be positive")
        distance = abs(distance)
        peak = min(speed, math.sqrt(distance * acceleration))  # a triangle when v^2 / a > distance
        return Trapezoid(distance, peak, acceleration)

    @property
    def duration(self) -> float:
        if self.distance == 0:
            return 0.0
        ramp = self.speed / self.acceleration
        return 2 * ramp + (self.distance - self.speed * ramp) / self.speed

    def covered(self, t: float) -> float:
        """Distance covered after t seconds."""
        if t >= self.duration:
            return self.distance
        if t <= 0:
            return 0.0
        ramp = self.speed / self.acceleration
        if t < ramp:
            return 0.5 * self.acceleration * t * t
        if t <= self.duration - ramp:
            return 0.5 * self.speed * ramp + self.speed * (t - ramp)
        left = self.duration - t
        return self.distance - 0.5 * self.acceleration * left * left

    def velocity(self, t: float) -> float:
        """Speed along the path after t seconds."""
        if t <= 0 or t >= self.duration:
            return 0.0
        return min(self.speed, self.acceleration * t, self.acceleration * (self.duration - t))

    def fraction(self, t: float) -> float:
        """Share of the distance covered after t seconds, 0 to 1."""
        return 1.0 if self.distance == 0 else self.covered(t) / self.distance


class _Profiled:
    """Timing of a move along its path: what moveJ and moveL share; the subclass has `profile` and `along`."""

    profile: Trapezoid

    @property
    def duration(self) -> float:
        return self.profile.duration

    def fraction(self, t: float) -> float:
        return self.profile.fraction(t)

    def at(self, t: float) -> Array:
        return self.along(self.fraction(t))  # type: ignore[attr-defined]


@dataclass(frozen=True)
class JointMove(_Profiled):
    start: Array
    target: Array
    profile: Trapezoid

    @staticmethod
    def plan(start: Array, target: Array, speed: float, acceleration: float) -> JointMove:
        start, target = np.asarray(start, dtype=float), np.asarray(target, dtype=float)
        return JointMove(start, target, Trapezoid.plan(float(np.max(np.abs(target - start))), speed, acceleration))

    def along(self, s: float) -> Array:
        """Joints at the share s (0 to 1) of the way."""
        return self.start + (self.target - self.start) * s


@dataclass(frozen=True)
class LinearMove(_Profiled):
    start: Array  # 4 x 4 tool pose, metres
    target: Array
    axis: Array  # of the turn from the start's orientation to the target's
    angle: float
    profile: Trapezoid

    @staticmethod
    def plan(start: Array, target: Array, speed: float, acceleration: float) -> LinearMove:
        start, target = np.asarray(start, dtype=float), np.asarray(target, dtype=float)
        turn = start[:3, :3].T @ target[:3, :3]
        angle = math.acos(max(-1.0, min(1.0, (float(np.trace(turn)) - 1) / 2)))
        axis = np.array([turn[2, 1] - turn[1, 2], turn[0, 2] - turn[2, 0], turn[1, 0] - turn[0, 1]])
        if np.linalg.norm(axis) < 1e-12:
            axis = np.array([0.0, 0.0, 1.0])
        translation = float(np.linalg.norm(target[:3, 3] - start[:3, 3]))
        distance = translation if translation > 1e-9 else angle
        return LinearMove(
            start, target, axis / np.linalg.norm(axis), angle, Trapezoid.plan(distance, speed, acceleration)
        )

    def along(self, s: float) -> Array:
        """Tool pose at the share s (0 to 1) of the way."""
        pose = np.eye(4)
        pose[:3, 3] = self.start[:3, 3] + s * (self.target[:3, 3] - self.start[:3, 3])
        pose[:3, :3] = self.start[:3, :3] @ axis_angle_matrix(self.axis, s * self.angle)
        return pose


@dataclass(frozen=True)
class Braking:
    """A move cut short: from the path speed at `since` it decelerates at `deceleration` to rest."""

    move: JointMove | LinearMove
    since: float  # seconds into the move when braking began
    deceleration: float

    @property
    def duration(self) -> float:
        """Seconds from the move's start until it is at rest."""
        speed = self.move.profile.velocity(self.since)
        left = self.move.profile.distance - self.move.profile.covered(self.since)
        return self.since + min(speed / self.deceleration, self._time_to_cover(speed, left))

    def _time_to_cover(self, speed: float, left: float) -> float:
        if speed <= 0:
            return 0.0
        if speed * speed / (2 * self.deceleration) <= left:
            return speed / self.deceleration
        return (speed - math.sqrt(max(speed * speed - 2 * self.deceleration * left, 0.0))) / self.deceleration

    def fraction(self, t: float) -> float:
        profile = self.move.profile
        if profile.distance == 0:
            return 1.0
        if t <= self.since:
            return profile.fraction(t)
        speed = profile.velocity(self.since)
        tau = min(t, self.duration) - self.since
        covered = profile.covered(self.since) + speed * tau - 0.5 * self.deceleration * tau * tau
        return min(covered, profile.distance) / profile.distance
