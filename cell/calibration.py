"""The start-up check of the calibration: the cell looks at its reference marker and compares where
the camera and the hand-eye transform put it with where cell.yaml says it is.

A camera model or hand-eye transform that is off moves the seen marker: a rotation error of the
hand-eye of 0.5 deg shifts it by ~2.6 mm at 300 mm, so the position check catches rotations too.
The marker's tilt from a single square is too noisy to judge (about 1 deg at 300 mm, frontal),
so the angle checked is its turn in its own plane.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import structlog

from cell.captures import CaptureStation, Shot, ShotKind
from vision.annotate import draw_markers
from vision.errors import CalibrationError
from vision.geometry import look_at
from vision.markers import detect_markers

log = structlog.get_logger("cell.calibration")


@dataclass(frozen=True)
class ReferenceCheck:
    error_mm: float  # seen marker centre against cell.yaml's, pallet frame
    error_deg: float  # seen turn of the marker in its plane against cell.yaml's
    tolerance_mm: float
    tolerance_deg: float

    @property
    def ok(self) -> bool:
        return self.error_mm <= self.tolerance_mm and self.error_deg <= self.tolerance_deg

    def __str__(self) -> str:
        return (
            f"reference marker seen {self.error_mm:.2f} mm and {self.error_deg:.2f} deg from where cell.yaml puts it "
            f"(tolerance {self.tolerance_mm:g} mm, {self.tolerance_deg:g} deg)"
        )


def check_reference(station: CaptureStation) -> ReferenceCheck:
    """Look at the reference marker from the second capture distance, straight down its normal."""
    config = station.config
    reference = config.file.reference_marker
    T_pallet_marker = np.asarray(reference.T_pallet_marker, dtype=float)
    centre, normal = T_pallet_marker[:3, 3], T_pallet_marker[:3, 2]
    image, T_pallet_camera = station.shoot(look_at(centre + config.file.capture.second_distance_mm * normal, centre))
    seen = [
        m
        for m in detect_markers(image, config.camera, None, size_mm=reference.size_mm)
        if (m.dictionary, m.marker_id) == (reference.dictionary, reference.id)
    ]
    if not seen:
        station.report(Shot(ShotKind.REFERENCE, T_pallet_camera, "reference marker not seen", True, lambda: image))
        raise CalibrationError(
            f"the reference marker {reference.dictionary} id {reference.id} is not in the image "
            f"taken over where cell.yaml puts it: the camera or the hand-eye transform is far off"
        )
    T_seen = T_pallet_camera @ seen[0].T_camera_marker
    x_seen = T_seen[:3, 0] - (T_seen[:3, 0] @ normal) * normal  # the seen x axis in the marker's plane
    turn = math.degrees(
        math.atan2(float(np.cross(T_pallet_marker[:3, 0], x_seen) @ normal), float(T_pallet_marker[:3, 0] @ x_seen))
    )
    check = ReferenceCheck(
        float(np.linalg.norm(T_seen[:3, 3] - centre)), abs(turn), reference.tolerance_mm, reference.tolerance_deg
    )
    station.report(
        Shot(ShotKind.REFERENCE, T_pallet_camera, str(check), not check.ok, lambda: draw_markers(image, seen))
    )
    log.info("reference_checked", error_mm=round(check.error_mm, 3), error_deg=round(check.error_deg, 3), ok=check.ok)
    return check
