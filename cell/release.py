"""How a wicket taken from the pallet will hang on the conveyor's holders, planned before the grip.

Held in the fingers, each pin keeps the lean it had, in the tool, when the fingers closed; where a pitch
axis then moves the fingers, each pin turns about its foot in the wicket's base plate (as a push turns
it, cell/straighten.py), its top swinging farther than its gripping point. The release spacing is the
one that keeps both pins' tops on their hooks and both pins near enough upright for them to slide on
(config `holders`), and a wicket no spacing hangs so is not taken: it is left on the pallet with its
reason rather than dropped beside the line.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cell.config import Holders
from cell.straighten import LeaningPin
from vision.geometry import Array
from vision.recipes import PinSpec

SPACING_STEP_MM = 0.5  # the release spacings tried over the axis' travel


WOULD_NOT_HANG = "it would not hang on the conveyor"  # how a release plan's refusal begins


@dataclass(frozen=True)
class Hanging:
    """The release planned: where the fingers stand, and how each pin (A, B) will stand on its hook."""

    spacing_mm: float
    tilts_deg: tuple[float, float]  # from upright
    beside_mm: tuple[float, float]  # the top from its hook, across
    height_mm: tuple[float, float]  # the top above (+) or below its hook
    share: float  # of what the holders take, less the margins, that the worse pin needs: over 1, it will not hang

    @property
    def hangs(self) -> bool:
        return self.share <= 1.0

    def _worst(self, holders: Holders) -> tuple[int, int]:
        """The pin (0: A, 1: B) and the measure (0: tilt, 1: beside, 2: height) nearest its limit."""
        limits = holders.planned_limits
        return max(
            ((k, m) for k in range(2) for m in range(3)),
            key=lambda km: abs((self.tilts_deg, self.beside_mm, self.height_mm)[km[1]][km[0]]) / limits[km[1]],
        )

    def leans_too_far(self, holders: Holders) -> bool:
        """Whether what keeps it off the hooks is a pin's lean (a push upright before the grip helps)."""
        return not self.hangs and self._worst(holders)[1] == 0

    def why(self, holders: Holders) -> str:
        """Why the wicket would not hang: the worse pin, and what of it the holders would not take."""
        k, measure = self._worst(holders)
        said = (
            f"lean {self.tilts_deg[k]:.0f} deg from upright (the holders take {holders.max_tilt_deg:g}, "
            f"{holders.margin_deg:g} kept for the measurement)",
            f"stand {self.beside_mm[k]:.1f} mm beside its hook (the holders take {holders.capture_mm:g}, "
            f"{holders.margin_mm:g} kept)",
            f"stand {self.height_mm[k]:+.1f} mm off its hook's height (the holders take {holders.height_mm:g}, "
            f"{holders.margin_mm:g} kept)",
        )[measure]
        return f"{WOULD_NOT_HANG}: at the best release spacing, {self.spacing_mm:.1f} mm, pin {'AB'[k]} would {said}"


def plan_hanging(
    pins: tuple[LeaningPin, LeaningPin],
    spec: PinSpec,
    pivot_mm: float,
    T_pallet_grip: Array,
    grip_spacing_mm: float,
    travel_mm: tuple[float, float] | None,
    hook_spacing_mm: float,
    up_in_tool: Array,
    holders: Holders,
) -> Hanging:
    """The release spacing that hangs the wicket best (fixed fingers: the grip's), and how its pins stand.

    `T_pallet_grip`: the grip's frame (the gripping points' midpoint, x toward pin A, z down the pins).
    `up_in_tool`: the pallet's up in the tool frame at the release. The hooks stand at +-hook_spacing/2
    along the tool's x (the finger at +x hangs its pin on the hook at +x), where an upright pin gripped
    at its gripping point has its top."""
    rotation, origin = np.asarray(T_pallet_grip, float)[:3, :3], np.asarray(T_pallet_grip, float)[:3, 3]
    up = np.asarray(up_in_tool, float) / np.linalg.norm(up_in_tool)
    spacings = (
        np.array([grip_spacing_mm])
        if travel_mm is None
        else np.arange(travel_mm[0], travel_mm[1] + SPACING_STEP_MM / 2, SPACING_STEP_MM)
    )
    tilts, besides, heights = [], [], []
    for pin in pins:
        foot_pallet, reach = pin.foot(spec, pivot_mm)
        foot = rotation.T @ (foot_pallet - origin)
        grip_point = rotation.T @ (np.asarray(pin.grip_mm, float) - origin)
        side = 1.0 if grip_point[0] >= 0.0 else -1.0
        moved = grip_point + np.outer(side * (spacings - grip_spacing_mm) / 2.0, [1.0, 0.0, 0.0])
        axes = moved - foot
        axes /= np.linalg.norm(axes, axis=1, keepdims=True)
        tops = foot + reach * axes
        hook = side * hook_spacing_mm / 2.0 * np.array([1.0, 0.0, 0.0]) + spec.grip_offset_mm * up
        off = tops - hook
        height = off @ up
        tilts.append(np.degrees(np.arccos(np.clip(axes @ up, -1.0, 1.0))))
        besides.append(np.linalg.norm(off - np.outer(height, up), axis=1))
        heights.append(height)
    tilt_limit, across_limit, height_limit = holders.planned_limits
    shares = np.max(
        [
            *(t / tilt_limit for t in tilts),
            *(b / across_limit for b in besides),
            *(np.abs(h) / height_limit for h in heights),
        ],
        axis=0,
    )
    best = int(np.argmin(shares))
    return Hanging(
        float(spacings[best]),
        (float(tilts[0][best]), float(tilts[1][best])),
        (float(besides[0][best]), float(besides[1][best])),
        (float(heights[0][best]), float(heights[1][best])),
        float(shares[best]),
    )
