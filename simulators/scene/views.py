"""Standard camera poses over a pallet: the quadrant shots and close-ups over a pin."""

from __future__ import annotations

import numpy as np

from simulators.scene.world import Pallet
from vision.geometry import Array, look_at


def surface_height(pallet: Pallet) -> float:
    """z of the top layer's surface (pallet frame), for choosing capture heights."""
    tops = [w.marker_center[2] for w in pallet.wickets if w.layer == pallet.top_layer]
    return float(np.mean(tops)) if tops else 0.0


def quadrant_views(pallet: Pallet, distance_mm: float) -> list[Array]:
    """T_pallet_camera of the four shots, each over the centre of a quarter of the pallet, looking down."""
    x, y = pallet.inner_mm
    z = surface_height(pallet) + distance_mm
    centres = [(x / 4, y / 4), (3 * x / 4, y / 4), (x / 4, 3 * y / 4), (3 * x / 4, 3 * y / 4)]
    return [look_at([cx, cy, z], [cx, cy, z - distance_mm]) for cx, cy in centres]


def view_over(point: Array, distance_mm: float, offset_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> Array:
    """A camera looking straight down on `point` from `distance_mm` above, shifted by `offset_mm`."""
    p = np.asarray(point, dtype=float) + np.asarray(offset_mm, dtype=float)
    return look_at(p + [0.0, 0.0, distance_mm], p)


# The views of a teach: over the marker from the first distance, the camera shifted and raised or lowered
# between them so that the images are not all alike.
TEACH_OFFSETS_MM = ((0.0, 0.0, 0.0), (70.0, -50.0, 40.0), (-60.0, 60.0, -50.0))


def teach_views(point: Array, distance_mm: float) -> list[Array]:
    """T_pallet_camera of the teach's three views over `point`."""
    return [view_over(point, distance_mm, offset) for offset in TEACH_OFFSETS_MM]
