"""GigE Vision checks, run by tests/test_gige.py inside a private network namespace.

Starts the camera simulator (a child process, stopped by its PID), drives it with the GigE driver
over loopback and prints one JSON object of observations for the tests to judge.
"""

from __future__ import annotations

import json
import sys
import threading

import numpy as np

from drivers.camera import CameraSettings
from drivers.errors import DeviceConnectionError, DeviceTimeout
from drivers.gige import SCP_HOST_PORT, GigECamera, _aravis
from simulators.control import SimulatorControl
from simulators.netns import private
from simulators.process import simulator

CONTROL_PORT = 3957


def _matches(camera_image: np.ndarray, sim: SimulatorControl, region: tuple[int, int, int, int]) -> bool:
    """The frame equals the simulator's last exposure, the region of it, pixel for pixel: nothing lost or
    shifted on the wire."""
    reference = sim.request("frame", rows=True, step=1)
    x, y, w, h = region
    full = np.array(reference["rows"], dtype=np.uint8)
    return bool(np.array_equal(full[y : y + h, x : x + w], camera_image))


def control_during_render(camera: GigECamera, sim: SimulatorControl) -> dict[str, object]:
    """Register reads of a second client (a monitor) answered while a capture waits for a new render."""
    T = np.array(sim.state()["T_pallet_camera"])
    T[0, 3] += 40.0  # a pose not rendered yet
    sim.request("pose", T_pallet_camera=T.tolist())
    monitor = _aravis().Camera.new("127.0.0.1").get_device()
    captured: list[tuple[int, ...]] = []
    capture = threading.Thread(target=lambda: captured.append(camera.capture(10.0).image.shape))
    reads = 0
    capture.start()
    while capture.is_alive():
        monitor.read_register(SCP_HOST_PORT)
        reads += 1
    capture.join()
    return {"reads_while_rendering": reads, "captured": [list(shape) for shape in captured]}


def udp_socket_path() -> dict[str, object]:
    """Frames through Aravis's UDP socket, as a process without CAP_NET_RAW receives them (tests/test_gige.py
    runs this with that capability dropped): the socket buffer sized to the frame."""
    Aravis = _aravis()
    with simulator("camera", "--control-port", str(CONTROL_PORT)):
        camera = GigECamera("127.0.0.1", packet_size=8192)
        camera.open()
        try:
            camera.configure(CameraSettings(exposure_us=10_000, gain=0, region=(0, 0, 1600, 1200)))
            socket_buffer = camera._stream.get_property("socket-buffer")
            shapes = [list(camera.capture(10.0).image.shape) for _ in range(3)]
            statistics = camera.statistics()
        finally:
            camera.close()
    return {
        "socket_buffer_auto": socket_buffer == Aravis.GvStreamSocketBuffer.AUTO,
        "shapes": shapes,
        "incomplete": statistics["incomplete"],
    }


def main() -> int:
    assert private(), "run me inside unshare -n"
    if sys.argv[1:] == ["udp"]:
        print(json.dumps({"udp": udp_socket_path()}))
        return 0
    out: dict[str, object] = {}
    with simulator("camera", "--control-port", str(CONTROL_PORT)):
        sim = SimulatorControl("127.0.0.1", CONTROL_PORT)
        camera = GigECamera("127.0.0.1", packet_size=8192)
        camera.open()
        taken = camera.configure(CameraSettings(exposure_us=10_000, gain=0, region=(0, 0, 1600, 1200)))
        served = sim.state()["frames_served"]
        ports = [sim.state()["stream_port"]]  # where the camera sends its frames, after each (re)configuration
        frames = [camera.capture(5.0) for _ in range(3)]
        out["full"] = {
            "taken": [taken.exposure_us, taken.gain, list(taken.region)],
            "shape": list(frames[0].image.shape),
            "ids": [f.frame_id for f in frames],
            "served": sim.state()["frames_served"] - served,
            "matches": _matches(frames[-1].image, sim, (0, 0, 1600, 1200)),
            "mean": float(frames[-1].image.mean()),
        }
        out["during_render"] = control_during_render(camera, sim)
        taken = camera.configure(CameraSettings(exposure_us=4_000, gain=3, region=(96, 48, 800, 600)))
        frame = camera.capture(5.0)
        ports.append(sim.state()["stream_port"])
        out["region"] = {
            "taken": [taken.exposure_us, taken.gain, list(taken.region)],
            "sim_saw": sim.state()["last_settings"],
            "shape": list(frame.image.shape),
            "matches": _matches(frame.image, sim, (96, 48, 800, 600)),
        }
        camera.configure(CameraSettings(exposure_us=10_000, gain=0, region=(0, 0, 1600, 1200)))
        sim.request("light", on=False)
        out["dark_mean"] = float(camera.capture(5.0).image.mean())
        sim.request("light", on=True)
        out["clean_statistics"] = camera.statistics()
        sim.fault("packet_loss", ratio=0.005)  # about 70 % of frames lose a packet
        lossy = [camera.capture(10.0) for _ in range(8)]
        out["lossy"] = {"captured": len(lossy), "statistics": camera.statistics()}
        timeouts: dict[str, str] = {}
        out["timeouts"] = timeouts
        for ratio in (
            1.0,
            0.3,
        ):  # every packet lost; so many lost that no frame comes whole (the fake camera resends none)
            sim.fault("packet_loss", ratio=ratio)
            try:
                camera.capture(1.0)
                timeouts[str(ratio)] = "captured"
            except DeviceTimeout as timeout:
                timeouts[str(ratio)] = str(timeout)
        sim.fault("packet_loss", ratio=0.0)
        regained_before = camera.statistics()["control_regained"]  # a loaded machine may have lost it before
        sim.fault("stall", seconds=4.0)  # past the camera's 3 s heartbeat timeout: it drops this controller
        stalled = camera.capture(10.0)  # the frame the stall delayed (or one a trigger left pending before it)
        after_stall = camera.capture(10.0)
        ports.append(sim.state()["stream_port"])
        out["stream_ports"] = ports
        out["stall"] = {
            "shapes": [list(stalled.image.shape), list(after_stall.image.shape)],
            "statistics": camera.statistics(),
            "regained_before": regained_before,
            "matches": _matches(after_stall.image, sim, (0, 0, 1600, 1200)),
        }
        camera.close()
        holder = GigECamera("127.0.0.1")
        holder.open()
        second = GigECamera("127.0.0.1", packet_size=8192)
        try:
            second.open(control_wait_s=1.0)
            out["while_held"] = "opened"
        except DeviceConnectionError as refused:
            out["while_held"] = str(refused)
        holder.close()  # as a controller that went away: its hold ends
        second.open(control_wait_s=10.0)
        second.configure(CameraSettings(exposure_us=10_000, gain=0, region=(0, 0, 1600, 1200)))
        out["after_release"] = list(second.capture(5.0).image.shape)
        second.close()
        sim.close()
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
