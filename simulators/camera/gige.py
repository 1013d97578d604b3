"""A GigE Vision camera on loopback whose frames the scene simulator renders.

Aravis's fake GV camera speaks real GVCP/GVSP; this module chooses its pixels. Its one thread
answers the control channel and sends the frames, so nothing slow may run on it: a render there
would leave the heartbeat unanswered, and past the heartbeat timeout the camera drops its
controller. So the twin's camera describes its software trigger (its GenICam file: the fake
camera's own, the TriggerSoftware command moved to a register of the twin's) as a latch that the
twin's shutter thread watches. On a trigger the shutter takes the pose and the light of that
moment (the exposure), has the frame rendered in the render process, and only then triggers the
fake camera, whose fill callback copies the finished frame into the stream buffer. The frame
comes a render time after the trigger; the control channel never waits for it.

Aravis 0.8.26 mis-annotates `set_fill_pattern` (a Python callback passed through PyGObject is freed
at once), so the callback is installed with ctypes on libaravis directly and kept referenced for
the camera's life. Frames are rendered once per pose and setting and then served from a cache.

Run it only inside a private network namespace: a GigE Vision client's discovery broadcasts on
every interface.
"""

from __future__ import annotations

import ctypes
import os
import tempfile
import threading
import time
from collections.abc import Callable

import gi
import numpy as np

gi.require_version("Aravis", "0.8")
from gi.repository import Aravis  # noqa: E402

from drivers.gige import SCP_HOST_PORT  # noqa: E402
from simulators.camera.render_process import RenderProcess, exposure_scale  # noqa: E402
from simulators.scene.render import Nuisances, Optics  # noqa: E402
from simulators.scene.world import Pallet  # noqa: E402
from vision.camera import CameraModel  # noqa: E402
from vision.geometry import Array  # noqa: E402

MONO8, MONO16 = 0x01080001, 0x01100007  # GenICam pixel format codes
TRIGGER_POLL_HZ = 500.0  # how often the fake camera looks for a software trigger (default 25 Hz)
SHUTTER_POLL_S = 0.002  # how often the shutter looks at the trigger latch
# The fake camera's registers (its GenICam file): the trigger's mode, source and command, exposure, gain.
TRIGGER_MODE, TRIGGER_SOURCE, FAKE_TRIGGER_SOFTWARE = 0x300, 0x304, 0x30C
EXPOSURE_TIME_US, GAIN_RAW, ACQUISITION, ACQUISITION_FRAME_PERIOD_US = 0x120, 0x110, 0x124, 0x138
TRIGGER_LATCH = 0x310  # the twin's: where TriggerSoftware writes, unused by the fake camera

_FILL = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_uint32, ctypes.c_uint32, ctypes.c_uint32)
_lib = ctypes.CDLL("libaravis-0.8.so.0")
_lib.arv_fake_camera_set_fill_pattern.argtypes = [ctypes.c_void_p, _FILL, ctypes.c_void_p]
_lib.arv_fake_camera_set_fill_pattern.restype = None
_lib.arv_buffer_get_data.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_size_t)]
_lib.arv_buffer_get_data.restype = ctypes.c_void_p
for _name in ("width", "height", "x", "y"):
    getattr(_lib, f"arv_buffer_get_image_{_name}").argtypes = [ctypes.c_void_p]
    getattr(_lib, f"arv_buffer_get_image_{_name}").restype = ctypes.c_int


def latched_genicam(serial: str) -> bytes:
    """The fake camera's GenICam description with TriggerSoftware writing the twin's latch register."""
    xml, _ = Aravis.FakeCamera.new(serial).get_genicam_xml()
    command = f"<Address>{FAKE_TRIGGER_SOFTWARE:#x}</Address>"
    if xml.count(command) != 1:
        raise RuntimeError(
            f"Aravis's fake camera GenICam file has {xml.count(command)} registers at "
            f"{FAKE_TRIGGER_SOFTWARE:#x}, expected the one TriggerSoftware writes"
        )
    return xml.replace(command, f"<Address>{TRIGGER_LATCH:#x}</Address>").encode()


class GigECameraSimulator:
    def __init__(
        self,
        pallet: Pallet,
        camera: CameraModel,
        T_pallet_camera: Array,
        optics: Optics,
        nuisances: Nuisances | None = None,
        interface: str = "lo",
        serial: str = "WICKET-SIM-001",
        scene: Callable[[], tuple[Array, bool]] | None = None,
    ) -> None:
        """`scene`, when given, is asked at each exposure where the camera is and whether the light is on
        (the twin answers from the arm's joints and outputs at that moment); otherwise the pose and
        light set here are used."""
        self.camera = camera
        self.lock = threading.Lock()
        self.scene = scene
        self.T_pallet_camera = np.asarray(T_pallet_camera, dtype=float)
        self.light = True
        self.frames_served = 0
        self.triggers = 0
        self.last_settings: dict[str, int] = {}
        self._exposed: np.ndarray | None = None  # the frame of the last exposure, for the fill callback
        self._stall_s = 0.0
        self._renderer = RenderProcess(camera, optics, nuisances or Nuisances(), pallet)
        with tempfile.NamedTemporaryFile("wb", suffix=".xml", delete=False) as genicam:
            genicam.write(latched_genicam(serial))
        try:
            self._gv = Aravis.GvFakeCamera.new_full(interface, serial, genicam.name)  # it reads the file here
        finally:
            os.unlink(genicam.name)
        fake = self._gv.get_fake_camera()
        fake.set_trigger_frequency(TRIGGER_POLL_HZ)
        self._fill = _FILL(self._on_frame)  # referenced for the camera's life: Aravis calls it from C
        _lib.arv_fake_camera_set_fill_pattern(hash(fake), self._fill, None)
        self._fake = fake
        self._closing = threading.Event()
        self._shutter = threading.Thread(target=self._watch_trigger, name="camera-shutter", daemon=True)
        self._shutter.start()

    @property
    def running(self) -> bool:
        return bool(self._gv.is_running())

    @property
    def renderer_pid(self) -> int | None:
        return self._renderer.pid

    def set_pose(self, T_pallet_camera: Array) -> None:
        with self.lock:
            self.T_pallet_camera = np.asarray(T_pallet_camera, dtype=float)

    def set_pallet(self, pallet: Pallet) -> None:
        """The scene changed (a wicket taken, a new pallet): frames are rendered afresh. Never waits."""
        with self.lock:
            self._renderer.set_pallet(pallet)

    def set_light(self, on: bool) -> None:
        with self.lock:
            self.light = bool(on)

    def _register(self, address: int) -> int:
        _, value = self._fake.read_register(address)
        return int(value)

    def stream_port(self) -> int:
        """The host port stream channel 0 sends to, as the client last wrote it (GigE Vision register 0x0D00)."""
        return self._register(SCP_HOST_PORT) & 0xFFFF

    def render_spans(self) -> list[tuple[float, float]]:
        """When each of the latest frames' renders began and ended (wall clock): time a real camera does not take."""
        return list(self._renderer.spans)

    def set_lost_ratio(self, ratio: float) -> None:
        """Share of stream packets dropped before they leave (GVSP packet loss)."""
        self._gv.set_property("gvsp-lost-ratio", float(ratio))

    def stall_next_frame(self, seconds: float) -> None:
        """The camera's thread stops for this long before its next frame: it answers no control packet
        meanwhile, as a camera that hangs does. Past the heartbeat timeout (3 s by default) it drops
        its controller and stops streaming."""
        with self.lock:
            self._stall_s = float(seconds)

    def frame(self, exposure_us: int, gain: int) -> np.ndarray:
        """The full sensor image for the pose and light of this moment and these settings (Mono8), with noise
        of its own (a re-shoot from the same pose is another exposure); waits for the render process."""
        if self.scene is not None:
            pose_now, light_now = self.scene()
            with self.lock:
                self.T_pallet_camera, self.light = np.asarray(pose_now, dtype=float), bool(light_now)
        with self.lock:
            pose, light = self.T_pallet_camera.copy(), self.light
        return self._renderer.render(pose, exposure_scale(exposure_us, gain, light))

    def _watch_trigger(self) -> None:
        """The shutter: a software trigger latched by the client becomes an exposure now, and the fake
        camera's own trigger once its frame is rendered. Free-running and acquiring, the frame follows the pose."""
        while not self._closing.wait(SHUTTER_POLL_S):
            try:
                software = self._register(TRIGGER_MODE) == 1 and self._register(TRIGGER_SOURCE) == 1
                if software and self._register(TRIGGER_LATCH) == 1:
                    self._fake.write_register(TRIGGER_LATCH, 0)
                    self._expose()
                    self._fake.write_register(FAKE_TRIGGER_SOFTWARE, 1)
                    with self.lock:
                        self.triggers += 1
                elif (
                    self._register(TRIGGER_MODE) == 0
                    and self._register(ACQUISITION_FRAME_PERIOD_US) > 0
                    and self._register(ACQUISITION) == 1
                ):
                    self._expose()
            except Exception as error:  # the shutter must outlive a failed render
                print(f"camera simulator: exposure failed: {error!r}", flush=True)

    def _expose(self) -> None:
        image = self.frame(self._register(EXPOSURE_TIME_US), self._register(GAIN_RAW))
        with self.lock:
            self._exposed = image

    def last_exposure(self) -> np.ndarray | None:
        """The full frame of the last exposure: what the stream sent (each exposure has noise of its own)."""
        with self.lock:
            return self._exposed

    def _on_frame(self, buffer: int, _data: int, exposure_us: int, gain: int, pixel_format: int) -> None:
        """Aravis's fill pattern: copy the last exposure's frame into the stream buffer."""
        try:
            with self.lock:
                stall_s, self._stall_s = self._stall_s, 0.0
                full = self._exposed
            time.sleep(stall_s)
            width, height = _lib.arv_buffer_get_image_width(buffer), _lib.arv_buffer_get_image_height(buffer)
            x, y = _lib.arv_buffer_get_image_x(buffer), _lib.arv_buffer_get_image_y(buffer)
            target = _lib.arv_buffer_get_data(buffer, None)  # sized for the region: 0.8.26 reports no size here
            region = np.zeros((height, width), np.uint8)
            if full is not None:
                crop = full[y : y + height, x : x + width]
                region[: crop.shape[0], : crop.shape[1]] = crop
            data = (region.astype(np.uint16) << 8) if pixel_format == MONO16 else region
            ctypes.memmove(target, np.ascontiguousarray(data).ctypes.data, data.nbytes)
            with self.lock:
                self.frames_served += 1
                self.last_settings = {
                    "exposure_us": int(exposure_us),
                    "gain": int(gain),
                    "pixel_format": int(pixel_format),
                    "width": width,
                    "height": height,
                    "x": x,
                    "y": y,
                }
        except Exception as error:  # an exception must not cross into Aravis's C thread
            print(f"camera simulator: frame failed: {error!r}", flush=True)

    def close(self) -> None:
        self._closing.set()
        self._shutter.join(timeout=5)
        self._gv = None
        self._renderer.close()
