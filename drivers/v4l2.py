"""A USB or MIPI camera through V4L2, with OpenCV's V4L2 backend (`cv2.CAP_V4L2`).

V4L2 cameras stream rather than trigger: a capture drops what is queued and returns the next frame,
so the image is never older than the call. Exposure and gain go through the V4L2 controls (manual
exposure is switched on first); what the camera does not support it reports back unchanged.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from drivers.camera import CameraSettings, Frame
from drivers.errors import CommandRefused, DeviceConnectionError, DeviceTimeout

MANUAL_EXPOSURE = 1  # V4L2_EXPOSURE_MANUAL through OpenCV's CAP_PROP_AUTO_EXPOSURE


class V4L2Camera:
    def __init__(self, device: str | int = 0) -> None:
        self.device_path = device
        self.device = f"V4L2 camera {device}"
        self.settings = CameraSettings(trigger="free")
        self._capture: cv2.VideoCapture | None = None
        self._frames = 0
        self._timeouts = 0

    def open(self) -> None:
        capture = cv2.VideoCapture(self.device_path, cv2.CAP_V4L2)
        if not capture.isOpened():
            raise DeviceConnectionError(self.device, "cannot open (no such device, or it is busy)")
        capture.set(cv2.CAP_PROP_BUFFERSIZE, 1)
        self._capture = capture

    def _require(self) -> cv2.VideoCapture:
        if self._capture is None:
            raise DeviceConnectionError(self.device, "not open")
        return self._capture

    def configure(self, settings: CameraSettings) -> CameraSettings:
        capture = self._require()
        if settings.pixel_format not in ("Mono8", "Mono16"):
            raise CommandRefused(self.device, f"pixel format {settings.pixel_format!r}: expected Mono8 or Mono16")
        if settings.region is not None:
            x, y, width, height = settings.region
            if x or y:
                raise CommandRefused(self.device, "a region offset: V4L2 sets the frame size only")
            capture.set(cv2.CAP_PROP_FRAME_WIDTH, width)
            capture.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
        capture.set(cv2.CAP_PROP_AUTO_EXPOSURE, MANUAL_EXPOSURE)
        capture.set(cv2.CAP_PROP_EXPOSURE, settings.exposure_us / 100.0)  # V4L2 exposure_absolute is in 100 us
        capture.set(cv2.CAP_PROP_GAIN, settings.gain)
        width, height = int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT))
        self.settings = CameraSettings(
            capture.get(cv2.CAP_PROP_EXPOSURE) * 100.0,
            capture.get(cv2.CAP_PROP_GAIN),
            (0, 0, width, height),
            settings.pixel_format,
            "free",
        )
        return self.settings

    def capture(self, timeout_s: float) -> Frame:
        capture = self._require()
        capture.set(cv2.CAP_PROP_READ_TIMEOUT_MSEC, timeout_s * 1000.0)
        start = time.monotonic()
        capture.grab()  # the frame queued before the call is dropped
        ok, image = capture.read()
        if not ok or image is None or time.monotonic() - start > timeout_s:
            self._timeouts += 1
            raise DeviceTimeout(self.device, f"no frame within {timeout_s:g} s")
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        if self.settings.pixel_format == "Mono16" and gray.dtype == np.uint8:
            gray = gray.astype(np.uint16) << 8
        self._frames += 1
        return Frame(gray, time.time_ns(), self.settings.exposure_us, self.settings.gain, self._frames)

    def statistics(self) -> dict[str, int]:
        return {"frames": self._frames, "timeouts": self._timeouts}

    def close(self) -> None:
        if self._capture is not None:
            self._capture.release()
            self._capture = None
