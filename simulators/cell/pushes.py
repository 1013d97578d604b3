"""Pins pushed by a finger: how the twin's pins answer a finger that presses on them (docs/simulator.md,
"Pins pushed").

A pin is a stiff rod whose foot sits in the wicket's base plate under the stack of bags, a layer's height
below the stack's surface (the pivot of the pitch axis' model too). A finger that comes nearer a pin's
shaft or head than their two radii, without taking it into its jaw (a pin whose gripping point is ahead
of the finger's tip, or at it, and within the capture tolerance of the finger's line is in the jaw's
mouth, however it leans: a grip, not a push; whether the closing holds it is the grip's affair), turns
the pin about its foot until they just touch. When the finger leaves it, the pin springs back toward
where the push found it by a share of the bend: the base plate and the bags' holes take the rest as a
set. Now and then a pin takes no set at all (its foot is clamped by the stack) and springs all the way
back. The shares are drawn per push from the pallet's seed: the same seed, the same pins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from simulators.scene.world import Pallet, Pin, Wicket
from vision.geometry import Array, angle_between_rad, closest_points, turned_toward, unit

NEAR_MM = 110.0  # a pin's top farther than this from both fingers' tips (70 mm fingers) cannot be touched by them
SHAFT_BELOW_GRIP_MM = 20.0  # the shaft a finger can reach: from this far below the gripping point up to the head
JAW_DEPTH_MM = 5.0  # the jaw's mouth is at the finger's tip: a gripping point farther up beside the finger is not in it
LEFT_MM = 0.5  # a finger this far off the pin it pushed has let go of it
RESOLVE_PASSES = 3  # a contact is resolved in this many passes (a finger may touch the shaft and the head)
FOLLOW_STEPS = 12  # a pin springing back against a finger that draws back: where it touches, to 0.02 % of the way


@dataclass(frozen=True)
class PinResponse:
    """What an integrator measures by pushing twenty pins of real wickets upright and letting go: the share of
    the bend each gives back (its mean and spread), and how often one takes no set at all."""

    springback_mean: float = 0.25
    springback_sd: float = 0.08
    no_set_rate: float = 0.05
    friction: float = 0.35  # between the finger and the pin's shaft or head


@dataclass
class _Pushed:
    """A pin a finger is pressing: where its foot is, its axis when the push began, the share of the bend
    it gives back (drawn when the push began), and where it comes to rest when the finger leaves it."""

    foot: Array
    reach_mm: float  # from the foot to the top
    axis_before: Array
    springback: float
    no_set: bool
    rest: Array
    bend_rad: float = 0.0  # the most it was bent


@dataclass
class PinPushes:
    response: PinResponse
    seed: tuple[int, int]  # the twin's seed, the pallet's number
    layer_height_mm: float
    capture_tolerance_mm: float
    finger_radius_mm: float
    pushed: dict[tuple[int, int], _Pushed] = field(default_factory=dict)  # (wicket, pin) -> its push under way
    _last_tips: list[Array] = field(default_factory=list)  # the fingers' tips at the last pose swept
    record: list[dict] = field(default_factory=list)  # each push ended: the truth's "pushes"

    def sweep(self, pallet: Pallet, gone: set[int], fingers: list[tuple[Array, Array]]) -> Pallet | None:
        """The pallet after the fingers' path (per finger, its root and tip at k poses, k x 3 each), the
        wickets `gone` (taken, held) left out: None when no pin was pushed or let go."""
        changed = False
        wickets = {w.index: w for w in pallet.wickets}
        moves = []  # each finger's tip from the pose before (a pure move of the tool: the whole finger's)
        for f, (_, tip) in enumerate(fingers):
            before = np.vstack([self._last_tips[f][None] if self._last_tips else tip[:1], tip[:-1]])
            moves.append(tip - before)
        self._last_tips = [tip[-1] for _, tip in fingers]
        for w in pallet.wickets:
            if w.index in gone:
                continue
            for k, pin in enumerate(w.pins):
                near = np.min([np.linalg.norm(tip - pin.top_center, axis=1) for _, tip in fingers], axis=0) <= NEAR_MM
                if (w.index, k) in self.pushed:
                    near[:] = True  # until it is let go
                for pose in np.flatnonzero(near):
                    moved = self._at_pose(
                        wickets[w.index],
                        k,
                        [(root[pose], tip[pose]) for root, tip in fingers],
                        [move[pose] for move in moves],
                    )
                    if moved is not None:
                        wickets[w.index], changed = moved, True
        if not changed:
            return None
        return replace(pallet, wickets=tuple(wickets[w.index] for w in pallet.wickets))

    def _at_pose(self, wicket: Wicket, k: int, fingers: list[tuple[Array, Array]], moves: list[Array]) -> Wicket | None:
        """The wicket with pin k pushed by these fingers (each moved by `moves` since the pose before), or
        following a finger that draws back, or let go; None if nothing changed."""
        pin, key = wicket.pins[k], (wicket.index, k)
        push = self.pushed.get(key)
        pressed = False
        for _ in range(RESOLVE_PASSES):
            (depth, point, normal), finger = self._deepest(pin, fingers)
            if depth <= 0.0:
                break
            push = push or self._begin(wicket, pin, key)
            way, distance = self._carried(pin, normal, moves[finger], depth)
            pin = _turned(pin, push, unit(point + distance * way - push.foot))  # the point is on the axis
            pressed = True
        if push is None:
            return None
        if pressed:
            bend = angle_between_rad(pin.axis, push.axis_before)
            if bend > push.bend_rad:  # the set follows the deepest bend
                push.bend_rad, push.rest = bend, turned_toward(pin.axis, push.axis_before, push.springback)
            return _with_pin(wicket, k, pin)
        free = _turned(pin, push, push.rest)
        if self._deepest(free, fingers)[0][0] < -LEFT_MM:
            return _with_pin(wicket, k, self._let_go(wicket, k, free, push))
        low, high = 0.0, 1.0  # springing back, it follows the finger as far as the finger lets it
        for _ in range(FOLLOW_STEPS):
            middle = (low + high) / 2
            touching = self._deepest(_turned(pin, push, turned_toward(pin.axis, push.rest, middle)), fingers)[0][0] > 0
            low, high = (low, middle) if touching else (middle, high)
        return _with_pin(wicket, k, _turned(pin, push, turned_toward(pin.axis, push.rest, low)))

    def _carried(self, pin: Pin, normal: Array, move: Array, depth: float) -> tuple[Array, float]:
        """Which way, and how far, the finger's press moves the pin's point it touches: with the finger, where
        friction holds the contact (the finger moves within the friction angle of the contact's normal), else
        straight out along the normal (it slides). Without friction a round finger on a round pin would roll
        the pin off sideways at the slightest misalignment."""
        across = move - float(move @ pin.axis) * pin.axis  # the pin's point can only move across the pin
        if np.linalg.norm(across) < 1e-9:
            return normal, depth
        way = unit(across)
        along = float(normal @ way)
        if along >= math.cos(math.atan(self.response.friction)):
            return way, depth / along
        return normal, depth

    def _deepest(self, pin: Pin, fingers: list[tuple[Array, Array]]) -> tuple[tuple[float, Array, Array], int]:
        """The deepest press of any finger on the pin (`_press`), and which finger's it is."""
        return max(((self._press(pin, root, tip), f) for f, (root, tip) in enumerate(fingers)), key=lambda p: p[0][0])

    def _press(self, pin: Pin, root: Array, tip: Array) -> tuple[float, Array, Array]:
        """How deep the finger presses into the pin (negative: how far it is off), the pin's point it presses
        and the way that point is pushed. A pin in the finger's jaw is not pressed."""
        grip = pin.grip_point
        shaft = (grip - SHAFT_BELOW_GRIP_MM * pin.axis, pin.top_center - pin.head_thickness_mm * pin.axis)
        along = unit(root - tip)
        up_the_finger = float((grip - tip) @ along)  # the gripping point ahead of the tip (< 0) or up beside it
        off_line = (grip - tip) - up_the_finger * along  # the pin's offset across the finger's line
        if up_the_finger <= JAW_DEPTH_MM and np.linalg.norm(off_line) <= self.capture_tolerance_mm:
            return -np.inf, grip, pin.axis  # in the jaw's mouth: it comes down round the pin, as a grip does
        best = (-np.inf, grip, pin.axis)
        for (a, b), radius in (
            (shaft, pin.shaft_diameter_mm / 2),
            ((shaft[1], pin.top_center), pin.top_diameter_mm / 2),
        ):
            on_finger, on_pin = closest_points(root, tip, a, b)
            apart = on_pin - on_finger
            distance = float(np.linalg.norm(apart))
            depth = self.finger_radius_mm + radius - distance
            if depth > best[0] and distance > 1e-9:
                best = (depth, on_pin, apart / distance)
        return best

    def _begin(self, wicket: Wicket, pin: Pin, key: tuple[int, int]) -> _Pushed:
        reach = wicket.pin_reach_mm(pin, self.layer_height_mm)
        pushes = sum(1 for r in self.record if (r["pallet"], r["wicket"], r["pin"]) == (self.seed[1], *key))
        rng = np.random.default_rng([*self.seed, *key, pushes])
        no_set = bool(rng.random() < self.response.no_set_rate)
        share = (
            1.0
            if no_set
            else float(np.clip(rng.normal(self.response.springback_mean, self.response.springback_sd), 0.0, 1.0))
        )
        push = _Pushed(pin.top_center - reach * pin.axis, reach, pin.axis.copy(), share, no_set, pin.axis.copy())
        self.pushed[key] = push
        return push

    def _let_go(self, wicket: Wicket, k: int, pin: Pin, push: _Pushed) -> Pin:
        """The pin come to rest where it sprang back to, and the push recorded."""
        del self.pushed[(wicket.index, k)]
        before = math.degrees(math.acos(min(1.0, float(push.axis_before[2]))))
        self.record.append(
            {
                "pallet": self.seed[1],
                "wicket": wicket.index,
                "pin": k,
                "tilt_before_deg": round(before, 2),
                "bend_deg": round(math.degrees(push.bend_rad), 2),
                "tilt_after_deg": round(pin.tilt_deg, 2),
                "springback": round(push.springback, 3),
                "no_set": push.no_set,
            }
        )
        return pin


def _turned(pin: Pin, push: _Pushed, axis: Array) -> Pin:
    """The pin turned about its foot to this axis (it stays whole: its top at the same reach)."""
    return replace(pin, top_center=push.foot + push.reach_mm * axis, axis=axis)


def _with_pin(wicket: Wicket, k: int, pin: Pin) -> Wicket:
    pins = (pin, wicket.pins[1]) if k == 0 else (wicket.pins[0], pin)
    return replace(wicket, pins=pins)
