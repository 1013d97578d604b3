"""Scenes the benchmarks and the tests share: a single pin with a chosen tilt, seen from a chosen pose."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from simulators.scene.world import Pallet, Wicket, clear_of_bag, make_pin
from vision.geometry import apply_transform, invert_transform, tilt_matrix


def with_pin_tilt(pallet: Pallet, wicket_index: int, side: int, tilt_deg: float, azimuth_rad: float) -> Pallet:
    """The pallet with one pin of one wicket re-tilted (in the pallet frame), its top left in place
    unless the tilted head would dip into the bag."""
    wickets = []
    for wicket in pallet.wickets:
        if wicket.index == wicket_index:
            pins = list(wicket.pins)
            old = pins[0 if side > 0 else 1]
            axis = tilt_matrix(math.radians(tilt_deg), azimuth_rad) @ np.array([0.0, 0.0, 1.0])
            to_local = invert_transform(wicket.T_pallet_marker)
            local_top = clear_of_bag(wicket.recipe, apply_transform(to_local, old.top_center), to_local[:3, :3] @ axis)
            pins[0 if side > 0 else 1] = make_pin(
                wicket.recipe, apply_transform(wicket.T_pallet_marker, local_top), axis
            )
            wicket = replace(wicket, pins=(pins[0], pins[1]))
        wickets.append(wicket)
    return replace(pallet, wickets=tuple(wickets))


def top_layer_wickets(pallet: Pallet) -> list[Wicket]:
    return [w for w in pallet.wickets if w.layer == pallet.top_layer]
