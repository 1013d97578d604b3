"""The digital twin in one process, for the in-process test tier: the twin's world and its coupling
(simulators/cell/coupling.py), the UR controller model, the PLC program, the twin camera's renderer and,
if asked, the gripper's pitch-axis drive,
with the cell's devices over them (`devices`) and the simulators' control requests answered without
sockets (`plc`, `twin`, `ur`), as the socket twin's are. No network is used, so no private namespace
is needed; what only the wires do is the socket tier's to test.
"""

from __future__ import annotations

from cell.config import CellConfig
from cell.devices import Devices, axis_of, plc_of
from drivers.ur_kinematics import MODELS
from simulators.axis.drive import TRAVEL_MM, Drive
from simulators.axis.inprocess import DriveClient
from simulators.cell.commissioning import drawn, ideal
from simulators.cell.coupling import Coupling
from simulators.cell.world import CellWorld
from simulators.control import DirectControl
from simulators.inprocess.camera import RenderedCamera
from simulators.inprocess.robot import ModelRobot
from simulators.plc.inprocess import ProgramClient
from simulators.plc.program import PlcProgram, holder_spacings
from simulators.plc.server import PlcControl
from simulators.scene.lenses import WIDE_OPTICS
from simulators.scene.world import generate_pallet
from simulators.ur.control import DirectURControl
from simulators.ur.controller import Controller
from simulators.ur.servers import ControllerControl, Faults
from vision.config import WIDE_CAMERA, load_camera
from vision.recipes import Recipe


class InProcessCell:
    def __init__(
        self,
        config: CellConfig,
        recipes: list[Recipe],
        seed: int,
        layers: int,
        speedup: float,
        model: str = "ur10e",
        ideal_world: bool = False,
    ) -> None:
        """The gripper is the one `config` names: with devices.pitch_axis, its spacing set by a servo drive
        (on the arm's clock); without, fixed fingers."""
        commissioning = ideal(seed) if ideal_world else drawn(seed)
        world = CellWorld(generate_pallet(recipes, seed=seed, layers=layers))
        self.arm = Controller(model, speedup)
        self.ur = DirectURControl(ControllerControl(self.arm, Faults()).handle)
        self.program = PlcProgram(holder_spacings=holder_spacings(recipes))
        self.plc = DirectControl(PlcControl(self.program).handle)
        self.coupling = Coupling(world, recipes, seed, layers, MODELS[model], self.ur, self.program, commissioning)
        self.twin = DirectControl(self.coupling.handle)
        self.camera = RenderedCamera(
            commissioning.camera(load_camera(WIDE_CAMERA)),
            WIDE_OPTICS,
            world.visible,
            lambda: self.coupling.seen_from(self.ur.request("io")),
        )
        self.coupling.camera = self.camera
        self.drive: Drive | None = None
        axis = None
        if config.file.devices.pitch_axis is not None:
            self.drive = Drive(self.arm.now)
            world.axis_spacing, world.axis_travel_mm = self.drive.true_mm, TRAVEL_MM
            axis = axis_of(config, DriveClient(self.drive))
        self.devices = Devices(plc_of(config, ProgramClient(self.program)), ModelRobot(self.arm), self.camera, axis)

    def start(self) -> None:
        self.arm.start()
        self.program.start()
        self.coupling.start()

    def close(self) -> None:
        self.coupling.close()
        self.camera.close()
        self.program.close()
        self.arm.close()
