"""The UR driver and the pin gripper against the simulator: moves, IO, faults and the recovery ladder."""

from __future__ import annotations

import math
import os
import re
import signal
import threading
import time

import numpy as np
import pytest

from drivers import ur_link
from drivers.errors import (
    CommandRefused,
    DeviceConnectionError,
    DeviceError,
    DeviceTimeout,
    EmergencyStop,
    GripError,
    MotionInterrupted,
    ProtectiveStop,
)
from drivers.gripper import GripperSettings, PinGripper
from drivers.ur import URRobot, URSettings
from drivers.ur_interface import ScriptCommand
from drivers.ur_kinematics import MODELS, forward
from simulators.process import wait_until
from simulators.ur.controller import EMULATED_COMMANDS
from tests.sims import ROOT, ur_simulator

FAST = URSettings(backoff_s=0.1, connect_attempts=3)


@pytest.fixture
def cell():
    """A fresh simulator and a connected driver for each test: faults must not leak between tests."""
    with ur_simulator(speedup=10.0) as (host, control):
        robot = URRobot(host, FAST)
        robot.connect()
        yield robot, control
        robot.close()
        assert robot._process is None  # the link process was stopped


def test_moves_reach_their_targets_and_take_the_profile_time(cell) -> None:
    robot, sim = cell
    start = robot.tcp_pose()
    target = start.copy()
    target[:3, 3] += [80.0, -40.0, -60.0]
    robot.move_linear(target, 250.0, 1200.0)
    assert np.linalg.norm(robot.tcp_pose()[:3, 3] - target[:3, 3]) < 0.1
    joints = robot.joints() + [0.3, 0.0, 0.0, 0.0, 0.0, 0.2]
    robot.move_joints(joints, 1.0, 2.0)
    assert np.allclose(robot.joints(), joints, atol=1e-4)
    linear, joint = sim.moves()[-2:]
    assert linear["result"] == joint["result"] == "reached"
    # The durations follow from where each move really started (the arm ends a move as the next is sent).
    ur10e = MODELS["ur10e"]
    line_m = np.linalg.norm(forward(ur10e, linear["target_q"])[:3, 3] - forward(ur10e, linear["start_q"])[:3, 3])
    assert line_m == pytest.approx(math.sqrt(80.0**2 + 40.0**2 + 60.0**2) / 1000.0, abs=1e-4)
    assert linear["sim_s"] == pytest.approx(line_m / 0.25 + 0.25 / 1.2, abs=1e-9)
    turn_rad = float(np.max(np.abs(np.subtract(joint["target_q"], joint["start_q"]))))
    assert turn_rad == pytest.approx(0.3, abs=1e-4)
    assert joint["sim_s"] == pytest.approx(2 * math.sqrt(turn_rad / 2.0), abs=1e-9)  # a triangle: 0.3 < 1^2 / 2
    steady = robot.wait_steady(timeout_s=2.0)
    state = sim.state()
    assert np.allclose(steady.joints, state["joints"], atol=1e-9)
    assert np.allclose(steady.T_base_tool[:3, 3], np.array(state["tcp_pose"][:3]) * 1000.0, atol=1e-6)


def test_tcp_payload_and_kinematics_through_the_controller(cell) -> None:
    robot, sim = cell
    robot.set_payload(1.2, [0.0, 0.0, 60.0])
    wait_until(lambda: sim.state()["payload_kg"] == pytest.approx(1.2), what="the payload to apply")
    assert sim.state()["tcp_offset"] == [0.0] * 6  # the cell plans flange poses: the controller's TCP is the flange
    near = robot.joints()
    goal = robot.tcp_pose()
    goal[:3, 3] += [50.0, 50.0, -100.0]
    solution = robot.inverse_kinematics(goal, near)
    assert solution is not None and np.max(np.abs(solution - near)) < 0.5
    assert np.allclose(robot.forward_kinematics(solution), goal, atol=1e-3)  # the flange's pose at those joints
    assert not np.allclose(robot.forward_kinematics(near), goal, atol=1.0)
    far = goal.copy()
    far[0, 3] = 4000.0
    assert robot.inverse_kinematics(far) is None


def test_an_unreachable_move_is_refused_and_the_arm_stays_usable(cell) -> None:
    robot, sim = cell
    far = robot.tcp_pose()
    far[0, 3] = 4000.0
    with pytest.raises(CommandRefused, match="out of reach"):
        robot.move_linear(far, 250.0, 1200.0)
    assert robot.safety().ready  # the driver restarted the program the controller stopped
    robot.move_joints(robot.joints() + [0.1, 0, 0, 0, 0, 0], 1.0, 1.0)
    assert sim.moves()[-1]["result"] == "reached"
    with pytest.raises(CommandRefused, match="positive"):
        robot.move_joints(robot.joints(), 0.0, 1.0)


def test_digital_io_round_trip(cell) -> None:
    robot, sim = cell
    robot.set_digital_output(2, True)
    robot.set_tool_output(1, True)
    wait_until(lambda: sim.state()["digital_outputs"] == (1 << 2 | 1 << 17), what="the outputs to show")
    robot.set_digital_output(2, False)
    wait_until(lambda: sim.state()["digital_outputs"] == 1 << 17)
    sim.request("set_inputs", tool={"0": False, "1": True})
    wait_until(lambda: robot.tool_inputs() == (False, True), what="the tool inputs to reach the driver")


def test_gripper_verifies_both_fingers(cell) -> None:
    robot, sim = cell
    gripper = PinGripper(robot, GripperSettings(close_timeout_s=0.5, open_timeout_s=0.5))
    sim.request("fingers", pins=[True, True], delay_s=0.5)  # 50 ms at a speedup of 10
    assert 0.04 < gripper.close() < 0.5
    assert gripper.holding() == (True, True)
    assert gripper.open() < 0.5
    sim.request("fingers", pins=[True, False])
    with pytest.raises(GripError, match="one-pin grip: finger 2 has no pin"):
        gripper.close()
    gripper.open()
    sim.request("fingers", pins=[False, False])
    with pytest.raises(GripError, match="no pin in either finger"):
        gripper.close()
    sim.request("fingers", enabled=False)
    sim.request("set_inputs", tool={"0": True, "1": False})
    wait_until(lambda: gripper.holding() == (True, False))
    with pytest.raises(GripError, match="finger 1 still reports a pin"):
        gripper.open()


def test_protective_stop_mid_move_is_reported_and_recovered_only_when_asked(cell) -> None:
    robot, sim = cell
    sim.fault("protective_stop", at_fraction=0.4)
    with pytest.raises(ProtectiveStop):
        robot.move_joints(robot.joints() + [0.8, 0, 0, 0, 0, 0], 1.0, 1.0)
    wait_until(lambda: sim.moves()[-1]["sim_s"] is not None, what="the arm to brake to rest")
    move = sim.moves()[-1]
    assert move["result"] == "protective stop" and move["sim_s"] < move["planned_s"]
    threading.Event().wait(0.8)  # 8 simulated seconds: past the 5 s unlock delay, and nobody asked
    assert robot.safety().protective_stop
    with pytest.raises(ProtectiveStop):
        robot.move_joints(robot.joints(), 1.0, 1.0)
    robot.recover()
    assert robot.safety().ready
    robot.move_joints(robot.joints() + [0.1, 0, 0, 0, 0, 0], 1.0, 1.0)
    assert sim.moves()[-1]["result"] == "reached"


def test_recovery_retries_while_the_controller_refuses_the_unlock(cell) -> None:
    robot, sim = cell
    sim.fault("protective_stop")
    wait_until(lambda: robot.safety().protective_stop)
    robot.recover()  # the first unlock comes within 5 simulated seconds and is refused
    assert robot.safety().ready
    assert any("protective stop unlocked" in e for e in sim.state()["events"])


def test_emergency_stop_waits_for_a_person(cell) -> None:
    robot, sim = cell
    sim.fault("emergency_stop")
    wait_until(lambda: robot.safety().emergency_stop)
    with pytest.raises(EmergencyStop):
        robot.move_joints(robot.joints() + [0.1, 0, 0, 0, 0, 0], 1.0, 1.0)
    with pytest.raises(EmergencyStop, match="released by a person"):
        robot.recover()
    assert robot.safety().emergency_stop and sim.state()["robot_mode"] == "POWER_OFF"
    sim.request("release_emergency_stop")
    wait_until(lambda: not robot.safety().emergency_stop)
    robot.recover()  # power on, brake release, program restart
    assert robot.safety().ready


def test_violation_is_recovered_by_restarting_safety(cell) -> None:
    robot, sim = cell
    sim.fault("violation")
    wait_until(lambda: robot.safety().fault)
    robot.recover()
    assert robot.safety().ready
    assert any("safety restarted" in e for e in sim.state()["events"])


def test_a_dropped_connection_ends_the_move_and_the_next_call_reconnects(cell) -> None:
    robot, sim = cell
    first_link = robot._process.pid
    threading.Timer(0.1, lambda: sim.fault("drop_rtde")).start()
    with pytest.raises(DeviceConnectionError):
        robot.move_joints(robot.joints() + [1.5, 0, 0, 0, 0, 0], 0.5, 0.5)
    wait_until(lambda: not robot.connected, what="the link to notice")
    assert robot.safety().program_running  # reconnected: a new link, the program uploaded again
    assert robot._process.pid != first_link
    robot.move_joints(robot.joints() + [0.1, 0, 0, 0, 0, 0], 1.0, 1.0)
    assert sim.moves()[-1]["result"] == "reached"


def test_a_connection_dropped_during_a_call_ends_the_call_with_the_link(cell) -> None:
    robot, sim = cell
    joints = robot.joints()
    threading.Timer(0.05, lambda: sim.fault("drop_rtde", seconds=2.0)).start()
    with pytest.raises(DeviceConnectionError) as dropped:
        for _ in range(2000):  # bounded: the drop comes within the first calls
            robot.forward_kinematics(joints)
    assert "getForwardKinematics" not in str(
        dropped.value
    )  # not ur-rtde's own failure after its retries inside the call
    wait_until(lambda: _reconnects(robot), timeout_s=10.0, what="the controller to take connections again")
    robot.recover()
    assert robot.forward_kinematics(joints).shape == (4, 4)


def _reconnects(robot: URRobot) -> bool:
    try:
        robot.safety()
        return True
    except DeviceConnectionError:
        return False


def test_the_watchdog_stops_the_program_when_the_cell_stops_kicking(cell) -> None:
    robot, sim = cell
    assert sim.state()["watchdog_hz"] == FAST.watchdog_hz
    threading.Event().wait(1.2)  # longer than the watchdog period: the kicker keeps it alive
    assert sim.state()["runtime_state"] == "PLAYING"
    link = robot._process.pid
    os.kill(link, signal.SIGSTOP)  # the cell hangs: no more kicks reach the controller
    try:  # resumed as soon as the watchdog fired: a hang longer than stale_s would be a stall of the link
        wait_until(lambda: sim.state()["runtime_state"] == "STOPPED", timeout_s=3.0, what="the watchdog")
    finally:
        os.kill(link, signal.SIGCONT)
    assert any("watchdog" in e for e in sim.state()["events"])
    wait_until(lambda: not robot.safety().program_running, what="the resumed link to catch up with the stream")
    with pytest.raises(MotionInterrupted, match="program had stopped"):  # not taken for a refusal of the move
        robot.move_joints(robot.joints() + [0.1, 0, 0, 0, 0, 0], 1.0, 1.0)
    with pytest.raises(MotionInterrupted, match="program had stopped"):
        robot.inverse_kinematics(robot.tcp_pose())
    robot.recover()
    assert robot.safety().ready


def test_a_stop_with_the_link_gone_does_not_reconnect_first(cell) -> None:
    robot, _ = cell
    os.kill(robot._process.pid, signal.SIGKILL)
    wait_until(lambda: not robot.connected, what="the link to end")
    with pytest.raises(DeviceConnectionError, match="stop: not connected"):
        robot.stop()
    assert not robot.connected  # no new link was started for it
    assert robot.safety().program_running  # the next call reconnects


def _stream_flowing(robot: URRobot) -> bool:
    try:
        robot.tool_inputs(fresh=True)
        return True
    except DeviceTimeout:
        return False


def test_a_stalled_stream_is_a_timeout_not_a_hang() -> None:
    with ur_simulator(speedup=10.0) as (host, sim):
        robot = URRobot(host, URSettings(stale_s=0.3))
        robot.connect()
        try:
            threading.Timer(0.05, lambda: sim.fault("stall_stream", seconds=1.0)).start()
            with pytest.raises(DeviceTimeout, match="stalled"):
                robot.move_joints(robot.joints() + [1.0, 0, 0, 0, 0, 0], 0.5, 0.5)
            wait_until(lambda: _stream_flowing(robot), what="the stall to end")
            gripper = PinGripper(robot, GripperSettings(open_timeout_s=0.1))
            sim.request("fingers", pins=[True, True], delay_s=0.5)
            gripper.close()
            sim.fault("stall_stream", seconds=1.0)  # the fingers open, but the stream shows them closed
            with pytest.raises(DeviceTimeout, match="stalled"):  # the stream's fault, not a finger stuck on a pin
                gripper.open()
        finally:
            robot.close()


def test_a_program_that_stopped_during_a_stall_at_rest_is_the_stalls_timeout(cell) -> None:
    robot, sim = cell
    sim.fault("stall_stream", seconds=2.5, inputs_too=True)  # far longer than the watchdog's 0.5 s; kicks lost with it
    wait_until(lambda: sim.state()["runtime_state"] == "STOPPED", timeout_s=2.0, what="the watchdog, during the stall")
    wait_until(lambda: _stream_flowing(robot), timeout_s=5.0, what="the stall to end")
    with pytest.raises(DeviceTimeout, match="program stopped while no new state reached the cell"):
        robot.move_joints(robot.joints() + [0.1, 0, 0, 0, 0, 0], 1.0, 1.0)  # not a refusal, not an interruption
    robot.recover()
    robot.move_joints(robot.joints() + [0.1, 0, 0, 0, 0, 0], 1.0, 1.0)
    assert sim.moves()[-1]["result"] == "reached"


def test_the_simulator_reports_how_well_it_kept_real_time_leaving_out_an_injected_stall(cell) -> None:
    robot, sim = cell
    sim.timing(restart=True)
    robot.move_joints(robot.joints() + [0.1, 0, 0, 0, 0, 0], 1.0, 1.0)
    wait_until(lambda: sim.timing()["kicks"] >= 3, timeout_s=30.0, what="three watchdog kicks")
    timing = sim.timing()
    assert (
        timing["cycles"] > 0
        and timing["cycle_s"] == 0.002
        and timing["cycle_gap_max_s"] > timing["cycle_work_max_s"] > 0
    )
    assert timing["packets"] > 0 and timing["packet_gap_max_s"] > 0 and timing["packet_period_s"] == 0.002  # 500 Hz
    assert timing["watchdog_period_s"] == 0.5 and timing["kick_gap_max_s"] > 0  # FAST arms it at 2 Hz
    sim.timing(restart=True)
    sim.fault("stall_stream", seconds=1.5)
    threading.Event().wait(1.5)
    wait_until(lambda: _stream_flowing(robot), timeout_s=5.0, what="the stall to end")
    wait_until(lambda: sim.timing()["packets"] > 0, timeout_s=5.0, what="packets after the stall")
    assert sim.timing()["packet_gap_max_s"] < 1.5  # the stall's own gap is not the simulator's lateness


def test_a_refusal_just_after_a_stall_the_program_outlived_is_a_refusal() -> None:
    with ur_simulator(speedup=10.0) as (host, sim):
        robot = URRobot(
            host, URSettings(stale_s=0.6, watchdog_hz=0.25)
        )  # a gap over 0.6 s that the 4 s watchdog outlives
        robot.connect()
        try:
            sim.fault("stall_stream", seconds=1.5)
            threading.Event().wait(1.5)  # the stall's length on the simulator's clock: packets already sent come first
            wait_until(lambda: _stream_flowing(robot), timeout_s=5.0, what="the stall to end")
            threading.Event().wait(0.2)  # the kicker reads the stream twice: the program ran after the stall
            assert sim.state()["runtime_state"] == "PLAYING"
            far = robot.tcp_pose()
            far[0, 3] = 4000.0
            with pytest.raises(CommandRefused, match="out of reach"):  # not the stall's timeout
                robot.move_linear(far, 250.0, 1200.0)
            assert robot.safety().ready  # and the driver restarted the program the controller stopped
        finally:
            robot.close()


def test_a_failed_call_gives_ur_rtde_time_to_see_the_connection_drop() -> None:
    class Receive:  # ur-rtde's receive thread sees the drop some cycles after the call that failed with it
        def __init__(self, seen_after_s: float) -> None:
            self.lost_at = time.monotonic() + seen_after_s

        def isConnected(self) -> bool:
            return time.monotonic() < self.lost_at

    class Control:
        def isConnected(self) -> bool:
            return True

    assert not ur_link._still_connected(Receive(0.05), Control())  # lost: a DeviceConnectionError (41), not a refusal
    assert ur_link._still_connected(Receive(60.0), Control())  # still up: the controller refused the call


def test_a_refused_script_is_retried_with_backoff() -> None:
    with ur_simulator(speedup=10.0) as (host, sim):
        sim.fault("refuse_script", count=1)
        robot = URRobot(host, URSettings(backoff_s=0.1, connect_attempts=2))
        try:
            robot.connect()  # the first attempt times out waiting for the program
            assert robot.safety().ready
            assert any("script refused" in e for e in sim.state()["events"])
        finally:
            robot.close()


def test_slow_dashboard_replies_fail_the_connection_clearly() -> None:
    with ur_simulator(speedup=10.0) as (host, sim):
        sim.fault("dashboard_delay", seconds=3.0)
        robot = URRobot(host, URSettings(connect_attempts=1))
        with pytest.raises(DeviceConnectionError, match="cannot connect"):
            robot.connect()
        sim.fault("dashboard_delay", seconds=0.0)
        robot.connect()
        try:
            assert robot.safety().ready
        finally:
            robot.close()


def test_an_arm_of_another_model_than_configured_is_refused() -> None:
    with ur_simulator(speedup=10.0) as (host, sim):  # the simulator's arm is a UR10e
        planned_for_a_ur5e = URRobot(host, URSettings(connect_attempts=1), model="ur5e")
        with pytest.raises(DeviceError, match="reports a UR10 arm, the cell is configured for a ur5e"):
            planned_for_a_ur5e.connect()
        assert not planned_for_a_ur5e.connected
        robot = URRobot(host, URSettings(connect_attempts=1), model="ur10e")
        robot.connect()
        try:
            assert robot.safety().ready
        finally:
            robot.close()


# What each RTDEControlInterface method the driver calls sends to the control script (None: ur-rtde
# answers it from its own registers or state, sending no script command).
CONTROL_METHOD_COMMANDS: dict[str, ScriptCommand | None] = {
    "moveJ": ScriptCommand.MOVEJ,
    "moveL": ScriptCommand.MOVEL,
    "stopJ": ScriptCommand.STOPJ,
    "stopL": ScriptCommand.STOPL,
    "setWatchdog": ScriptCommand.SET_WATCHDOG,
    "setTcp": ScriptCommand.SET_TCP,
    "setPayload": ScriptCommand.SET_PAYLOAD,
    "isSteady": ScriptCommand.IS_STEADY,
    "getInverseKinematics": ScriptCommand.GET_INVERSE_KINEMATICS_ARGS,
    "getInverseKinematicsHasSolution": ScriptCommand.GET_INVERSE_KINEMATICS_HAS_SOLUTION_ARGS,
    "getForwardKinematics": ScriptCommand.GET_FORWARD_KINEMATICS_ARGS,
    "kickWatchdog": None,
    "isProgramRunning": None,
    "reuploadScript": None,
    "getAsyncOperationProgress": None,
}


def control_methods_called() -> set[str]:
    """The RTDEControlInterface methods named in the drivers' source: in `_call("control", ...)` and
    `_round_trip("control", ...)` and as the names of the moves and stops the driver sends."""
    source = "".join(p.read_text() for p in (ROOT / "drivers").glob("*.py"))
    called = set(re.findall(r'"control",\s*"(\w+)"', source))
    called |= set(re.findall(r'self\._move\(\s*"(\w+)"', source))
    called |= set(re.findall(r'"(stop[LJ])" if', source)) | set(re.findall(r'else "(stop[LJ])"', source))
    return called | set(re.findall(r"\b(getAsyncOperationProgress)\(", source))


def test_every_script_command_the_driver_sends_is_emulated() -> None:
    called = control_methods_called()
    assert {"moveJ", "moveL", "stopJ", "stopL", "setWatchdog", "getInverseKinematics"} <= called
    unknown = called - set(CONTROL_METHOD_COMMANDS)
    assert not unknown, f"the driver calls {sorted(unknown)}: say here which script command each sends"
    sent = {command for command in CONTROL_METHOD_COMMANDS.values() if command is not None}
    assert sent <= EMULATED_COMMANDS, f"not emulated: {sorted(c.name for c in sent - EMULATED_COMMANDS)}"


def test_the_drivers_commands_run_on_the_controller_without_a_refusal(cell) -> None:
    robot, sim = cell
    robot.set_payload(1.0, [0.0, 0.0, 50.0])
    goal = robot.tcp_pose()
    goal[:3, 3] += [30.0, 0.0, -40.0]
    assert robot.inverse_kinematics(goal) is not None
    robot.forward_kinematics(robot.joints())
    robot.move_linear(goal, 250.0, 1200.0)
    robot.move_joints(robot.joints() + [0.05, 0, 0, 0, 0, 0], 1.0, 1.0)
    robot.wait_steady(5.0)
    robot.stop()
    events = sim.state()["events"]
    assert not [e for e in events if "not emulated" in e or "program stopped" in e], events
    assert sim.state()["runtime_state"] == "PLAYING"
