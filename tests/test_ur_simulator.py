"""The UR controller simulator, driven by the real ur-rtde client from this (another) process."""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys
import time

import dashboard_client
import numpy as np
import pytest
import rtde_control
import rtde_io
import rtde_receive

from simulators.process import wait_until
from tests.sims import ROOT, next_address, ur_simulator


@pytest.fixture(scope="module")
def sim():
    with ur_simulator(speedup=10.0) as (host, control):
        yield host, control


@pytest.fixture(scope="module")
def clients(sim):
    host, _ = sim
    receive = rtde_receive.RTDEReceiveInterface(host)
    control = rtde_control.RTDEControlInterface(host)
    yield receive, control
    control.disconnect()
    receive.disconnect()


def ensure_running(sim, receive, control) -> None:
    """Upload the control script again if a test before stopped it; both clients' streams must show it."""
    if sim[1].state()["runtime_state"] != "PLAYING":  # the simulator knows at once; the streams a packet later
        assert control.reuploadScript()
    wait_until(lambda: receive.getRuntimeState() == 2 and control.isProgramRunning(), what="the program to run")


def trapezoid_s(distance: float, speed: float, acceleration: float) -> float:
    """How long a trapezoidal move lasts (a triangle when it cannot reach the speed)."""
    if distance * acceleration < speed * speed:
        return 2 * math.sqrt(distance / acceleration)
    return distance / speed + speed / acceleration


def test_move_j_reaches_its_target_in_the_trapezoid_time(sim, clients) -> None:
    _, control_socket = sim
    receive, control = clients
    start = np.array(receive.getActualQ())
    target = start + [0.4, -0.2, 0.3, 0.1, 0.0, -0.5]
    assert control.moveJ(target.tolist(), 1.05, 1.4)
    wait_until(lambda: np.allclose(receive.getActualQ(), target, atol=1e-9), what="the stream to show the target")
    move = control_socket.moves()[-1]
    assert move["command"] == "moveJ" and move["result"] == "reached"
    assert move["sim_s"] == pytest.approx(trapezoid_s(0.5, 1.05, 1.4), abs=1e-9)
    assert 0 < move["wall_s"] < move["sim_s"]  # the speedup of 10 shortens the wall time


def test_move_l_keeps_a_straight_line_and_reaches_the_pose(sim, clients) -> None:
    _, control_socket = sim
    receive, control = clients
    start = np.array(receive.getActualTCPPose())
    target = start + [0.12, -0.05, -0.09, 0, 0, 0]
    path = []
    assert control.moveL(target.tolist(), 0.05, 1.2, True)  # 3 simulated seconds: many samples of the path
    while control.getAsyncOperationProgress() >= 0:
        path.append(receive.getActualTCPPose()[:3])
        time.sleep(0.002)
    wait_until(lambda: bool(np.linalg.norm(np.array(receive.getActualTCPPose()[:3]) - target[:3]) < 1e-4))
    direction = (target[:3] - start[:3]) / np.linalg.norm(target[:3] - start[:3])
    off_line = [np.linalg.norm(np.cross(np.array(p) - start[:3], direction)) for p in path]
    assert len(path) > 5 and max(off_line) < 1e-4  # within 0.1 mm of the straight line all the way
    move = control_socket.moves()[-1]
    assert move["command"] == "moveL" and move["result"] == "reached"
    assert move["sim_s"] == pytest.approx(
        trapezoid_s(float(np.linalg.norm(target[:3] - start[:3])), 0.05, 1.2), abs=1e-9
    )


def test_inverse_kinematics_round_trips_forward_kinematics(sim, clients) -> None:
    receive, control = clients
    ensure_running(sim, receive, control)
    rng = np.random.default_rng(3)
    checked = 0
    while checked < 40:
        q = rng.uniform(-math.pi, math.pi, 6)
        pose = control.getForwardKinematics(q.tolist(), [0.0] * 6)
        if not control.getInverseKinematicsHasSolution(pose, q.tolist()):
            continue
        near = (q + rng.normal(0.0, 0.05, 6)).tolist()
        solution = control.getInverseKinematics(pose, near)
        assert np.allclose(solution, q, atol=1e-6)  # the solution nearest joints close to q is q itself
        assert np.allclose(control.getForwardKinematics(solution, [0.0] * 6), pose, atol=1e-7)
        checked += 1


def test_unreachable_targets_are_refused_and_stop_the_program(sim, clients) -> None:
    _, control_socket = sim
    receive, control = clients
    far = list(receive.getActualTCPPose())
    far[0] = 3.0
    assert not control.getInverseKinematicsHasSolution(far, receive.getActualQ())
    assert not control.isPoseWithinSafetyLimits(far)
    assert control.moveL(far, 0.25, 1.2) is False
    wait_until(lambda: receive.getRuntimeState() == 1, what="the program to stop")
    assert any("out of reach" in e or "leaves the reachable" in e for e in control_socket.state()["events"])
    ensure_running(sim, receive, control)


def test_io_round_trip_and_tool_inputs_from_the_world(sim) -> None:
    host, control_socket = sim
    receive = rtde_receive.RTDEReceiveInterface(host)
    io = rtde_io.RTDEIOInterface(host)
    try:
        assert io.setStandardDigitalOut(5, True) and io.setToolDigitalOut(1, True)
        wait_until(lambda: receive.getActualDigitalOutputBits() & (1 << 5 | 1 << 17) == (1 << 5 | 1 << 17))
        assert io.setStandardDigitalOut(5, False)
        wait_until(lambda: not receive.getActualDigitalOutputBits() & 1 << 5)
        control_socket.request("set_inputs", tool={"0": True, "1": False}, standard={"3": True})
        wait_until(lambda: receive.getActualDigitalInputBits() == (1 << 16 | 1 << 3))
    finally:
        io.disconnect()
        receive.disconnect()


def test_watchdog_expiry_stops_the_program(sim, clients) -> None:
    _, control_socket = sim
    receive, control = clients
    ensure_running(sim, receive, control)
    assert control.setWatchdog(5.0)  # expects a kick every 200 ms
    for _ in range(10):
        assert control.kickWatchdog()
        time.sleep(0.02)
    assert receive.getRuntimeState() == 2  # kicked in time: still running
    wait_until(lambda: receive.getRuntimeState() == 1, timeout_s=2.0, what="the watchdog to stop the program")
    assert any("watchdog" in e for e in control_socket.state()["events"])
    ensure_running(sim, receive, control)


def test_dashboard_speaks_as_polyscope_and_guards_the_recovery(sim) -> None:
    host, control_socket = sim
    with socket.create_connection((host, 29999), timeout=5) as s:
        lines = s.makefile("rw")
        assert lines.readline().startswith("Connected: Universal Robots Dashboard Server")

        def ask(command: str) -> str:
            lines.write(command + "\n")
            lines.flush()
            return lines.readline().strip()

        assert ask("PolyscopeVersion").startswith("URSoftware 5.")
        assert ask("get serial number").isdigit()
        assert ask("is in remote control") == "true"
        assert ask("robotmode") == "Robotmode: RUNNING"
        assert ask("safetystatus") == "Safetystatus: NORMAL"
        assert ask("load /programs/x.urp") == "Loading program: /programs/x.urp"
        assert ask("get loaded program") == "Loaded program: /programs/x.urp"
        assert ask("frobnicate") == "could not understand: 'frobnicate'"
        control_socket.fault("protective_stop")
        assert ask("safetymode") == "Safetymode: PROTECTIVE_STOP"
        assert ask("unlock protective stop").startswith("Cannot unlock protective stop until 5s")
        time.sleep(0.6)  # 5 simulated seconds at a speedup of 10
        assert ask("unlock protective stop") == "Protective stop releasing"
        control_socket.fault("emergency_stop")
        assert ask("safetystatus") == "Safetystatus: ROBOT_EMERGENCY_STOP"
        assert ask("robotmode") == "Robotmode: POWER_OFF"
        assert ask("power on") == "Failed to execute: power on"  # not while the button is pressed
        control_socket.request("release_emergency_stop")
        assert ask("power on") == "Powering on"
        assert ask("robotmode") == "Robotmode: IDLE"
        assert ask("brake release") == "Brake releasing"
        assert ask("robotmode") == "Robotmode: RUNNING"
        assert ask("quit") == "Disconnected"


def test_dashboard_client_of_ur_rtde_reads_the_state(sim) -> None:
    host, _ = sim
    dashboard = dashboard_client.DashboardClient(host)
    dashboard.connect()
    try:
        assert dashboard.polyscopeVersion().startswith("5.")
        assert dashboard.isInRemoteControl()
        assert dashboard.getRobotModel() == "UR10"
    finally:
        dashboard.disconnect()


def test_several_simulators_side_by_side_and_a_clean_exit_on_sigterm() -> None:
    with ur_simulator("--model", "ur5e") as (first, _), ur_simulator("--model", "ur16e") as (second, _):
        models = []
        for host in (first, second):
            dashboard = dashboard_client.DashboardClient(host)
            dashboard.connect()
            models.append(dashboard.getRobotModel())
            dashboard.disconnect()
        assert models == ["UR5", "UR16"]


def test_bad_arguments_are_refused_with_a_clear_message() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "cell.cli", "sim", "ur", "--host", next_address(), "--speedup", "0"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2 and "--speedup must be positive" in result.stderr


def test_async_moves_report_progress_and_stop_j_brakes_them(sim, clients) -> None:
    _, control_socket = sim
    receive, control = clients
    ensure_running(sim, receive, control)
    start = np.array(receive.getActualQ())
    assert control.moveJ((start + [2.0, 0, 0, 0, 0, 0]).tolist(), 0.5, 0.5, True)
    progress: list[float] = []
    while len(progress) < 20:
        progress.append(control.getAsyncOperationProgress())
        time.sleep(0.01)
    assert all(p >= 0 for p in progress) and progress[-1] > progress[0]
    control.stopJ(2.0, False)
    wait_until(lambda: control.getAsyncOperationProgress() < 0, what="the move to end")
    move = control_socket.moves()[-1]
    assert move["result"] == "stopJ" and move["sim_s"] < move["planned_s"]
    assert 0 < receive.getActualQ()[0] - start[0] < 2.0
    assert control.isSteady()


def test_move_j_ik_and_move_l_fk_reach_their_targets(sim, clients) -> None:
    receive, control = clients
    ensure_running(sim, receive, control)
    q = np.array(receive.getActualQ())
    goal_q = q + [0.2, -0.1, 0.15, 0.0, 0.1, 0.0]
    goal_pose = control.getForwardKinematics(goal_q.tolist(), [0.0] * 6)
    assert control.moveJ_IK(goal_pose, 1.0, 1.0)
    wait_until(lambda: np.allclose(receive.getActualTCPPose()[:3], goal_pose[:3], atol=1e-4), what="moveJ_IK to arrive")
    assert control.moveL_FK(q.tolist(), 0.25, 1.2)
    wait_until(lambda: np.allclose(receive.getActualQ(), q, atol=1e-6), what="moveL_FK to arrive")


def test_a_line_through_the_wrist_singularity_is_refused(sim, clients) -> None:
    _, control_socket = sim
    receive, control = clients
    ensure_running(sim, receive, control)
    straight = [0.0, -1.2, 1.2, -1.5, 0.0, 0.0]  # wrist 2 at zero: wrist 1 and 3 aligned
    near = [0.0, -1.2, 1.2, -1.5, 0.3, 0.0]
    assert control.moveJ(near, 1.0, 1.0)
    through = control.getForwardKinematics([0.0, -1.2, 1.2, -1.5, -0.3, 0.0], [0.0] * 6)
    assert control.moveL(through, 0.1, 0.5) is False  # the straight line passes wrist 2 = 0
    assert any("singularity" in e for e in control_socket.state()["events"]), control_socket.state()["events"][-6:]
    ensure_running(sim, receive, control)
    assert control.moveJ(straight, 1.0, 1.0)  # in joint space the same place is fine


def test_dashboard_pause_play_and_program_state(sim, clients) -> None:
    host, _ = sim
    receive, control = clients
    ensure_running(sim, receive, control)
    dashboard = dashboard_client.DashboardClient(host)
    dashboard.connect()
    try:
        assert dashboard.programState() == "PLAYING rtde_control.urp" and dashboard.running()
        dashboard.pause()
        assert dashboard.programState() == "PAUSED rtde_control.urp" and not dashboard.running()
        # Both streams must show the pause before the play: a packet from the pause read late would stop
        # the command below.
        wait_until(
            lambda: receive.getRuntimeState() == 4 and not control.isProgramRunning(),
            what="the streams to show the pause",
        )
        dashboard.play()
        assert dashboard.programState() == "PLAYING rtde_control.urp"
        wait_until(lambda: receive.getRuntimeState() == 2 and control.isProgramRunning())
        assert control.isSteady()  # the resumed script serves commands again
    finally:
        dashboard.disconnect()


def test_bench_robot_reports_round_trips() -> None:
    with ur_simulator(speedup=1.0) as (host, _):
        result = subprocess.run(
            [sys.executable, "-m", "cell.cli", "bench", "robot", "--host", host, "--samples", "5", "--json"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=120,
        )
    assert result.returncode == 0, result.stderr
    rows = json.loads(result.stdout)["results"]
    assert [(r["operation"], r["through"]) for r in rows] == [
        ("zero-length moveL", "ur-rtde"),
        ("TCP pose read", "ur-rtde"),
        ("zero-length moveL", "UR driver"),
        ("TCP pose read", "UR driver"),
    ]
    assert all(r["samples"] == 5 and 0 < r["median_ms"] <= r["p95_ms"] for r in rows)
    assert rows[0]["median_ms"] > 2.0  # the script handshake needs at least one 2 ms controller cycle


def test_a_script_command_not_emulated_stops_the_program_with_a_runtime_error(sim) -> None:
    host, control_socket = sim
    receive = rtde_receive.RTDEReceiveInterface(host)
    control = rtde_control.RTDEControlInterface(host)  # its own client: the stopped script leaves it spent
    try:
        control.toolContact([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])  # a real controller would run it; this one cannot
        wait_until(lambda: receive.getRuntimeState() == 1, what="the program to stop")
        events = control_socket.state()["events"]
        assert any("runtime error: script command tool_contact (25) is not emulated" in e for e in events), events
    finally:
        control.disconnect()
        receive.disconnect()
