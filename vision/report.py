"""Results as plain JSON-ready dictionaries: the contract of `wicket-cell vision ... --json`."""

from __future__ import annotations

from typing import Any

import numpy as np

from vision.conic import Ellipse
from vision.pins import PinMeasurement
from vision.wickets import IncompleteWicket, Wicket, WicketSearch


def _vec(values: np.ndarray) -> list[float]:
    return [round(float(v), 4) for v in values]


def ellipse_dict(ellipse: Ellipse) -> dict[str, Any]:
    return {
        "center": [round(float(c), 3) for c in ellipse.center],
        "axes": [round(float(a), 3) for a in ellipse.axes],
        "angle_deg": round(float(ellipse.angle_deg), 3),
    }


def pin_dict(pin: PinMeasurement) -> dict[str, Any]:
    return {
        "top_center_mm": _vec(pin.top_center_mm),
        "axis": [round(float(v), 6) for v in pin.axis],
        "theta_deg": round(pin.theta_deg, 3),
        "grip_point_mm": _vec(pin.grip_point_mm),
        "ellipse_px": ellipse_dict(pin.ellipse_px),
        "edge_points": pin.edge_points,
        "outline_residual_px": round(pin.residual_px, 3),
    }


def wicket_dict(wicket: Wicket) -> dict[str, Any]:
    grip = wicket.grip
    return {
        "recipe": wicket.recipe.name,
        "marker_id": wicket.marker.marker_id,
        "marker_center_mm": _vec(wicket.marker.center_mm),
        "marker_yaw_deg": round(wicket.marker.yaw_deg, 3),
        "pins": [pin_dict(p) for p in wicket.pins],
        "grip": {
            "point_mm": _vec(grip.point_mm),
            "rotation": [[round(float(v), 6) for v in row] for row in grip.rotation],
            "euler_zyx_deg": [round(v, 3) for v in grip.euler_zyx_deg],
            "spacing_mm": round(grip.spacing_mm, 3),
            "axes_apart_deg": round(grip.axes_apart_deg, 3),
        },
    }


def incomplete_dict(item: IncompleteWicket) -> dict[str, Any]:
    recipe = item.marker.recipe
    return {
        "recipe": recipe.name if recipe is not None else None,
        "marker_id": item.marker.marker_id,
        "marker_center_mm": _vec(item.marker.center_mm),
        "reason": item.reason,
        "pins": [pin_dict(p) if p is not None else None for p in item.pins],
    }


def search_dict(search: WicketSearch) -> dict[str, Any]:
    return {
        "wickets": [wicket_dict(w) for w in search.wickets],
        "incomplete": [incomplete_dict(i) for i in search.incomplete],
    }
