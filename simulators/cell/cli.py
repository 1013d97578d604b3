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
pallet wall or the conveyor into a protective stop. The gripper's finger spacing is a CiA 402 servo
drive's (Modbus TCP 127.0.0.1:1502, control 5700), or with `--fixed-fingers` set for each wicket type.
The twin's own control socket (127.0.0.1:5600) reports the truth. It runs inside a private network
namespace only (the camera speaks GigE Vision).
"""

from __future__ import annotations

import argparse
import re

from simulators.lifecycle import serve_until_terminated
from simulators.scene.world import Chessboard
from vision.config import SHIPPED_RECIPES, WIDE_CAMERA, load_camera, load_recipes
from vision.errors import ConfigError


def main(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=7, help="seed of the first pallet; each new pallet takes the next")
    parser.add_argument("--layers", type=int, default=2)
    parser.add_argument(
        "--pallet",
        metavar="SPEC",
        help="LAYERS or LAYERS:RECIPE[,RECIPE...]: how many layers, "
        "each drawn from these recipes (default: all of --types)",
    )
    parser.add_argument(
        "--types",
        default=str(SHIPPED_RECIPES),
        metavar="DIR",
        help="the wicket types the pallets are made of, as recipe YAMLs: the twin's truth (default: the shipped "
        "recipes; new-types/ holds types none of them has, to teach)",
    )
    parser.add_argument(
        "--still",
        action="store_true",
        help="the first pallet one still wicket of the first type of --pallet alone, its marker on the pallet's "
        "middle one layer up: as an integrator lays one out to teach its type (`recipe teach --config`)",
    )
    parser.add_argument("--camera", default=str(WIDE_CAMERA))
    parser.add_argument("--model", default="ur10e")
    parser.add_argument("--speedup", type=float, default=1.0)
    parser.add_argument(
        "--ideal",
        action="store_true",
        help="the exact world: no commissioning errors between the cell's files and the twin's truth",
    )
    parser.add_argument(
        "--fixed-fingers",
        action="store_true",
        help="a gripper without its pitch axis, the fingers set for each wicket type at changeover. Without it "
        "a CiA 402 servo drive sets the finger spacing (Modbus TCP 1502, control 5700; docs/pitch-axis.md) "
        "and the fingers stand where the drive truly is",
    )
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
    from drivers.ur_kinematics import MODELS
    from simulators.cell.commissioning import drawn, ideal
    from simulators.cell.twin import AXIS_PORT, HOST, PLC_PORT, TWIN_CONTROL_PORT, CellTwin
    from simulators.cell.world import CellWorld
    from simulators.process import simulator
    from simulators.scene.world import generate_pallet, still_pallet
    from simulators.ur.control import URControl

    recipes, layers = pallet_spec(args.pallet, list(load_recipes(args.types).recipes), args.layers)
    args.layers = layers
    first = (
        still_pallet(recipes[0], yaw_deg=float(args.seed % 360), seed=args.seed)
        if args.still
        else generate_pallet(recipes, seed=args.seed, layers=args.layers)
    )
    world = CellWorld(first)
    if args.board is not None:
        world.lay_board(*args.board)
    with simulator("ur", "--host", HOST, "--model", args.model, "--speedup", str(args.speedup)):
        twin = CellTwin(
            world,
            recipes,
            args.seed,
            args.layers,
            load_camera(args.camera),
            MODELS[args.model],
            URControl(HOST),
            URControl(HOST),
            ideal(args.seed) if args.ideal else drawn(args.seed),
            None if args.fixed_fingers else args.speedup,
        )
        twin.start()
        serve_until_terminated(
            f"cell twin ready ({'the ideal world' if args.ideal else 'commissioning errors drawn from the seed'}): "
            f"{args.model} on {HOST}, PLC {HOST}:{PLC_PORT}, GigE camera {HOST}, "
            + ("fixed fingers, " if args.fixed_fingers else f"pitch axis {HOST}:{AXIS_PORT}, ")
            + f"truth {HOST}:{TWIN_CONTROL_PORT}"
        )
        twin.close()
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
