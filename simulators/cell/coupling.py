"""The digital twin's world coupled to the arm: the physics every twin tier shares (the socket twin of
`wicket-cell sim cell`, simulators/cell/twin.py, and the in-process cell, simulators/inprocess/cell.py).

Every 20 ms the coupling reads the arm's joints and outputs as a physical world would see them: the
fingers close on the true pins (sensors after the fingers' travel), a held wicket moves with the tool,
a release over the conveyor is judged, and a pallet the PLC brings is a new one. On a thread of its
own, the sweep follows the arm's path cycle by cycle: a touch is a protective stop, a zone bit that
lies a violation. The camera is told what it sees of the world.
"""

from __future__ import annotations

import itertools
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np

from drivers.plc_interface import ZONE_CONVEYOR_CLEAR, ZONE_PALLET_CLEAR
from drivers.ur_interface import TOOL_SHIFT
from drivers.ur_kinematics import ArmModel, forward, link_frames
from simulators.cell.commissioning import Commissioning
from simulators.cell.pushes import PinPushes, PinResponse
from simulators.cell.world import CellWorld
from simulators.control import SimulatorControl
from simulators.plc.program import PlcProgram
from simulators.scene.world import Chessboard, Pallet, Sticker, generate_pallet
from simulators.ur.fingers import Fingers
from vision.geometry import invert_transform, make_transform, scaled
from vision.recipes import Recipe

STEP_S = 0.02  # the coupling looks at the arm 50 times a second: five times within the fingers' travel
SWEEP_BATCH = 50  # path samples swept per step at most (some 10 ms): the grip's sensors never wait on a backlog
SWEEP_STEP_RAD = 0.004  # between two path samples farther apart, the arm is checked at this joint step (~5 mm)
CATCH_UP_BATCHES = 400  # an exposure sweeps the path up to its moment first: this many batches at most
ZONE_BITS = {"pallet": ZONE_PALLET_CLEAR, "conveyor": ZONE_CONVEYOR_CLEAR}


class Scenery(Protocol):
    """What the twin's camera needs of the world: what it sees, and how many packets it loses."""

    def set_pallet(self, pallet: Pallet) -> None: ...

    def set_lost_ratio(self, ratio: float) -> None: ...

    def render_spans(self) -> list[tuple[float, float]]: ...  # wall-clock start and end of the latest renders


@dataclass
class _Gripper:
    """The fingers and what the twin last told the controller they sense."""

    fingers: Fingers = field(default_factory=Fingers)
    inputs: tuple[bool, bool] = (False, False)  # what the sensors show once the fingers arrive
    sent: tuple[bool, bool] | None = None
    dead_closings: int = 0  # fault: the sensors report nothing for this many closings


class Coupling:
    """`arm` is the UR controller's control requests (over its socket, or answered in this process),
    `program` the PLC's, `camera` what renders the world."""

    def __init__(
        self,
        world: CellWorld,
        recipes: list[Recipe],
        seed: int,
        layers: int,
        arm_model: ArmModel,
        arm: SimulatorControl,
        program: PlcProgram,
        commissioning: Commissioning,
        sweeper: SimulatorControl | None = None,
    ) -> None:
        """`sweeper`: the sweep's own link to the arm's controller (one per thread), by default `arm`."""
        self.world, self.recipes, self.seed, self.layers = world, recipes, seed, layers
        self.commissioning = commissioning
        self.files = world.layout  # the layout as the cell's files give it; the world's truth is off it
        self.arm_model, self.arm, self.program = arm_model, arm, program
        self.sweeper = sweeper or arm
        self.camera: Scenery | None = None  # set by the owner, once its camera exists
        self.pin_response = PinResponse()
        self.push_record: list[dict[str, Any]] = []  # every push a finger made on a pin, of every pallet
        self._stand_pallet(1)
        self.gripper = _Gripper()
        self.pallet_seq, self.pallets = 1, 1
        self.collisions: list[str] = []
        self.touching = False
        self.zone_violations: list[dict[str, Any]] = []  # the tool in a zone while its bit told the PLC it was clear
        self._lying: set[str] = set()
        self.path_seq = 0  # the last of the arm's path samples swept
        self._last_sample: tuple[float, list[float]] | None = None
        self.sweep_gaps = 0  # steps that found samples of the path already gone from the controller's buffer
        self._lock = threading.Lock()  # the coupling against the control requests
        self._sweep_lock = threading.Lock()  # the sweep's thread against an exposure catching up
        self._stop = threading.Event()
        self._threads = [
            threading.Thread(target=self._loop, args=(self.step,), name="twin", daemon=True),
            threading.Thread(target=self._loop, args=(self.sweep_step,), name="twin-sweep", daemon=True),
        ]  # the sweep in a thread of its own: the grip's sensors never wait on it

    def _stand_pallet(self, number: int) -> None:
        """The world's true layout with pallet `number` where the line stood it: the camera and the fingers
        where they truly are on the flange, the pallet frame displaced, the reference marker (fixed in the
        cell, not on the pallet) where it always was."""
        files, errors = self.files, self.commissioning
        displacement = errors.T_pallet_displacement(number)
        self.layout = replace(
            files,
            T_flange_camera=files.T_flange_camera @ errors.T_camera_error,
            T_flange_tcp=files.T_flange_tcp @ errors.T_tcp_error,
            T_base_pallet=files.T_base_pallet @ displacement,
            T_pallet_cell=invert_transform(displacement),
            reference=replace(
                files.reference, T_pallet_marker=invert_transform(displacement) @ files.reference.T_pallet_marker
            ),
        )
        self.world.layout = self.layout
        self.T_pallet_base = invert_transform(self.layout.T_base_pallet)
        self.pushes = PinPushes(
            self.pin_response,
            (self.seed, number),
            self.world.pallet.layer_height_mm,
            self.layout.capture_tolerance_mm,
            self.layout.finger_radius_mm,
            record=self.push_record,
        )

    def start(self) -> None:
        for thread in self._threads:
            thread.start()

    def close(self) -> None:
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=2)

    def _loop(self, step: Callable[[], None]) -> None:
        while not self._stop.wait(STEP_S):
            step()

    def _show(self) -> None:
        if self.camera is not None:
            self.camera.set_pallet(self.world.visible)

    def _tcp(self, joints: list[float]) -> tuple[np.ndarray, np.ndarray]:
        """The flange and the tool centre point in the pallet frame, mm."""
        T_pallet_flange = self.T_pallet_base @ scaled(forward(self.arm_model, np.array(joints)), 1000.0)
        return T_pallet_flange, T_pallet_flange @ self.layout.T_flange_tcp

    def seen_from(self, io: dict[str, Any]) -> tuple[np.ndarray, bool]:
        """Where the camera is and whether the ring light is on, by the arm's `io` at the exposure; the path
        swept up to then first, so that a pin a finger has just pushed is seen where it now stands."""
        for _ in range(CATCH_UP_BATCHES):
            if not self.sweep_step():
                break
        T_pallet_flange, _ = self._tcp(io["joints"])
        light = bool(io["digital_outputs"] >> self.layout.light_output & 1)
        return T_pallet_flange @ self.layout.T_flange_camera, light

    def step(self) -> None:
        words = self.program.snapshot()["plc"]
        io = self.arm.request("io")
        now, outputs = io["sim_time_s"], io["digital_outputs"]
        _, T_pallet_tcp = self._tcp(io["joints"])
        gripper, world = self.gripper, self.world
        with self._lock:
            world.holder_spacing_mm = words["holder_spacing_ds"] / 10 or None
            if gripper.fingers.valve(bool(outputs >> TOOL_SHIFT & 1), now):
                if gripper.fingers.closed:
                    gripper.inputs = world.close(T_pallet_tcp).held
                    if gripper.dead_closings:  # the finger sensors report nothing, whatever the fingers hold
                        gripper.dead_closings -= 1
                        gripper.inputs = (False, False)
                else:
                    released = world.open(T_pallet_tcp)
                    if released is not None:  # when, on both clocks: the benches' cycle runs release to release
                        released |= {"wall_s": time.monotonic(), "sim_s": now}
                    gripper.inputs = (False, False)
                self._show()
            if gripper.fingers.arrived(now) and gripper.sent != gripper.inputs:
                self.arm.request("set_inputs", tool={str(i): held for i, held in enumerate(gripper.inputs)})
                gripper.sent = gripper.inputs
            if words["pallet_seq"] != self.pallet_seq:  # the PLC brought a new pallet
                self.pallet_seq = words["pallet_seq"]
                pallet = generate_pallet(self.recipes, seed=self.seed + self.pallets, layers=self.layers)
                world.pallet, world.removed = pallet, set()
                world.pallet_number += 1
                self.pallets += 1
                self._stand_pallet(self.pallets)
                self._show()

    def sweep_step(self) -> bool:
        """The tool and the arm swept along the controller cycles since the last sweep, a batch at a time (and
        between two cycles far apart, at points no more than SWEEP_STEP_RAD apart): a touch is a protective
        stop, a tool inside a zone whose bit says clear a zone violation, a finger against a pin a push.
        True when it swept a whole batch: more may be waiting."""
        with self._sweep_lock:
            return self._sweep_batch()

    def _sweep_batch(self) -> bool:
        path = self.sweeper.request("path", since=self.path_seq, limit=SWEEP_BATCH)
        if path["lost"]:
            self.sweep_gaps += 1
        samples = path["samples"]
        if not samples:
            return False
        self.path_seq = samples[-1][0]
        joints = [s[2] for s in samples]
        walls = [s[1] for s in samples]
        if self._last_sample is not None:
            joints, walls = [self._last_sample[1], *joints], [self._last_sample[0], *walls]
        self._last_sample = (walls[-1], joints[-1])
        dense_joints, dense_walls = [joints[0]], [walls[0]]
        for (q0, w0), (q1, w1) in itertools.pairwise(zip(joints, walls, strict=True)):
            steps = max(1, int(np.ceil(np.max(np.abs(np.subtract(q1, q0))) / SWEEP_STEP_RAD)))
            for k in range(1, steps + 1):
                share = k / steps
                dense_joints.append((np.asarray(q0) + share * (np.subtract(q1, q0))).tolist())
                dense_walls.append(w0 + share * (w1 - w0))
        frames = [link_frames(self.arm_model, np.array(q)) for q in dense_joints]
        with self._lock:  # the world as it stands now (a grip or a new pallet changes it)
            self._judge_sweep(frames, dense_walls)
        return len(samples) == SWEEP_BATCH

    def _judge_sweep(self, frames: list[list[np.ndarray]], dense_walls: list[float]) -> None:
        flanges = np.array([self.T_pallet_base @ scaled(f[-1], 1000.0) for f in frames])
        arm = np.array([[(self.T_pallet_base @ scaled(f[i], 1000.0))[:3, 3] for i in (1, 2, 3, 4)] for f in frames])
        found = self.world.touch(flanges, arm)
        if found is not None and not self.touching:  # on contact; once unlocked, the arm may back out
            self.sweeper.fault("protective_stop", reason=found[1])
            tcp = (flanges[found[0]] @ self.layout.T_flange_tcp)[:3, 3]
            self.collisions.append(f"{found[1]} (the TCP at {tcp[0]:.0f}, {tcp[1]:.0f}, {tcp[2]:.0f} mm)")
        self.touching = self.world.touch(flanges[-1:], arm[-1:]) is not None
        points = self.world.tool_points_along(flanges)
        inside = self.world.zones_along(points)
        for k, wall in enumerate(dense_walls):
            occupied = {zone for zone, flags in inside.items() if flags[k]}
            told = self.program.zones_at(wall) if occupied else 0
            lying = {zone for zone in occupied if told & ZONE_BITS[zone]}
            for zone in lying - self._lying:
                self.zone_violations.append(
                    {"zone": zone, "wall_s": wall, "zones_told": told, "tcp_mm": points[k, 0].tolist()}
                )
            self._lying = lying
        bodies = self.world.bodies(flanges)
        gone = self.world.removed | ({self.world.held.index} if self.world.held is not None else set())
        pushed = self.pushes.sweep(self.world.pallet, gone, [bodies[f][:2] for f in ("finger 1", "finger 2")])
        if pushed is not None:
            self.world.pallet = pushed
            self._show()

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
            if self.camera is not None:
                self.camera.set_lost_ratio(float(request["ratio"]))
            return {}
        if cmd == "foreign_marker":
            with self._lock:
                at = make_transform(np.eye(3), request["at_mm"])
                self.world.foreign.append(Sticker(at, "DICT_4X4_250", int(request["id"]), 30.0))
                self._show()
            return {}
        if cmd == "lay_board":
            cols, rows = request["squares"]
            board = Chessboard((int(cols), int(rows)), float(request["square_mm"]))
            with self._lock:
                T_pallet_board = self.world.lay_board(board, request["centre_mm"], float(request.get("turn_deg", 0.0)))
                self._show()
            return {"T_pallet_board": T_pallet_board.tolist()}
        if cmd != "truth":
            raise KeyError(
                f"unknown cmd {cmd!r}; expected truth, lay_board, dead_fingers, camera_loss or foreign_marker"
            )
        with self._lock:
            return {
                **self.world.truth(),
                "collisions": list(self.collisions),
                "zone_violations": list(self.zone_violations),
                "pushes": list(self.push_record),
                "renders": self.camera.render_spans() if self.camera is not None else [],
                "sweep_gaps": self.sweep_gaps,
                "pallets": self.pallets,
                "commissioning": self.commissioning.summary(),
                "T_base_pallet": self.layout.T_base_pallet.tolist(),
                "T_flange_camera": self.layout.T_flange_camera.tolist(),
                "T_flange_tcp": self.layout.T_flange_tcp.tolist(),
            }
