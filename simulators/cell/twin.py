"""The digital twin served on sockets (`wicket-cell sim cell`; docs/simulator.md): the world's coupling
(simulators/cell/coupling.py), the PLC program behind its Modbus server, the GigE camera, and the
truth's control socket, beside the UR simulator's process.
"""

from __future__ import annotations

import threading

import numpy as np

from drivers.ur_kinematics import ArmModel
from simulators.axis.drive import TRAVEL_MM, Drive
from simulators.axis.server import AxisSimulator, wall_clock
from simulators.cell.commissioning import Commissioning
from simulators.cell.coupling import Coupling
from simulators.cell.world import CellWorld
from simulators.control import ControlServer
from simulators.plc.program import PlcProgram, holder_spacings
from simulators.plc.server import PlcSimulator
from simulators.scene.lenses import FIRST_DISTANCE_MM, WIDE_OPTICS
from simulators.scene.views import quadrant_views
from simulators.ur.control import URControl
from vision.camera import CameraModel
from vision.recipes import Recipe

HOST = "127.0.0.1"
PLC_PORT, PLC_CONTROL_PORT = 502, 5502
AXIS_PORT, AXIS_CONTROL_PORT = 1502, 5700
TWIN_CONTROL_PORT = 5600


class CellTwin:
    """`arm` is the coupling's link to the UR simulator, `camera_arm` the camera's (each thread its own
    connection)."""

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
        commissioning: Commissioning,
        pitch_axis_speedup: float | None = None,
    ) -> None:
        """`camera` is the cell's camera file: the twin's camera is as `commissioning` says it truly is.
        `pitch_axis_speedup`: the gripper has a pitch axis, its drive's clock that much faster than the wall
        (the arm's speed-up); None: fixed fingers."""
        from simulators.camera.gige import GigECameraSimulator  # loads Aravis: only where a twin runs

        program = PlcProgram(holder_spacings=holder_spacings(recipes))
        self.coupling = Coupling(world, recipes, seed, layers, arm_model, arm, program, commissioning, URControl(HOST))
        self.camera_arm = camera_arm
        self.plc = PlcSimulator(HOST, PLC_PORT, PLC_CONTROL_PORT, program)
        self.camera = GigECameraSimulator(
            world.visible,
            commissioning.camera(camera),
            quadrant_views(world.pallet, FIRST_DISTANCE_MM)[0],
            WIDE_OPTICS,
            scene=self.seen_now,
        )
        self.coupling.camera = self.camera
        self.control = ControlServer((HOST, TWIN_CONTROL_PORT), self.coupling.handle)
        self._camera_lock = threading.Lock()
        self.axis: AxisSimulator | None = None
        if pitch_axis_speedup is not None:
            drive = Drive(wall_clock(pitch_axis_speedup))
            self.axis = AxisSimulator(HOST, AXIS_PORT, AXIS_CONTROL_PORT, drive)
            world.axis_spacing, world.axis_travel_mm = drive.true_mm, TRAVEL_MM

    def seen_now(self) -> tuple[np.ndarray, bool]:
        """Where the camera is and whether the ring light is on, at the moment of the exposure."""
        with self._camera_lock:
            io = self.camera_arm.request("io")
        return self.coupling.seen_from(io)

    def start(self) -> None:
        self.plc.start()
        if self.axis is not None:
            self.axis.start()
        self.camera.frame(10_000, 0)
        self.control.start()
        self.coupling.start()

    def close(self) -> None:
        self.coupling.close()
        self.control.close()
        self.plc.close()
        if self.axis is not None:
            self.axis.close()
        self.camera.close()
        self.coupling.arm.close()
        self.coupling.sweeper.close()
        self.camera_arm.close()
