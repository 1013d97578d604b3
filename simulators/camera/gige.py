"""A GigE Vision camera on loopback whose frames the scene simulator renders.

Aravis's fake GV camera speaks real GVCP/GVSP; this module chooses its pixels. Aravis 0.8.26
mis-annotates `set_fill_pattern` (a Python callback passed through PyGObject is freed at once), so
the callback is installed with ctypes on libaravis directly and kept referenced for the camera's
life. It runs on the camera's own thread for every frame (each software trigger), gets the
exposure, gain and pixel format the client set, and copies the frame for the current pose into
the buffer. Frames are rendered once per pose and setting and then served from a cache.

Run it only inside a private network namespace: a GigE Vision client's discovery broadcasts on
every interface.
"""

from __future__ import annotations

import ctypes
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import gi
import numpy as np

gi.require_version("Aravis", "0.8")
from gi.repository import Aravis  # noqa: E402

from drivers.gige import SCP_HOST_PORT  # noqa: E402
from simulators.scene.render import Nuisances, Optics, Renderer  # noqa: E402
from simulators.scene.world import Pallet  # noqa: E402
from vision.camera import CameraModel  # noqa: E402
from vision.geometry import Array  # noqa: E402

REFERENCE_EXPOSURE_US = 10_000  # the renderer's exposure 1.0
MONO8, MONO16 = 0x01080001, 0x01100007  # GenICam pixel format codes
DARK = 0.04  # share of the ring light's illumination that ambient light gives when the light is off
TRIGGER_POLL_HZ = 500.0  # how often the fake camera looks for a software trigger (default 25 Hz)

_FILL = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_uint32, ctypes.c_uint32, ctypes.c_uint32)
_lib = ctypes.CDLL("libaravis-0.8.so.0")
_lib.arv_fake_camera_set_fill_pattern.argtypes = [ctypes.c_void_p, _FILL, ctypes.c_void_p]
_lib.arv_fake_camera_set_fill_pattern.restype = None
_lib.arv_buffer_get_data.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_size_t)]
_lib.arv_buffer_get_data.restype = ctypes.c_void_p
for _name in ("width", "height", "x", "y"):
    getattr(_lib, f"arv_buffer_get_image_{_name}").argtypes = [ctypes.c_void_p]
    getattr(_lib, f"arv_buffer_get_image_{_name}").restype = ctypes.c_int


def gain_factor(gain: float) -> float:
    """The fake camera's GainRaw (0-10) read as decibels of amplification."""
    return float(10.0 ** (gain / 20.0))


@dataclass(frozen=True)
class _Key:
    pose: bytes
    exposure_us: int
    gain: int
    light: bool


class GigECameraSimulator:
    def __init__(self, pallet: Pallet, camera: CameraModel, T_pallet_camera: Array, optics: Optics,
                 nuisances: Nuisances | None = None, interface: str = "lo", serial: str = "WICKET-SIM-001",
                 scene: Callable[[], tuple[Array, bool]] | None = None) -> None:
        """`scene`, when given, is asked at each exposure where the camera is and whether the light is on
        (the twin answers from the arm's joints and outputs at that moment); otherwise the pose and
        light set here are used."""
        self.pallet = pallet
        self.camera = camera
        self.optics = optics
        self.nuisances = nuisances or Nuisances()
        self.lock = threading.Lock()
        self.scene = scene
        self.T_pallet_camera = np.asarray(T_pallet_camera, dtype=float)
        self.light = True
        self.frames_served = 0
        self.last_settings: dict[str, int] = {}
        self._cache: dict[_Key, np.ndarray] = {}
        self._stall_s = 0.0
        self._gv = Aravis.GvFakeCamera.new(interface, serial)
        fake = self._gv.get_fake_camera()
        fake.set_trigger_frequency(TRIGGER_POLL_HZ)
        self._fill = _FILL(self._on_frame)  # referenced for the camera's life: Aravis calls it from C
        _lib.arv_fake_camera_set_fill_pattern(hash(fake), self._fill, None)
        self._fake = fake

    @property
    def running(self) -> bool:
        return bool(self._gv.is_running())

    def set_pose(self, T_pallet_camera: Array) -> None:
        with self.lock:
            self.T_pallet_camera = np.asarray(T_pallet_camera, dtype=float)

    def set_pallet(self, pallet: Pallet) -> None:
        """The scene changed (a wicket taken, a new pallet): frames are rendered afresh."""
        with self.lock:
            self.pallet = pallet
            self._cache.clear()

    def set_light(self, on: bool) -> None:
        with self.lock:
            self.light = bool(on)

    def stream_port(self) -> int:
        """The host port stream channel 0 sends to, as the client last wrote it (GigE Vision register 0x0D00)."""
        _, value = self._fake.read_register(SCP_HOST_PORT)
        return int(value) & 0xFFFF

    def set_lost_ratio(self, ratio: float) -> None:
        """Share of stream packets dropped before they leave (GVSP packet loss)."""
        self._gv.set_property("gvsp-lost-ratio", float(ratio))

    def stall_next_frame(self, seconds: float) -> None:
        """The camera's thread stops for this long before its next frame: it answers no control packet
        meanwhile, as a camera that hangs (or a render that takes that long) does. Past the heartbeat
        timeout (3 s by default) it drops its controller and stops streaming."""
        with self.lock:
            self._stall_s = float(seconds)

    def frame(self, exposure_us: int, gain: int) -> np.ndarray:
        """The full sensor image for the current pose and these settings (Mono8), rendered once."""
        if self.scene is not None:
            pose_now, light_now = self.scene()
            with self.lock:
                self.T_pallet_camera, self.light = np.asarray(pose_now, dtype=float), bool(light_now)
        with self.lock:
            key = _Key(self.T_pallet_camera.tobytes(), int(exposure_us), int(gain), self.light)
            pose, pallet = self.T_pallet_camera.copy(), self.pallet
        image = self._cache.get(key)
        if image is None:
            scale = exposure_us / REFERENCE_EXPOSURE_US * gain_factor(gain) * (1.0 if key.light else DARK)
            nuisances = Nuisances(**{**self.nuisances.__dict__, "exposure": self.nuisances.exposure * scale})
            image = Renderer(self.camera, self.optics, nuisances).render(pallet, pose, seed=0).image
            if len(self._cache) > 16:
                self._cache.clear()
            self._cache[key] = image
        return image

    def _on_frame(self, buffer: int, _data: int, exposure_us: int, gain: int, pixel_format: int) -> None:
        """Aravis's fill pattern: write this frame into the stream buffer."""
        try:
            with self.lock:
                stall_s, self._stall_s = self._stall_s, 0.0
            time.sleep(stall_s)
            width, height = _lib.arv_buffer_get_image_width(buffer), _lib.arv_buffer_get_image_height(buffer)
            x, y = _lib.arv_buffer_get_image_x(buffer), _lib.arv_buffer_get_image_y(buffer)
            target = _lib.arv_buffer_get_data(buffer, None)  # sized for the region: 0.8.26 reports no size here
            region = np.zeros((height, width), np.uint8)
            full = self.frame(exposure_us, gain)
            crop = full[y:y + height, x:x + width]
            region[:crop.shape[0], :crop.shape[1]] = crop
            data = (region.astype(np.uint16) << 8) if pixel_format == MONO16 else region
            ctypes.memmove(target, np.ascontiguousarray(data).ctypes.data, data.nbytes)
            with self.lock:
                self.frames_served += 1
                self.last_settings = {"exposure_us": int(exposure_us), "gain": int(gain), "pixel_format": int(pixel_format),
                                      "width": width, "height": height, "x": x, "y": y}
        except Exception as error:  # an exception must not cross into Aravis's C thread
            print(f"camera simulator: frame failed: {error!r}", flush=True)

    def close(self) -> None:
        self._gv = None  # type: ignore[assignment]
