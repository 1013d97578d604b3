"""What the operator's page (`GET /` on the daemon's HTTP address) reads of the running cell.

The page itself, cell/page/index.html, is plain HTML, CSS and JavaScript shipped in the package: it
polls the JSON endpoints once a second and issues no command (commands belong to the line's PLC).
What is here reads what the controller already keeps, from the HTTP threads, and calls no device:
the cycle hands each capture over as it takes it, and a capture is drawn and encoded only when the
page first asks for it.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from typing import Any
from urllib.parse import quote

import cv2
import numpy as np
import structlog

from cell.captures import Shot
from cell.overview import Found, near
from cell.results import OutcomeKind, PickResult, last_per_wicket
from drivers.camera import Camera

log = structlog.get_logger("cell.operator_page")
CAPTURES_KEPT = 8  # the last captures the page shows; each keeps its image (some 2 MB) until it is pushed out
JPEG_WIDTH_PX = 800  # a capture as the page shows it: enough to see the markers and pins drawn in
JPEG_QUALITY = 85
TO_PICK = "to pick"  # a wicket found on this pass that has no result yet


def page_html() -> bytes:
    """The page as shipped in the package (read each time: it is small, and a person may be editing it)."""
    return resources.files("cell").joinpath("page", "index.html").read_bytes()


@dataclass
class _Kept:
    id: int
    shot: Shot
    at: float  # wall time, for the page
    jpeg: bytes | None = None  # drawn and encoded on the first request


class RecentCaptures:
    """The last captures the cell took, for the page. `keep` is the controller's capture hook (on the
    state machine's work thread: it only stores the shot, and the camera's frame counts, which the
    driver keeps in memory); the drawing and JPEG encoding happen on the HTTP thread that asks."""

    def __init__(self, camera: Camera, kept: int = CAPTURES_KEPT) -> None:
        self.camera = camera
        self._shots: deque[_Kept] = deque(maxlen=kept)
        self._lock = threading.Lock()
        self._taken = 0
        self.camera_statistics: dict[str, int] = {}  # as the driver counted them after the last capture

    def keep(self, shot: Shot) -> None:
        with self._lock:
            self._taken += 1
            self._shots.append(_Kept(self._taken, shot, time.time()))
        try:
            self.camera_statistics = dict(self.camera.statistics())
        except Exception as error:  # counts the page cannot show must not stop the cycle
            log.warning("camera_statistics_unread", error=str(error))

    def listing(self) -> dict[str, Any]:
        """The kept captures, newest first, and the camera's counts."""
        with self._lock:
            kept = list(self._shots)
        return {
            "taken": self._taken,
            "captures": [
                {
                    "id": k.id,
                    "name": k.shot.name,
                    "result": k.shot.result,
                    "failed": k.shot.failed,
                    "at": k.at,
                    "url": f"/captures/{k.id}.jpg",
                }
                for k in reversed(kept)
            ],
            "camera": self.camera_statistics,
        }

    def jpeg(self, capture_id: int) -> bytes | None:
        """A kept capture with what the vision found drawn in, as JPEG; None once it is no longer kept."""
        with self._lock:
            kept = next((k for k in self._shots if k.id == capture_id), None)
        if kept is None:
            return None
        if kept.jpeg is None:
            picture = kept.shot.annotate()
            height, width = picture.shape[:2]
            if width > JPEG_WIDTH_PX:
                size = (JPEG_WIDTH_PX, round(height * JPEG_WIDTH_PX / width))
                picture = cv2.resize(picture, size, interpolation=cv2.INTER_AREA)
            ok, encoded = cv2.imencode(".jpg", picture, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
            if not ok:
                raise OSError(f"capture {kept.shot.name}: JPEG encoding failed")
            kept.jpeg = encoded.tobytes()
        return kept.jpeg


def pallet_map(
    results: Sequence[PickResult], found: Sequence[Found], inner_mm: tuple[float, float], pallet_seq: int | None
) -> dict[str, Any]:
    """The open pallet as the page draws it: each wicket by its marker (pallet frame, mm) with its last
    outcome and reason, those the last pass found and not yet dealt with as "to pick"; `left` marks a
    wicket skipped (a person takes it off), with its saved close-up where there is one."""
    wickets = [
        _mapped(result.marker_mm, result.recipe, str(result.outcome.kind), result.outcome.reason, result.image)
        for result in last_per_wicket(results)
        if result.marker_mm is not None and result.outcome is not None
    ]
    settled = [np.asarray(w["marker_mm"]) for w in wickets]
    wickets += [
        _mapped(wicket.marker_mm, wicket.recipe.name, TO_PICK, "", None)
        for wicket in found
        if not near(settled, wicket.marker_mm)
    ]
    counts = {kind: sum(w["outcome"] == kind for w in wickets) for kind in [*OutcomeKind, TO_PICK]}
    return {"pallet_seq": pallet_seq, "inner_mm": list(inner_mm), "wickets": wickets, "counts": counts}


def _mapped(marker_mm: Any, recipe: str, outcome: str, reason: str, image: str | None) -> dict[str, Any]:
    """One wicket of the map; `left` marks one skipped (a person takes it off)."""
    return {
        "marker_mm": [round(float(v), 1) for v in marker_mm],
        "recipe": recipe,
        "outcome": outcome,
        "reason": reason,
        "left": outcome == str(OutcomeKind.SKIPPED),
        "image": f"/images/{quote(image)}" if image else None,
    }
