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

SEGMENT_STEP_MM = 5.0  # a capsule's segment is checked at points this far apart at most, or a quarter of its
# radius if that is more: between two points the capsule's surface then dips by under 1 % of its radius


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


def segment_points(a: Array, b: Array, step_mm: float = SEGMENT_STEP_MM) -> Array:
    """Points along each segment a[k] -> b[k] (k x 3 each), at most `step_mm` apart: (k, n, 3)."""
    length = float(np.max(np.linalg.norm(b - a, axis=-1))) if len(a) else 0.0
    n = max(2, int(np.ceil(length / step_mm)) + 1)
    shares = np.linspace(0.0, 1.0, n)[None, :, None]
    return a[:, None, :] + shares * (b - a)[:, None, :]


CHUNK = 128  # poses checked at once: bounds the memory of one check (poses x points x boxes)


def first_touch(
    segments: dict[str, tuple[Array, Array, float, bool]], boxes: dict[str, Box], wickets: dict[str, Box]
) -> tuple[int, str, str] | None:
    """The first (pose, part, obstacle) at which a capsule touches a box, or None.

    `segments` maps a part to its segment ends at each of k poses (k x 3 each), its radius and whether
    it must keep clear of the wicket stacks; all parts, points and boxes are checked at once."""
    names = list(segments)
    obstacles = {**boxes, **wickets}
    if not names or not obstacles:
        return None
    points, part_of = [], []
    for i, name in enumerate(names):
        a, b, _, _ = segments[name]
        part_radius = segments[name][2]
        along = segment_points(
            np.asarray(a, dtype=float), np.asarray(b, dtype=float), max(SEGMENT_STEP_MM, part_radius / 4)
        )
        points.append(along)
        part_of += [i] * along.shape[1]
    every = np.concatenate(points, axis=1)  # k x m x 3
    part_of_point = np.array(part_of)
    radius = np.array([segments[n][2] for n in names])[part_of_point]  # m
    low = np.array([box.low for box in obstacles.values()])  # b x 3
    high = np.array([box.high for box in obstacles.values()])
    is_wicket = np.array([name in wickets for name in obstacles])
    near = np.array([segments[n][3] for n in names])[part_of_point]
    allowed = near[:, None] | ~is_wicket[None, :]  # m x b
    reach = float(radius.max())
    for first in range(0, every.shape[0], CHUNK):
        chunk = every[first : first + CHUNK, :, None, :]  # c x m x 1 x 3
        near_boxes = np.all(
            (low <= chunk.max(axis=(0, 1, 2)) + reach) & (high >= chunk.min(axis=(0, 1, 2)) - reach), axis=1
        )  # boxes within reach of any point of these poses: the others cannot be touched
        if not near_boxes.any():
            continue
        boxes_near = np.flatnonzero(near_boxes)
        outside = np.maximum(np.maximum(low[boxes_near] - chunk, chunk - high[boxes_near]), 0.0)  # c x m x b x 3
        touching = (np.einsum("cmbi,cmbi->cmb", outside, outside) < (radius**2)[None, :, None]) & allowed[:, boxes_near]
        hits = np.flatnonzero(touching.any(axis=(1, 2)))
        if hits.size:
            k = int(hits[0])
            m, b = np.argwhere(touching[k])[0]
            return first + k, names[part_of_point[m]], list(obstacles)[boxes_near[b]]
    return None
