"""The digital twin as one object: a pallet world, the PLC and the GigE camera on it, coupled to the UR
simulator's process through its control socket (`wicket-cell sim cell` serves it; docs/simulator.md).

Every 20 ms the coupling reads the arm's joints and outputs as a physical world would see them: the
fingers close on the true pins (sensors after the fingers' travel), a held wicket moves with the tool,
a release over the conveyor is judged, the tool touching a wall or the conveyor is a protective stop,
and a pallet the PLC brings is a new one. The camera exposes from where the flange and the hand-eye
transform put it at that moment, lit when the ring light's output is on.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from drivers.ur_interface import TOOL_SHIFT
from simulators.cell.world import CellWorld
from simulators.control import ControlServer
from simulators.plc.program import PlcProgram
from simulators.plc.server import PlcSimulator
from simulators.scene.lenses import FIRST_DISTANCE_MM, WIDE_OPTICS
from simulators.scene.views import quadrant_views
from simulators.scene.world import Chessboard, Sticker, generate_pallet
from simulators.ur.control import URControl
from simulators.ur.fingers import Fingers
from simulators.ur.kinematics import ArmModel, forward
from vision.camera import CameraModel
from vision.geometry import invert_transform, make_transform
from vision.recipes import Recipe

HOST = "127.0.0.1"
PLC_PORT, PLC_CONTROL_PORT = 502, 5502
TWIN_CONTROL_PORT = 5600
STEP_S = 0.02  # the coupling looks at the arm 50 times a second: five times within the fingers' travel


@dataclass
class _Gripper:
    """The fingers and what the twin last told the controller they sense."""

    fingers: Fingers = field(default_factory=Fingers)
    inputs: tuple[bool, bool] = (False, False)  # what the sensors show once the fingers arrive
    sent: tuple[bool, bool] | None = None
    dead_closings: int = 0  # fault: the sensors report nothing for this many closings


class CellTwin:
    """The world, the PLC and the camera beside the UR simulator: `arm` is the coupling's link to it,
    `camera_arm` the camera's (each thread its own connection)."""

    def __init__(
        self,
        world: CellWorld,
        recipes: list[Recipe],
        seed: int,
        layers: int,
        camera: CameraModel,
        arm_model: ArmModel,
        arm: URControl,
        camera_arm: URControl,
    ) -> None:
        self.world, self.recipes, self.seed, self.layers = world, recipes, seed, layers
        self.layout = world.layout
        self.arm_model, self.arm, self.camera_arm = arm_model, arm, camera_arm
        self.T_pallet_base = invert_transform(self.layout.T_base_pallet)
        from simulators.camera.gige import GigECameraSimulator  # loads Aravis: only where a twin runs

        self.plc = PlcSimulator(HOST, PLC_PORT, PLC_CONTROL_PORT, PlcProgram())
        self.camera = GigECameraSimulator(
            world.visible,
            camera,
            quadrant_views(world.pallet, FIRST_DISTANCE_MM)[0],
            WIDE_OPTICS,
            scene=self.seen_now,
        )
        self.control = ControlServer((HOST, TWIN_CONTROL_PORT), self.handle)
        self.gripper = _Gripper()
        self.pallet_seq, self.pallets = 1, 1
        self.collisions: list[str] = []
        self.touching = ""
        self._lock = threading.Lock()  # the coupling against the control socket's requests
        self._camera_lock = threading.Lock()
        self._stop = threading.Event()
        self._coupling = threading.Thread(target=self._couple, name="twin", daemon=True)

    # ------------------------------------------------------------------ life cycle
    def start(self) -> None:
        self.plc.start()
        self.camera.frame(10_000, 0)
        self.control.start()
        self._coupling.start()

    def close(self) -> None:
        self._stop.set()
        self._coupling.join(timeout=2)
        self.control.close()
        self.plc.close()
        self.camera.close()
        self.arm.close()
        self.camera_arm.close()

    def _couple(self) -> None:
        while not self._stop.wait(STEP_S):
            self.step()

    # ------------------------------------------------------------------ the world's physics
    def _tcp(self, joints: list[float]) -> tuple[np.ndarray, np.ndarray]:
        """The flange and the tool centre point in the pallet frame, mm."""
        T_pallet_flange = self.T_pallet_base @ _mm(forward(self.arm_model, np.array(joints)))
        return T_pallet_flange, T_pallet_flange @ self.layout.T_flange_tcp

    def seen_now(self) -> tuple[np.ndarray, bool]:
        """Where the camera is and whether the ring light is on, at the moment of the exposure."""
        with self._camera_lock:
            io = self.camera_arm.request("io")
        T_pallet_flange, _ = self._tcp(io["joints"])
        light = bool(io["digital_outputs"] >> self.layout.light_output & 1)
        return T_pallet_flange @ self.layout.T_flange_camera, light

    def step(self) -> None:
        io = self.arm.request("io")
        now, outputs = io["sim_time_s"], io["digital_outputs"]
        _, T_pallet_tcp = self._tcp(io["joints"])
        gripper, world = self.gripper, self.world
        with self._lock:
            if gripper.fingers.valve(bool(outputs >> TOOL_SHIFT & 1), now):
                if gripper.fingers.closed:
                    gripper.inputs = world.close(T_pallet_tcp).held
                    if gripper.dead_closings:  # the finger sensors report nothing, whatever the fingers hold
                        gripper.dead_closings -= 1
                        gripper.inputs = (False, False)
                else:
                    world.open(T_pallet_tcp)
                    gripper.inputs = (False, False)
                self.camera.set_pallet(world.visible)
            if gripper.fingers.arrived(now) and gripper.sent != gripper.inputs:
                self.arm.request("set_inputs", tool={str(i): held for i, held in enumerate(gripper.inputs)})
                gripper.sent = gripper.inputs
            touched = world.collision(world.tool_points(T_pallet_tcp))
            if touched and touched != self.touching:  # on contact; once unlocked, the arm may back out
                self.arm.fault("protective_stop", reason=f"the tool touched the {touched}")
                self.collisions.append(touched)
            self.touching = touched
            seq = self.plc.program.snapshot()["plc"]["pallet_seq"]
            if seq != self.pallet_seq:  # the PLC brought a new pallet
                self.pallet_seq = seq
                pallet = generate_pallet(self.recipes, seed=self.seed + self.pallets, layers=self.layers)
                world.pallet, world.removed = pallet, set()
                self.pallets += 1
                self.camera.set_pallet(world.visible)

    # ------------------------------------------------------------------ the control socket
    def handle(self, request: dict[str, Any]) -> dict[str, Any]:
        """truth; a calibration chessboard laid in the cell; and the faults: dead finger sensors for the next
        closings, camera packet loss, a marker of no known type laid on the pallet."""
        cmd = request["cmd"]
        if cmd == "dead_fingers":
            with self._lock:
                self.gripper.dead_closings = int(request["closings"])
            return {}
        if cmd == "camera_loss":
            self.camera.set_lost_ratio(float(request["ratio"]))
            return {}
        if cmd == "foreign_marker":
            with self._lock:
                at = make_transform(np.eye(3), request["at_mm"])
                self.world.foreign.append(Sticker(at, "DICT_4X4_250", int(request["id"]), 30.0))
                self.camera.set_pallet(self.world.visible)
            return {}
        if cmd == "lay_board":
            cols, rows = request["squares"]
            board = Chessboard((int(cols), int(rows)), float(request["square_mm"]))
            with self._lock:
                T_pallet_board = self.world.lay_board(board, request["centre_mm"], float(request.get("turn_deg", 0.0)))
                self.camera.set_pallet(self.world.visible)
            return {"T_pallet_board": T_pallet_board.tolist()}
        if cmd != "truth":
            raise KeyError(
                f"unknown cmd {cmd!r}; expected truth, lay_board, dead_fingers, camera_loss or foreign_marker"
            )
        with self._lock:
            return {
                **self.world.truth(),
                "collisions": list(self.collisions),
                "pallets": self.pallets,
                "T_base_pallet": self.layout.T_base_pallet.tolist(),
                "T_flange_camera": self.layout.T_flange_camera.tolist(),
                "T_flange_tcp": self.layout.T_flange_tcp.tolist(),
            }


def _mm(T_m: np.ndarray) -> np.ndarray:
    """A transform in metres (the controller's) in millimetres (the world's)."""
    T = T_m.copy()
    T[:3, 3] *= 1000.0
    return T
