"""The V4L2 camera driver: against a real V4L2 device where the machine has one, skipped otherwise."""

from __future__ import annotations

import glob

import pytest

from drivers.camera import CameraSettings
from drivers.errors import DeviceConnectionError
from drivers.v4l2 import V4L2Camera

DEVICES = sorted(glob.glob("/dev/video*"))


def test_a_missing_device_is_a_clear_connection_error() -> None:
    camera = V4L2Camera("/dev/video-none")
    with pytest.raises(DeviceConnectionError, match="cannot open"):
        camera.open()
    with pytest.raises(DeviceConnectionError, match="not open"):
        camera.capture(1.0)


@pytest.mark.skipif(not DEVICES, reason="no V4L2 device (/dev/video*) on this machine")
def test_a_real_device_gives_frames_of_the_size_it_reports() -> None:
    camera = V4L2Camera(DEVICES[0])
    camera.open()
    try:
        taken = camera.configure(CameraSettings(exposure_us=10_000, gain=0, region=(0, 0, 640, 480)))
        frame = camera.capture(5.0)
        assert frame.image.shape == (taken.region[3], taken.region[2])
        assert camera.statistics()["frames"] == 1
    finally:
        camera.close()
