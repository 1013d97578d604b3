"""A GigE Vision camera through Aravis (Debian's gir1.2-aravis-0.8, PyGObject).

Opened by address only: discovery broadcasts on every interface, which a cell controller must not
do on a plant network. One stream serves the camera while it is open, a pool of buffers pushed to
it; each capture sends one software trigger and pops one buffer within the timeout; incomplete
frames (lost packets) count as failures and are retried within the same timeout. A camera that
stopped taking this controller's orders (its heartbeat came too late) is taken back and its
acquisition started again, within the same timeout.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import structlog

from drivers.camera import CameraSettings, Frame
from drivers.errors import CommandRefused, DeviceConnectionError, DeviceTimeout

log = structlog.get_logger("drivers.gige")
CONTROL_WAIT_S = 10.0  # GigE Vision's heartbeat timeout is 3 s by default: a dead controller's hold ends by then
CONTROL_RETRY_S = 0.5
PIXEL_FORMATS = {"Mono8": (0x01080001, np.uint8), "Mono16": (0x01100007, np.uint16)}
WIDEST_PIXEL_BYTES = max(np.dtype(dtype).itemsize for _, dtype in PIXEL_FORMATS.values())
BLOCK_IDS = 65535  # GVSP block ids of a stream (16 bits, 0 never used)
CONTROL_CHECK_S = (
    0.5  # how often a capture waiting for its frame checks that the camera still takes this controller's orders
)
# What a capture that timed out tells of its stream: no frame at all, or frames that never came whole.
TIMEOUT_ACCOUNT = {
    "incomplete": "incomplete frames",
    "late_triggers": "unacknowledged triggers",
    "owed_frames": "frames of an earlier capture's triggers passed over",
    "control_regained": "times control was taken back",
    "resent_packets": "packets resent",
    "missing_packets": "packets missing",
}
STREAM_COUNTS = ("completed", "failures", "underruns", "resent_packets", "missing_packets")
# GigE Vision bootstrap registers of stream channel 0: the host port, the packet size, the destination address.
SCP_HOST_PORT, SCP_PACKET_SIZE, SCDA = 0x0D00, 0x0D04, 0x0D18
CCP, CCP_PRIVILEGES = 0x0A00, 0b11  # the control channel privilege register: exclusive or control access held


def _aravis() -> Any:
    import gi

    gi.require_version("Aravis", "0.8")
    from gi.repository import Aravis

    return Aravis


def _ids_after(frame_id: int, count: int) -> set[int]:
    """The camera's next `count` frame ids after this one (block ids run 1 to 65535 and round again)."""
    return {(frame_id - 1 + k) % BLOCK_IDS + 1 for k in range(1, count + 1)}


def _holds_control(device: Any) -> bool:
    """Whether the camera still takes this controller's orders, asked of the camera itself: Aravis's own
    flag follows only at its next heartbeat, a second or more after the camera dropped the controller."""
    from gi.repository import GLib

    if not device.is_controller():
        return False
    try:
        return bool(device.read_register(CCP) & CCP_PRIVILEGES)
    except GLib.Error:  # no answer now (a busy camera): the capture's deadline and the next check decide
        return True


def _take_control(device: Any) -> bool:
    from gi.repository import GLib

    try:
        return bool(device.take_control())
    except GLib.Error:  # refused: another controller holds it
        return False


class GigECamera:
    def __init__(self, address: str, buffers: int = 4, packet_size: int | None = None) -> None:
        self.address = address
        self.device = f"GigE camera at {address}"
        self.buffers = buffers
        self.packet_size = packet_size
        self.settings = CameraSettings()
        self._camera: Any = None  # Aravis objects (PyGObject): untyped
        self._stream: Any = None
        self._channel: dict[int, int] = {}  # the stream channel's registers as the stream set them
        self._frames = 0
        self._timeouts = 0
        self._incomplete = 0
        self._late_triggers = 0
        self._owed_frames = 0
        # The camera numbers its frames (GVSP block ids, 1 to 65535 and round again) in the order of its
        # triggers: a capture that triggered again may still be owed frames, and those ids are not the next
        # capture's. The id of the last frame seen, and the ids owed after it:
        self._last_frame_id = 0
        self._owed_ids: set[int] = set()
        self._control_regained = 0

    def open(self, control_wait_s: float = CONTROL_WAIT_S) -> None:
        """Open the camera and take control of it. A controller that died (a cell killed and started
        again) keeps the camera's control channel until the camera's heartbeat timeout: that is
        waited for, up to `control_wait_s`."""
        Aravis = _aravis()
        try:
            self._camera = Aravis.Camera.new(self.address)
        except Exception as error:  # GLib.Error: no device answers at the address
            raise DeviceConnectionError(self.device, f"cannot open: {error}") from error
        device = self._camera.get_device()
        deadline = time.monotonic() + control_wait_s
        while not device.is_controller() and not _take_control(device):
            if time.monotonic() > deadline:
                self._camera = None
                raise DeviceConnectionError(
                    self.device, f"another controller has held the camera for {control_wait_s:g} s"
                )
            log.warning("camera_control_held_elsewhere", device=self.device)
            time.sleep(CONTROL_RETRY_S)
        if self.packet_size:
            self._camera.gv_set_packet_size(self.packet_size)

    def _require(self) -> Any:
        if self._camera is None:
            raise DeviceConnectionError(self.device, "not open")
        return self._camera

    def configure(self, settings: CameraSettings) -> CameraSettings:
        """Apply the settings (acquisition restarts); returns what the camera reports it took."""
        camera = self._require()
        if settings.pixel_format not in PIXEL_FORMATS:
            raise CommandRefused(
                self.device, f"pixel format {settings.pixel_format!r}: expected one of {sorted(PIXEL_FORMATS)}"
            )
        try:
            if self._stream is not None:
                camera.stop_acquisition()
            if settings.region is not None:
                camera.set_region(*settings.region)
            camera.set_pixel_format(PIXEL_FORMATS[settings.pixel_format][0])
            camera.set_exposure_time(float(settings.exposure_us))
            camera.set_gain(float(settings.gain))
            camera.set_frame_rate(10.0)  # before the trigger: setting the rate turns triggering off
            if settings.trigger == "software":
                camera.set_trigger("Software")
            elif settings.trigger != "free":
                raise CommandRefused(self.device, f"trigger {settings.trigger!r}: expected software or free")
            x, y, width, height = camera.get_region()
            taken = CameraSettings(
                camera.get_exposure_time(),
                camera.get_gain(),
                (x, y, width, height),
                settings.pixel_format,
                settings.trigger,
            )
            if self._stream is None:
                self._open_stream(camera)
            camera.start_acquisition()
        except Exception as error:  # GLib.Error from a register the camera refused
            if isinstance(error, CommandRefused):
                raise
            raise CommandRefused(self.device, f"configure: {error}") from error
        self.settings = taken
        return taken

    def capture(self, timeout_s: float) -> Frame:
        """One frame: a software trigger (in software mode) and the next complete buffer this capture's
        triggers can have made. While it waits, it checks that the camera still takes this controller's
        orders, and takes control back if not, triggering again (the trigger may have been lost with the
        stream). A frame of a trigger the last capture sent again is never taken for this one's."""
        camera = self._require()
        if self._stream is None:
            raise DeviceConnectionError(self.device, "not configured")
        Aravis = _aravis()
        deadline = time.monotonic() + timeout_s
        before = self.statistics()
        self._keep_control()
        owed = self._owed_ids
        while (stale := self._stream.try_pop_buffer()) is not None:  # a frame that came after an earlier timeout
            owed.discard(self._seen(stale))
            self._stream.push_buffer(stale)
        sent, seen = self._trigger(camera), 0
        doubted = False  # an owed frame came: this capture's own, if the trigger it was owed for had been lost
        while True:
            left_s = deadline - time.monotonic()
            if left_s <= 0:
                self._timeouts += 1
                self._owed_ids = _ids_after(self._last_frame_id, len(owed) + sent - seen)  # late, or lost
                raise DeviceTimeout(self.device, f"no complete frame within {timeout_s:g} s ({self._since(before)})")
            buffer = self._stream.timeout_pop_buffer(max(int(min(left_s, CONTROL_CHECK_S) * 1e6), 1))
            if buffer is None:
                if self._keep_control() or doubted:  # the stream started again, or the doubted frame was ours
                    sent += self._trigger(camera)
                    doubted = False
                continue
            if (frame_id := self._seen(buffer)) in owed:
                owed.discard(frame_id)
                self._owed_frames += 1
                self._stream.push_buffer(buffer)
                doubted = True
                continue
            seen += 1
            if buffer.get_status() == Aravis.BufferStatus.SUCCESS:
                break
            self._incomplete += 1  # missing packets the resend did not recover
            self._stream.push_buffer(buffer)
            sent += self._trigger(camera)
        # the owed frames not come before this one were lost with their triggers; this capture's extra ones
        self._owed_ids = _ids_after(self._last_frame_id, sent - seen)
        dtype = PIXEL_FORMATS[self.settings.pixel_format][1]
        image = (
            np.frombuffer(buffer.get_data(), dtype).reshape(buffer.get_image_height(), buffer.get_image_width()).copy()
        )
        frame = Frame(
            image,
            int(buffer.get_timestamp()) or time.time_ns(),
            self.settings.exposure_us,
            self.settings.gain,
            self._last_frame_id,
        )
        self._stream.push_buffer(buffer)
        self._frames += 1
        return frame

    def _seen(self, buffer: Any) -> int:
        """The frame id of a buffer the stream gave: the last the camera is known to have sent."""
        self._last_frame_id = int(buffer.get_frame_id())
        return self._last_frame_id

    def _stream_counts(self) -> tuple[int, ...]:
        if self._stream is None:
            return (0,) * len(STREAM_COUNTS)
        Aravis = _aravis()
        return (*Aravis.Stream.get_statistics(self._stream), *Aravis.GvStream.get_statistics(self._stream))

    def _since(self, before: dict[str, int]) -> str:
        """What the stream did during a capture that timed out: whether frames came at all, and whole."""
        after = self.statistics()
        return "in that time " + ", ".join(
            f"{after[key] - before[key]} {label}" for key, label in TIMEOUT_ACCOUNT.items()
        )

    def _keep_control(self) -> bool:
        """True when control had to be taken back. A camera that has not heard this controller's heartbeat
        within its heartbeat timeout (the cell PC, the network or the camera stalled for seconds) drops it
        and stops streaming until a controller starts the stream again: the same stream, its channel
        written again (a camera may reset it with its controller), the same settings, at once."""
        from gi.repository import GLib

        device = self._require().get_device()
        if _holds_control(device):
            return False
        if not _take_control(device):
            raise DeviceConnectionError(
                self.device,
                "the camera dropped this controller (its heartbeat came late) and another controller holds it now",
            )
        self._control_regained += 1
        log.warning("camera_control_regained", device=self.device)
        try:
            for address, value in self._channel.items():
                device.write_register(address, value)
        except GLib.Error as error:
            raise DeviceConnectionError(self.device, f"taking control back: {error}") from error
        self.configure(self.settings)
        return True

    def _trigger(self, camera: Any) -> int:
        """A software trigger (in software mode): how many were sent. A trigger whose register write was not
        acknowledged in time may still have reached a busy camera: the capture goes on waiting for the frame
        until its deadline."""
        from gi.repository import GLib

        if self.settings.trigger != "software":
            return 0
        try:
            camera.software_trigger()
        except GLib.Error as error:
            self._late_triggers += 1
            log.warning("camera_trigger_unacknowledged", device=self.device, error=str(error))
        return 1

    def statistics(self) -> dict[str, int]:
        """Frames, timeouts, incomplete frames, late triggers and control taken back by this driver; the
        stream's own counts (resent and missing packets among them), 0 before the first configure."""
        counts = self._stream_counts()
        return {
            "frames": self._frames,
            "timeouts": self._timeouts,
            "incomplete": self._incomplete,
            "late_triggers": self._late_triggers,
            "owed_frames": self._owed_frames,
            "control_regained": self._control_regained,
            **{key: int(count) for key, count in zip(STREAM_COUNTS, counts, strict=True)},
        }

    def _open_stream(self, camera: Any) -> None:
        """The stream, on a port of its own, with buffers that hold the whole sensor in the widest pixel
        format: it is kept for every later setting. A new stream would mean a new port, and a camera
        can miss a stop and a start in quick succession (Aravis's fake camera reads the destination
        only once it has seen itself stopped) and go on sending to the old one."""
        Aravis = _aravis()
        width, height = camera.get_sensor_size()
        size = max(camera.get_payload(), width * height * WIDEST_PIXEL_BYTES)
        self._stream = camera.create_stream(None, None)
        # Without CAP_NET_RAW Aravis reads through a UDP socket, whose receive buffer it leaves at the system's
        # default (rmem_default, 212992 bytes) unless told: a 1.92 MB frame sent back to back overruns that
        # and comes incomplete every time. Sized to each frame buffer instead, up to net.core.rmem_max
        # (deploy/99-wicket-cell-gige.conf raises it); the packet socket CAP_NET_RAW allows ignores it.
        self._stream.set_property("socket-buffer", Aravis.GvStreamSocketBuffer.AUTO)
        for _ in range(self.buffers):
            self._stream.push_buffer(Aravis.Buffer.new_allocate(size))
        device = camera.get_device()
        self._channel = {address: device.read_register(address) for address in (SCP_HOST_PORT, SCP_PACKET_SIZE, SCDA)}

    def close(self) -> None:
        """Stop acquisition and let go of the camera; a camera that no longer answers is let go all the same."""
        from gi.repository import GLib

        try:
            if self._camera is not None and self._stream is not None:
                self._camera.stop_acquisition()
        except GLib.Error as error:
            log.warning("camera_stop_unanswered", device=self.device, error=str(error))
        self._stream = None
        self._camera = None
