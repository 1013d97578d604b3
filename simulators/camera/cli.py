"""`wicket-cell sim camera`: a GigE Vision camera on loopback that shows a simulated pallet.

Run it inside a private network namespace (unshare -n): GigE Vision discovery broadcasts on every
interface. With no arguments it serves the pallet of seed 7 seen by the 8 mm camera from 650 mm
over the first quadrant.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from simulators.control import ControlServer
from simulators.lifecycle import serve_until_terminated
from simulators.scene.lenses import FIRST_DISTANCE_MM
from vision.config import SHIPPED_RECIPES, WIDE_CAMERA, load_camera, load_recipes

DEFAULT_CONTROL_PORT = 3957


def main(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("--interface", default="lo", help="network interface to serve on (default lo: 127.0.0.1)")
    parser.add_argument("--serial", default="WICKET-SIM-001")
    parser.add_argument("--seed", type=int, default=7, help="pallet seed")
    parser.add_argument("--layers", type=int, default=2)
    parser.add_argument("--camera", default=str(WIDE_CAMERA), help="camera YAML (size, intrinsics, pixel size)")
    parser.add_argument(
        "--distance-mm", type=float, default=FIRST_DISTANCE_MM, help="default pose: this far above the top layer"
    )
    parser.add_argument("--f-number", type=float, default=11.0)
    parser.add_argument("--focus-mm", type=float, default=250.0)
    parser.add_argument("--lost-ratio", type=float, default=0.0, help="share of stream packets dropped")
    parser.add_argument("--control-host", default="127.0.0.1")
    parser.add_argument("--control-port", type=int, default=DEFAULT_CONTROL_PORT)
    parser.add_argument(
        "--shared-network",
        action="store_true",
        help="serve even though this namespace has interfaces besides loopback (not advised)",
    )
    args = parser.parse_args(argv)
    from simulators import netns

    if not args.shared_network and not netns.private():
        parser.error(
            f"this network namespace has {', '.join(netns.interfaces())}: GigE Vision clients broadcast "
            "on every interface, so run the camera simulator and its clients in a private one, e.g. "
            "unshare -n sh -c 'ip link set lo up; wicket-cell sim camera & ...'"
        )
    if args.layers < 1:
        parser.error("--layers must be at least 1")
    if not 0.0 <= args.lost_ratio < 1.0:
        parser.error("--lost-ratio must be in [0, 1)")
    from simulators.camera.gige import GigECameraSimulator
    from simulators.scene.render import Optics
    from simulators.scene.views import quadrant_views
    from simulators.scene.world import generate_pallet

    camera = load_camera(args.camera)
    pallet = generate_pallet(list(load_recipes(SHIPPED_RECIPES).recipes), seed=args.seed, layers=args.layers)
    simulator = GigECameraSimulator(
        pallet,
        camera,
        quadrant_views(pallet, args.distance_mm)[0],
        Optics(f_number=args.f_number, focus_distance_mm=args.focus_mm),
        interface=args.interface,
        serial=args.serial,
    )
    if args.lost_ratio:
        simulator.set_lost_ratio(args.lost_ratio)

    def handle(request: dict[str, Any]) -> dict[str, Any]:
        cmd = request["cmd"]
        if cmd == "state":
            with simulator.lock:
                state = {
                    "frames_served": simulator.frames_served,
                    "last_settings": simulator.last_settings,
                    "light": simulator.light,
                    "T_pallet_camera": simulator.T_pallet_camera.tolist(),
                }
            return {**state, "stream_port": simulator.stream_port()}
        if cmd == "pose":
            simulator.set_pose(np.array(request["T_pallet_camera"], dtype=float).reshape(4, 4))
        elif cmd == "light":
            simulator.set_light(bool(request["on"]))
        elif cmd == "fault" and request.get("name") == "packet_loss":
            simulator.set_lost_ratio(float(request["ratio"]))
        elif cmd == "fault" and request.get("name") == "stall":
            simulator.stall_next_frame(float(request["seconds"]))
        elif cmd == "frame":  # the frame the camera last exposed (what it sent), for pixel checks
            image = simulator.last_exposure()
            if image is None:
                raise KeyError("frame: the camera has exposed no frame yet")
            return {
                "shape": list(image.shape),
                "sum": int(image.astype(np.int64).sum()),
                "rows": image[:: int(request.get("step", 97))].tolist() if request.get("rows") else [],
            }
        else:
            raise KeyError(f"unknown cmd {cmd!r}; expected state, pose, light, frame, fault packet_loss or fault stall")
        return {}

    control = ControlServer((args.control_host, args.control_port), handle)
    control.start()
    simulator.frame(10_000, 0)  # render the default view before the first trigger
    serve_until_terminated(
        f"camera simulator ready: GigE Vision {args.serial} on {args.interface}, "
        f"{camera.image_size[0]}x{camera.image_size[1]}, control {args.control_host}:{args.control_port}"
    )
    control.close()
    simulator.close()
    print("camera simulator stopped", flush=True)
    return 0
