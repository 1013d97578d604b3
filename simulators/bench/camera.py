"""`wicket-cell bench camera`: software trigger to numpy array over GigE Vision on loopback.

1600 x 1200 Mono8 from the GigE camera simulator serving a pre-rendered frame, through the cell's
GigE driver (Aravis). It runs itself inside a private network namespace (unshare -n).
"""

from __future__ import annotations

import argparse
import json
import time

from simulators import netns
from simulators.bench.tables import latency, markdown

CONTROL_PORT = 3957


def measure(frames: int, packet_size: int) -> dict[str, object]:
    from drivers.camera import CameraSettings
    from drivers.gige import GigECamera
    from simulators.process import simulator

    with simulator("camera", "--control-port", str(CONTROL_PORT)):
        camera = GigECamera("127.0.0.1", packet_size=packet_size)
        camera.open()
        try:
            camera.configure(CameraSettings(exposure_us=10_000, gain=0, region=(0, 0, 1600, 1200)))
            camera.capture(5.0)  # the first frame after start-up is slower (~100 ms): not a trigger's cost
            times = []
            for _ in range(frames):
                start = time.perf_counter()
                camera.capture(5.0)
                times.append(time.perf_counter() - start)
            statistics = camera.statistics()
        finally:
            camera.close()
    spread = latency(times)
    return {
        "frames": frames,
        "image_px": [1600, 1200],
        "pixel_format": "Mono8",
        "packet_size": packet_size,
        "median_ms": spread["median_ms"],
        "p95_ms": spread["p95_ms"],
        "incomplete": statistics["incomplete"],
        "missing_packets": statistics["missing_packets"],
    }


def main(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--packet-size", type=int, default=8192, help="GVSP packet size in bytes (default 8192)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if args.frames < 1:
        parser.error("--frames must be at least 1")
    rerun = netns.rerun_unless_private(parser, ["bench", "camera", *argv], "the camera bench")
    if rerun is not None:
        return rerun
    result = measure(args.frames, args.packet_size)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(
            markdown(
                ["frames", "image", "packet size", "median ms", "p95 ms", "incomplete frames"],
                [
                    [
                        str(result["frames"]),
                        "1600 x 1200 Mono8",
                        f"{result['packet_size']} B",
                        f"{result['median_ms']:.2f}",
                        f"{result['p95_ms']:.2f}",
                        str(result["incomplete"]),
                    ]
                ],
            )
        )
    return 0
