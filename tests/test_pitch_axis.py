"""The pitch axis: the CiA 402 driver (pymodbus) against the drive simulator's Modbus TCP server on loopback,
and the drive model's state machine and motion on a clock the test sets."""

from __future__ import annotations

import socket
from collections.abc import Iterator
from types import SimpleNamespace

import numpy as np
import pytest
from pymodbus.client import ModbusTcpClient

from cell.config import load_cell
from cell.fingers import Fingers
from cell.pick import PickCycle
from drivers.axis_interface import (
    ENABLE_OPERATION,
    SHUTDOWN,
    SWITCH_ON,
    Control,
    DriveState,
    ErrorCode,
    OperationMode,
    Register,
    Status,
    drive_state,
    split32,
)
from drivers.errors import CommandRefused, DeviceTimeout
from drivers.pitch_axis import AxisFault, AxisNotHomed, AxisSettings, Cia402Axis
from simulators.axis.drive import TRAVEL_MM, Drive
from simulators.axis.server import AxisSimulator, wall_clock
from simulators.harness.run import TWIN_CONFIG
from simulators.inprocess.cell import InProcessCell
from simulators.inprocess.robot import ModelRobot
from simulators.ur.controller import Controller
from vision.config import SHIPPED_RECIPES, load_recipes
from vision.geometry import invert_transform, make_transform
from vision.grip import CommonGrip, fit_grip

SPEEDUP = 20.0  # the drive is evaluated in closed form: any speed-up is exact, however slow the machine


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


class HeldClock:
    """The drive's clock at SPEEDUP that a test can hold still, so that a move cannot end behind its back."""

    def __init__(self) -> None:
        self._wall = wall_clock(SPEEDUP)
        self._held_at: float | None = None
        self._lost_s = 0.0

    def __call__(self) -> float:
        return self._held_at if self._held_at is not None else self._wall() - self._lost_s

    def hold(self) -> None:
        self._held_at = self()

    def go_on(self) -> None:
        assert self._held_at is not None
        self._lost_s = self._wall() - self._held_at
        self._held_at = None


@pytest.fixture()
def rig() -> Iterator[tuple[Cia402Axis, AxisSimulator]]:
    port = _free_port()
    simulator = AxisSimulator("127.0.0.1", port, _free_port(), Drive(HeldClock(), position_mm=400.0))
    simulator.start()
    axis = Cia402Axis(AxisSettings("127.0.0.1", port, timeout_s=2.0))  # generous: a loaded machine answers late
    axis.connect()
    try:
        yield axis, simulator
    finally:
        axis.close()
        simulator.close()


def test_enabled_homed_and_moved_the_axis_stands_where_it_was_sent(rig) -> None:
    axis, simulator = rig
    assert axis.status().state == DriveState.SWITCH_ON_DISABLED
    axis.enable()
    assert axis.status().state == DriveState.OPERATION_ENABLED
    assert axis.status().position_mm != pytest.approx(400.0, abs=1.0)  # unhomed: the encoder counts from power-up
    with pytest.raises(AxisNotHomed):
        axis.start_move(300.0)
    axis.home()
    assert axis.status().position_mm == pytest.approx(TRAVEL_MM[0], abs=0.01)
    assert simulator.drive.true_mm() == pytest.approx(TRAVEL_MM[0], abs=0.01)
    clock = simulator.drive.clock
    clock.hold()
    axis.start_move(612.5)
    assert axis.status().moving  # it returns once the set-point is taken: the arm moves meanwhile
    clock.go_on()
    assert axis.wait_until_there(612.5) == pytest.approx(612.5, abs=0.01)
    assert simulator.drive.true_mm() == pytest.approx(612.5, abs=0.01)


def test_a_spacing_beyond_the_travel_is_refused_before_anything_moves(rig) -> None:
    axis, simulator = rig
    axis.enable()
    axis.home()
    with pytest.raises(CommandRefused, match="beyond the travel"):
        axis.start_move(720.0)
    assert simulator.drive.snapshot()["setpoints"] == 0


def test_a_jammed_carriage_is_a_following_error_fault_and_reset_recovers(rig) -> None:
    axis, simulator = rig
    axis.enable()
    axis.home()
    simulator.answers.handle({"cmd": "fault", "name": "jam"})
    with pytest.raises(AxisFault, match="0x8611") as raised:  # a slow poll may see it already while starting
        axis.start_move(500.0)
        axis.wait_until_there(500.0)
    assert raised.value.code == ErrorCode.FOLLOWING_ERROR
    assert axis.status().state in (DriveState.FAULT_REACTION_ACTIVE, DriveState.FAULT)  # braked, power stage off
    simulator.answers.handle({"cmd": "fault", "name": "jam", "on": False})
    axis.reset()
    assert axis.status().state == DriveState.OPERATION_ENABLED
    axis.start_move(250.0)
    assert axis.wait_until_there(250.0) == pytest.approx(250.0, abs=0.01)


def test_a_drive_fault_names_its_code_and_a_lost_position_asks_for_homing(rig) -> None:
    axis, simulator = rig
    axis.enable()
    axis.home()
    simulator.answers.handle({"cmd": "fault", "name": "drive_fault", "code": int(ErrorCode.OVERCURRENT)})
    with pytest.raises(AxisFault, match="overcurrent"):
        axis.start_move(300.0)
    axis.reset()
    simulator.answers.handle({"cmd": "fault", "name": "lose_home"})
    axis.enable()
    with pytest.raises(AxisNotHomed):
        axis.start_move(300.0)
    assert not axis.homed
    axis.home()
    axis.start_move(300.0)
    assert axis.wait_until_there(300.0) == pytest.approx(300.0, abs=0.01)


def test_a_silent_drive_is_a_timeout_and_its_own_objects_are_not_written(rig) -> None:
    axis, simulator = rig
    raw = ModbusTcpClient("127.0.0.1", port=simulator.modbus.address[1], timeout=1, retries=0)
    raw.connect()
    try:
        assert raw.write_registers(int(Register.STATUSWORD), [0x27], device_id=1).isError()
    finally:
        raw.close()
    simulator.answers.handle({"cmd": "fault", "name": "silent"})
    with pytest.raises(DeviceTimeout):
        axis.status()


def test_reset_enables_the_axis_acknowledges_its_fault_and_homes_it_only_when_it_lost_its_position(rig) -> None:
    axis, simulator = rig
    motion = SimpleNamespace(finger_span_mm=(120.0, 640.0))
    fingers = Fingers(motion, axis, (100.0, 700.0))  # type: ignore[arg-type]  # Fingers.ready moves no arm
    fingers.ready()
    assert axis.homed and axis.status().state == DriveState.OPERATION_ENABLED
    axis.start_move(300.0)
    axis.wait_until_there(300.0)
    simulator.answers.handle({"cmd": "fault", "name": "drive_fault", "code": int(ErrorCode.DC_LINK_UNDERVOLTAGE)})
    fingers.ready()  # acknowledged, and no homing: the drive kept its count
    assert axis.status().state == DriveState.OPERATION_ENABLED
    assert simulator.drive.true_mm() == pytest.approx(300.0, abs=0.01)
    simulator.answers.handle({"cmd": "fault", "name": "lose_home"})
    fingers.ready()  # the drive says it lost its position: homed again
    assert axis.homed and simulator.drive.true_mm() == pytest.approx(TRAVEL_MM[0], abs=0.01)


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def _enabled(clock: Clock) -> Drive:
    drive = Drive(clock, position_mm=400.0)
    for word in (SHUTDOWN, SWITCH_ON, ENABLE_OPERATION):
        drive.write(Register.CONTROLWORD, [int(word)])
    return drive


def _status(drive: Drive) -> int:
    return drive.registers()[Register.STATUSWORD]


def test_the_power_state_machine_follows_the_profile() -> None:
    clock = Clock()
    drive = Drive(clock)
    seen = []
    for word in (SHUTDOWN, SWITCH_ON, ENABLE_OPERATION, Control.ENABLE_VOLTAGE):  # the last: quick stop
        drive.write(Register.CONTROLWORD, [int(word)])
        seen.append(drive_state(_status(drive)))
    assert seen == [
        DriveState.READY_TO_SWITCH_ON,
        DriveState.SWITCHED_ON,
        DriveState.OPERATION_ENABLED,
        DriveState.SWITCH_ON_DISABLED,  # a quick stop at rest ends at once
    ]
    drive.write(Register.CONTROLWORD, [int(SWITCH_ON)])  # Switch on is no transition from Switch on disabled
    assert drive_state(_status(drive)) == DriveState.SWITCH_ON_DISABLED
    drive.raise_fault(ErrorCode.MOTOR_OVERTEMPERATURE)
    assert drive_state(_status(drive)) == DriveState.FAULT_REACTION_ACTIVE
    clock.now += 0.05
    assert drive_state(_status(drive)) == DriveState.FAULT
    assert drive.registers()[Register.ERROR_CODE] == ErrorCode.MOTOR_OVERTEMPERATURE
    drive.write(Register.CONTROLWORD, [int(ENABLE_OPERATION)])  # nothing leaves Fault but a reset
    assert drive_state(_status(drive)) == DriveState.FAULT
    drive.write(Register.CONTROLWORD, [int(Control.FAULT_RESET)])
    assert drive_state(_status(drive)) == DriveState.SWITCH_ON_DISABLED
    assert drive.registers()[Register.ERROR_CODE] == ErrorCode.NONE


def _home(drive: Drive, clock: Clock) -> None:
    drive.write(Register.MODES_OF_OPERATION, [int(OperationMode.HOMING)])
    drive.write(Register.CONTROLWORD, [int(ENABLE_OPERATION | Control.NEW_SETPOINT)])
    clock.now += 10.0  # 300 mm at 50 mm/s
    assert _status(drive) & Status.SETPOINT_ACK  # homing attained
    drive.write(Register.CONTROLWORD, [int(ENABLE_OPERATION)])
    drive.write(Register.MODES_OF_OPERATION, [int(OperationMode.PROFILE_POSITION)])


def test_a_move_is_a_trapezoid_and_a_quick_stop_brakes_it() -> None:
    clock = Clock()
    drive = _enabled(clock)
    _home(drive, clock)
    drive.write(Register.PROFILE_VELOCITY, [500, 2500])
    drive.write(Register.TARGET_POSITION, split32(40000))  # 400 mm: 300 from the home at 100
    drive.write(Register.CONTROLWORD, [int(ENABLE_OPERATION | Control.NEW_SETPOINT)])
    assert _status(drive) & Status.SETPOINT_ACK
    # 0.2 s of ramp (50 mm), 200 mm at 500 mm/s (0.4 s), 0.2 s of ramp: 0.8 s in all
    clock.now += 0.2
    assert drive.true_mm() == pytest.approx(150.0, abs=0.01)
    clock.now += 0.3
    assert drive.true_mm() == pytest.approx(300.0, abs=0.01)
    assert not _status(drive) & Status.TARGET_REACHED
    drive.write(Register.CONTROLWORD, [int(Control.ENABLE_VOLTAGE)])  # quick stop at 500 mm/s, 6000 mm/s^2
    assert drive_state(_status(drive)) == DriveState.QUICK_STOP_ACTIVE
    clock.now += 0.1
    assert drive.true_mm() == pytest.approx(300.0 + 500**2 / (2 * 6000), abs=0.01)
    assert drive_state(_status(drive)) == DriveState.SWITCH_ON_DISABLED


def test_the_in_process_twin_stands_its_fingers_where_its_drive_is(tmp_path) -> None:
    """The in-process tier's drive runs on the arm's simulated clock, reached through the same driver."""
    config = load_cell(TWIN_CONFIG)  # the twin's gripper has the axis
    recipes = [r for r in load_recipes(SHIPPED_RECIPES).recipes if r.name == "s2-small"]
    sim = InProcessCell(config, recipes, 11, 1, 10.0)
    sim.start()
    try:
        axis = sim.devices.axis
        assert axis is not None
        axis.connect()
        axis.enable()
        axis.home()
        axis.start_move(250.0)
        assert axis.wait_until_there(250.0) == pytest.approx(250.0, abs=0.01)
        assert sim.coupling.world.spacing_now() == pytest.approx(250.0, abs=0.01)
    finally:
        sim.close()


def test_an_axis_that_lost_its_position_is_not_homed_with_a_wicket_in_the_fingers(rig) -> None:
    """Homing runs the carriage to its end of travel: with a wicket held it would tear the pins."""
    axis, simulator = rig
    fingers = Fingers(SimpleNamespace(finger_span_mm=(120.0, 640.0)), axis, (100.0, 700.0))  # type: ignore[arg-type]
    fingers.ready()
    axis.start_move(300.0)
    axis.wait_until_there(300.0)
    simulator.answers.handle({"cmd": "fault", "name": "lose_home"})
    with pytest.raises(AxisNotHomed, match="with a wicket in the fingers"):
        fingers.ready(holding=True)
    assert simulator.drive.true_mm() == pytest.approx(300.0, abs=0.01)  # not moved
    fingers.ready()  # the wicket taken out: Reset homes it
    assert axis.homed and simulator.drive.true_mm() == pytest.approx(TRAVEL_MM[0], abs=0.01)


def test_the_fingers_span_the_whole_move_until_the_axis_is_seen_to_have_arrived(rig) -> None:
    """While the axis moves the fingers may be anywhere between where it was and where it goes: the walls
    are kept off that whole span, and only a drive seen at rest at its goal narrows it again."""
    axis, simulator = rig
    motion = SimpleNamespace(finger_span_mm=(120.0, 640.0), tool_pose=lambda: None, off_walls=lambda pose, span: True)
    fingers = Fingers(motion, axis, (100.0, 700.0))  # type: ignore[arg-type]
    fingers.ready()
    assert motion.finger_span_mm == pytest.approx((TRAVEL_MM[0], TRAVEL_MM[0]))  # where homing left it
    clock = simulator.drive.clock
    clock.hold()
    fingers.start(300.0)
    fingers.narrow_if_arrived()
    assert motion.finger_span_mm == pytest.approx((TRAVEL_MM[0], 300.0))  # still under way
    clock.go_on()
    axis.wait_until_there(300.0)
    fingers.narrow_if_arrived()
    assert motion.finger_span_mm == (300.0, 300.0)


def test_fingers_about_to_spread_into_a_wall_lift_the_tool_clear_first(rig) -> None:
    """The tool down beside the x = max wall (a close-up after a wicket was skipped), the fingers at 190 mm:
    spread to 280 mm, finger 1 would stand in the wall. The pick cycle lifts the tool to transit height
    first; a spread that stays off the walls moves no arm."""
    axis, _ = rig
    config = load_cell(TWIN_CONFIG)
    controller = Controller("ur10e", 10.0)
    cycle = PickCycle(config, ModelRobot(controller), None, axis=axis)  # no shot taken: no camera
    motion, fingers = cycle.motion, cycle.fingers
    down = make_transform(np.diag([1.0, -1.0, -1.0]), [1000.0, 365.0, 200.0])  # the tool vertical, x along the pallet's
    controller.q = motion.joints_for(config.T_base_pallet @ down @ invert_transform(motion.T_flange_tcp))
    controller.start()
    try:
        fingers.ready()
        cycle.fingers_to(190.0)
        fingers.settle(190.0)
        assert motion.off_walls(motion.tool_pose()) and motion.tool_pose()[2, 3] == pytest.approx(200.0, abs=0.5)
        assert not fingers.spreads_into_wall(170.0)  # narrower: off the walls as it is
        assert fingers.spreads_into_wall(280.0) and not motion.off_walls(motion.tool_pose(), (190.0, 280.0))
        cycle.fingers_to(280.0)
        assert motion.tool_pose()[2, 3] >= config.file.pallet.transit_z_mm - 1.0  # lifted before the spread
        assert motion.off_walls(motion.tool_pose(), motion.finger_span_mm)
    finally:
        controller.close()


def test_a_grip_beside_a_wall_is_cleared_at_its_own_spacing_not_the_span_the_axis_crosses() -> None:
    """The axis still on its way from a wide spacing (280 mm) to the grip's (100 mm), beside the x = max
    wall: the fingers stand at 100 mm once the tool goes down (the pick cycle waits for the axis where the
    wider span would meet a wall), so the grip is not refused for the span it crosses."""
    config = load_cell(TWIN_CONFIG)
    cycle = PickCycle(config, ModelRobot(Controller("ur10e", 10.0)), None)  # no shot taken, no move made
    grip = CommonGrip(
        np.array([1040.0, 365.0, 100.0]), np.diag([1.0, -1.0, -1.0]), (0.0, 0.0, 0.0), 100.0, 0.0, (0.0, 0.0)
    )
    cycle.motion.finger_span_mm = (100.0, 280.0)
    cleared = cycle._clear_grip(grip, 100.0)
    assert cleared is not None
    pose, _ = cleared
    assert not cycle.motion.off_walls(pose) and cycle.motion.off_walls(pose, (100.0, 100.0))
    assert cycle._clear_grip(grip, 280.0) is None  # at the wide spacing itself the grip is refused


def test_a_grip_whose_tool_body_would_meet_a_wall_leans_away_from_it_while_it_still_takes_the_pins() -> None:
    """Upright pins 50 mm from the y = 0 wall: the housing over an upright grip reaches into the wall's
    margin. The grip leans across the pin line, the body away from the wall, as little as clears it."""
    from cell.pick import Measured

    config = load_cell(TWIN_CONFIG)
    cycle = PickCycle(config, ModelRobot(Controller("ur10e", 10.0)), None)  # no shot taken, no move made
    recipe = next(r for r in config.recipes.recipes if r.name == "s1-mini")
    up = np.array([0.0, 0.0, 1.0])
    pins = ((np.array([620.0, 50.0, 65.0]), up), (np.array([500.0, 50.0, 65.0]), up))
    fit = fit_grip(*pins[0], *pins[1], (100.0, 700.0), *config.file.gripper.planned_tolerances)
    assert fit.takes and cycle._clear_grip(fit.grip, fit.finger_spacing_mm) is None  # upright: the body in the wall
    leaned = cycle._leaned_off_walls(recipe, Measured(pins, fit))
    assert leaned is not None
    leaned_fit, (pose, _) = leaned
    assert leaned_fit.takes and 0.0 < max(leaned_fit.grip.axis_misalignment_deg) < 10.0
    flange = pose @ invert_transform(cycle.motion.T_flange_tcp)
    assert flange[1, 3] > 50.0  # the body leans away from the wall
    assert cycle.motion.off_walls(pose, (leaned_fit.finger_spacing_mm, leaned_fit.finger_spacing_mm))
