"""The tool's and the arm's bodies as the twin checks them for touches: capsules (a segment and a radius,
the part's half width) against boxes (the pallet walls, the conveyor, the wicket stacks).

A capsule touches a box when any point of its segment comes nearer the box than its radius. The world
sweeps these bodies along every controller cycle of a move (simulators/cell/world.py, `sweep`), so a
fast move cannot jump through a 30 mm wall between two checks. Sizes: docs/simulator.md, "Tool shape".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vision.geometry import Array

SEGMENT_STEP_MM = 5.0  # a capsule's segment is checked at points this far apart at most


@dataclass(frozen=True)
class Capsule:
    """A body part: the segment from `a` to `b` (mm, in its frame) and its radius."""

    name: str
    a: tuple[float, float, float]
    b: tuple[float, float, float]
    radius_mm: float
    near_wickets: bool = True  # False for the fingers: they go down among the pins by design


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in the pallet frame, mm."""

    low: tuple[float, float, float]
    high: tuple[float, float, float]

    def contains(self, point: Array) -> bool:
        return bool(np.all(np.asarray(point) >= self.low) and np.all(np.asarray(point) <= self.high))


def segment_points(a: Array, b: Array) -> Array:
    """Points along each segment a[k] -> b[k] (k x 3 each), at most SEGMENT_STEP_MM apart: (k, n, 3)."""
    length = float(np.max(np.linalg.norm(b - a, axis=-1))) if len(a) else 0.0
    n = max(2, int(np.ceil(length / SEGMENT_STEP_MM)) + 1)
    shares = np.linspace(0.0, 1.0, n)[None, :, None]
    return a[:, None, :] + shares * (b - a)[:, None, :]


def distance_to_box(points: Array, box: Box) -> Array:
    """The distance of each point (..., 3) to the box (0 inside it)."""
    below = np.asarray(box.low) - points
    above = points - np.asarray(box.high)
    return np.linalg.norm(np.maximum(np.maximum(below, above), 0.0), axis=-1)


def first_touch(segments: dict[str, tuple[Array, Array, float, bool]], boxes: dict[str, Box], wickets: dict[str, Box]):
    """The first (sample, part, obstacle) where a capsule swept over the samples touches a box, or None.

    `segments` maps a part to its segment ends at every sample (k x 3 each), its radius and whether it
    must keep clear of the wicket stacks."""
    first: tuple[int, str, str] | None = None
    for part, (a, b, radius, near_wickets) in segments.items():
        points = segment_points(a, b)
        obstacles = {**boxes, **wickets} if near_wickets else boxes
        for obstacle, box in obstacles.items():
            touching = np.any(distance_to_box(points, box) < radius, axis=1)
            if touching.any():
                k = int(np.argmax(touching))
                if first is None or k < first[0]:
                    first = (k, part, obstacle)
    return first
