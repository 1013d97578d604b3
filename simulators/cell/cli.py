"""`wicket-cell sim cell`: the digital twin: one world and every device simulator on it.

The UR controller (127.0.0.1: RTDE 30004, dashboard 29999, script 30003, control 30100), the PLC
(Modbus TCP 127.0.0.1:502, control 5502) and the GigE camera (127.0.0.1:3956, control 3957) share
one pallet world. The UR simulator runs in a process of its own (`sim ur`, started and stopped by
this one), so that nothing of the world's keeps its 2 ms cycle and RTDE stream waiting; the world
reads the arm's joints and outputs over its control socket, as a physical world would see them.
The camera's renderer runs in a process of its own too (simulators/camera/render_process.py).
The camera exposes from where the arm's flange and the hand-eye transform put it at that moment,
lit when the ring light's output is on; a coupling loop at 50 Hz closes the gripper on the true
pins, carries a held wicket, judges releases on the conveyor, and turns the tool touching a
pallet wall or the conveyor into a protective stop. The twin's own control socket (127.0.0.1:5600)
reports the truth. It runs inside a private network namespace only (the camera speaks GigE Vision).
"""

from __future__ import annotations

import argparse
import re
import threading
from typing import TYPE_CHECKING, Any

import numpy as np

from simulators.control import ControlServer
from simulators.lifecycle import serve_until_terminated
from simulators.scene.lenses import FIRST_DISTANCE_MM, WIDE_OPTICS
from simulators.scene.world import Chessboard
from vision.config import SHIPPED_RECIPES, WIDE_CAMERA, load_camera, load_recipes
from vision.errors import ConfigError
from vision.geometry import invert_transform, make_transform

if TYPE_CHECKING:
    from simulators.cell.world import CellWorld
    from simulators.ur.control import URControl
    from simulators.ur.kinematics import ArmModel

TWIN_CONTROL_PORT = 5600
STEP_S = 0.02
FINGER_DELAY_S = 0.1  # simulated seconds from the valve to the finger sensors


def main(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=7, help="seed of the first pallet; each new pallet takes the next")
    parser.add_argument("--layers", type=int, default=2)
    parser.add_argument(
        "--pallet",
        metavar="SPEC",
        help="LAYERS or LAYERS:RECIPE[,RECIPE...]: how many layers, "
        "each drawn from these recipes (default: all shipped)",
    )
    parser.add_argument("--camera", default=str(WIDE_CAMERA))
    parser.add_argument("--model", default="ur10e")
    parser.add_argument("--speedup", type=float, default=1.0)
    parser.add_argument(
        "--board",
        type=board_spec,
        metavar="COLSxROWS:SQUARE_MM@X,Y,Z",
        help="lay a calibration chessboard, printed side up, its middle at X,Y,Z (pallet frame, mm), "
        "e.g. 10x7:20@560,370,420 (also the control socket's lay_board)",
    )
    args = parser.parse_args(argv)
    from simulators import netns

    if not netns.private():
        parser.error(
            "the twin's camera speaks GigE Vision: run it in a private network namespace, "
            "e.g. unshare -n sh -c 'ip link set lo up; wicket-cell sim cell & ...'"
        )
    from simulators.cell.world import CellWorld
    from simulators.process import simulator
    from simulators.scene.world import generate_pallet
    from simulators.ur.control import URControl
    from simulators.ur.kinematics import MODELS

    recipes, layers = pallet_spec(args.pallet, list(load_recipes(SHIPPED_RECIPES).recipes), args.layers)
    args.layers = layers
    world = CellWorld(generate_pallet(recipes, seed=args.seed, layers=args.layers))
    if args.board is not None:
        world.lay_board(*args.board)
    layout = world.layout
    arm_model = MODELS[args.model]
    T_pallet_base = invert_transform(layout.T_base_pallet)
    with simulator("ur", "--host", "127.0.0.1", "--model", args.model, "--speedup", str(args.speedup)):
        return _serve(args, world, recipes, arm_model, T_pallet_base, URControl("127.0.0.1"), URControl("127.0.0.1"))


def _serve(
    args: argparse.Namespace,
    world: CellWorld,
    recipes: list,
    arm_model: ArmModel,
    T_pallet_base: np.ndarray,
    arm: URControl,
    camera_arm: URControl,
) -> int:
    """The world, the PLC and the camera beside the UR simulator's process: `arm` is the coupling's link to
    it, `camera_arm` the camera's (each thread its own connection)."""
    from drivers.ur_interface import TOOL_SHIFT
    from simulators.camera.gige import GigECameraSimulator
    from simulators.plc.program import PlcProgram
    from simulators.plc.server import PlcSimulator
    from simulators.scene.views import quadrant_views
    from simulators.scene.world import Sticker, generate_pallet
    from simulators.ur.kinematics import forward

    layout = world.layout
    plc = PlcSimulator("127.0.0.1", 502, 5502, PlcProgram())
    camera_lock = threading.Lock()

    def seen_now() -> tuple[np.ndarray, bool]:
        """Where the camera is and whether the ring light is on, at the moment of the exposure."""
        with camera_lock:
            io = camera_arm.request("io")
        T_pallet_flange = T_pallet_base @ _mm(forward(arm_model, np.array(io["joints"])))
        return T_pallet_flange @ layout.T_flange_camera, bool(io["digital_outputs"] >> layout.light_output & 1)

    camera = GigECameraSimulator(
        world.visible,
        load_camera(args.camera),
        quadrant_views(world.pallet, FIRST_DISTANCE_MM)[0],
        WIDE_OPTICS,
        scene=seen_now,
    )
    lock = threading.Lock()
    state: dict[str, Any] = {
        "closed": False,
        "changed": 0.0,
        "inputs": (False, False),
        "sent": None,
        "pallet_seq": 1,
        "pallets": 1,
        "collisions": [],
        "touching": "",
        "dead_closings": 0,
    }

    def step() -> None:
        io = arm.request("io")
        now, outputs = io["sim_time_s"], io["digital_outputs"]
        T_pallet_flange = T_pallet_base @ _mm(forward(arm_model, np.array(io["joints"])))
        T_pallet_tcp = T_pallet_flange @ layout.T_flange_tcp
        closed = bool(outputs >> TOOL_SHIFT & 1)
        with lock:
            if closed != state["closed"]:
                state["closed"], state["changed"] = closed, now
                if closed:
                    grip = world.close(T_pallet_tcp)
                    state["inputs"] = grip.held
                    if state["dead_closings"]:  # the finger sensors report nothing, whatever the fingers hold
                        state["dead_closings"] -= 1
                        state["inputs"] = (False, False)
                else:
                    world.open(T_pallet_tcp)
                    state["inputs"] = (False, False)
                camera.set_pallet(world.visible)
            if now - state["changed"] >= FINGER_DELAY_S and state["sent"] != state["inputs"]:
                arm.request("set_inputs", tool={str(i): held for i, held in enumerate(state["inputs"])})
                state["sent"] = state["inputs"]
            touched = world.collision(world.tool_points(T_pallet_tcp))
            if touched and touched != state["touching"]:  # on contact; once unlocked, the arm may back out
                arm.fault("protective_stop", reason=f"the tool touched the {touched}")
                state["collisions"].append(touched)
            state["touching"] = touched
            seq = plc.program.snapshot()["plc"]["pallet_seq"]
            if seq != state["pallet_seq"]:  # the PLC brought a new pallet
                state["pallet_seq"] = seq
                world.pallet, world.removed = (
                    generate_pallet(recipes, seed=args.seed + state["pallets"], layers=args.layers),
                    set(),
                )
                state["pallets"] += 1
                camera.set_pallet(world.visible)

    def handle(request: dict[str, Any]) -> dict[str, Any]:
        """truth; a calibration chessboard laid in the cell; and the faults: dead finger sensors for the next
        closings, camera packet loss, a marker of no known type laid on the pallet."""
        cmd = request["cmd"]
        if cmd == "dead_fingers":
            with lock:
                state["dead_closings"] = int(request["closings"])
            return {}
        if cmd == "camera_loss":
            camera.set_lost_ratio(float(request["ratio"]))
            return {}
        if cmd == "foreign_marker":
            with lock:
                world.foreign.append(
                    Sticker(make_transform(np.eye(3), request["at_mm"]), "DICT_4X4_250", int(request["id"]), 30.0)
                )
                camera.set_pallet(world.visible)
            return {}
        if cmd == "lay_board":
            cols, rows = request["squares"]
            board = Chessboard((int(cols), int(rows)), float(request["square_mm"]))
            with lock:
                T_pallet_board = world.lay_board(board, request["centre_mm"], float(request.get("turn_deg", 0.0)))
                camera.set_pallet(world.visible)
            return {"T_pallet_board": T_pallet_board.tolist()}
        if cmd != "truth":
            raise KeyError(
                f"unknown cmd {cmd!r}; expected truth, lay_board, dead_fingers, camera_loss or foreign_marker"
            )
        with lock:
            return {
                **world.truth(),
                "collisions": list(state["collisions"]),
                "pallets": state["pallets"],
                "T_base_pallet": layout.T_base_pallet.tolist(),
                "T_flange_camera": layout.T_flange_camera.tolist(),
                "T_flange_tcp": layout.T_flange_tcp.tolist(),
            }

    control = ControlServer(("127.0.0.1", TWIN_CONTROL_PORT), handle)
    stop = threading.Event()

    def couple() -> None:
        while not stop.wait(STEP_S):
            step()

    plc.start()
    camera.frame(10_000, 0)
    control.start()
    coupling = threading.Thread(target=couple, name="twin", daemon=True)
    coupling.start()
    serve_until_terminated(
        f"cell twin ready: {args.model} on 127.0.0.1, PLC 127.0.0.1:502, GigE camera 127.0.0.1, "
        f"truth 127.0.0.1:{TWIN_CONTROL_PORT}"
    )
    stop.set()
    coupling.join(timeout=2)
    control.close()
    plc.close()
    camera.close()
    arm.close()
    camera_arm.close()
    print("cell twin stopped", flush=True)
    return 0


def board_spec(spec: str) -> tuple[Chessboard, list[float]]:
    """COLSxROWS:SQUARE_MM@X,Y,Z: the squares across and down, their side, and where the board's middle lies."""
    match = re.fullmatch(r"(\d+)x(\d+):([0-9.]+)@(-?[0-9.]+),(-?[0-9.]+),(-?[0-9.]+)", spec)
    try:
        if match is None:
            raise ValueError("not of that form")
        board = Chessboard((int(match.group(1)), int(match.group(2))), float(match.group(3)))
    except ValueError as error:
        raise argparse.ArgumentTypeError(
            f"expected COLSxROWS:SQUARE_MM@X,Y,Z, e.g. 10x7:20@560,370,420; got {spec!r}: {error}"
        ) from None
    return board, [float(match.group(k)) for k in (4, 5, 6)]


def pallet_spec(spec: str | None, recipes: list, layers: int) -> tuple[list, int]:
    """The recipes and layer count a --pallet SPEC asks for; a clear ConfigError for a bad one."""
    if spec is None:
        return recipes, layers
    count, _, names = spec.partition(":")
    if not count.isdigit() or int(count) < 1:
        raise ConfigError("--pallet", "", f"{spec!r}: expected LAYERS or LAYERS:RECIPE[,RECIPE...], LAYERS at least 1")
    if not names:
        return recipes, int(count)
    by_name = {r.name: r for r in recipes}
    unknown = [n for n in names.split(",") if n not in by_name]
    if unknown:
        raise ConfigError(
            "--pallet", "", f"unknown recipe {', '.join(unknown)}; expected one of {', '.join(sorted(by_name))}"
        )
    return [by_name[n] for n in names.split(",")], int(count)


def _mm(T_m: np.ndarray) -> np.ndarray:
    """A transform in metres (the controller's) in millimetres (the world's)."""
    T = T_m.copy()
    T[:3, 3] *= 1000.0
    return T
