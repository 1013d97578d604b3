"""The `Robot` of a Universal Robots e-Series arm, over ur-rtde (RTDE, script and dashboard).

The ur-rtde interfaces live in a supervised child process (drivers/ur_link.py); every call crosses
one pipe under one lock, because the control interface is not thread-safe. ur-rtde answers False
where it fails, so every answer is checked and turned into a DeviceError kind with its alarm code.

Moves are sent asynchronously and then watched: the lock is free between polls, so the watchdog
kicker keeps kicking and `stop()` can cut in. The controller's RTDE watchdog is armed at start: if
this process stops kicking (it died or hung), the controller stops the program and the arm.
The recovery ladder (UR's ROS 2 driver's) runs only when the cell calls `recover()`.
"""

from __future__ import annotations

import math
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any, NamedTuple

import numpy as np
import structlog

from drivers.errors import (
    CommandRefused,
    DeviceConnectionError,
    DeviceError,
    DeviceTimeout,
    EmergencyStop,
    MotionInterrupted,
    ProtectiveStop,
)
from drivers.robot import SafetyState, SteadyPose, raise_for_safety
from drivers.ur_interface import TOOL_SHIFT, RobotMode, RuntimeState, SafetyMode
from vision.geometry import Array, pose_transform, transform_pose

log = structlog.get_logger("drivers.ur")
RESTART_ATTEMPTS = 3
RATE_BASELINE_S = 0.5  # the stream's clock rate is measured over at least this


class Gap(NamedTuple):
    """A gap in the state stream over stale_s: a program seen stopped soon after it is the stall's."""

    seconds: float
    ended_at: float  # monotonic
    sent_after: float  # a packet stamped past this was sent after the stall


NO_GAP = Gap(0.0, -math.inf, math.inf)  # no gap to blame a stop on


@dataclass(frozen=True)
class URSettings:
    """Timings of the UR driver; the defaults suit a UR e-Series controller on a cell network."""

    watchdog_hz: float = 2.0  # the controller stops the program without a kick for 1 / watchdog_hz
    kick_hz: float = 10.0
    connect_attempts: int = 5
    backoff_s: float = 0.5  # first wait between connection attempts, doubled each time
    backoff_max_s: float = 8.0
    connect_timeout_s: float = 30.0  # ur-rtde's own connection waits, through the link
    call_timeout_s: float = 10.0  # one ur-rtde call, through the link
    poll_s: float = 0.002  # while watching a move: the controller streams its state every 2 ms
    stale_s: float = 1.0  # the state stream older than this is a stall
    move_timeout_s: float = 120.0
    program_start_s: float = 10.0
    unlock_timeout_s: float = 15.0  # UR refuses an unlock within 5 s of the stop
    power_timeout_s: float = 60.0
    stop_deceleration: float = 2.0  # m/s^2 for stopL, rad/s^2 for stopJ
    position_tolerance_mm: float = 0.1  # a move has arrived within these
    joint_tolerance_rad: float = 1e-4
    settle_s: float = 0.5  # for the streamed state to show what the controller's answer already told


class URRobot:
    def __init__(self, host: str, settings: URSettings = URSettings(), model: str | None = None) -> None:
        """`model` (ur3e, ur5e, ur10e, ur16e): the arm the cell is planned for; connecting to another fails."""
        self.host = host
        self.settings = settings
        self.model = model
        self.device = f"UR at {host}"
        self._lock = threading.RLock()
        self._process: subprocess.Popen | None = None
        self._pipe: Connection | None = None
        self._kicker: threading.Thread | None = None
        self._closing = threading.Event()
        self._stop_requested = threading.Event()
        self._moving_linear = False
        self._stamp: tuple[float | None, float] = (None, 0.0)  # the state stream's last timestamp, and when it was new
        self._last_gap = NO_GAP  # the last gap in the stream over stale_s
        self._first_stamp: tuple[float, float] | None = (
            None  # the first packet's timestamp and when: the stream's clock rate
        )
        self._stall_gap_s: float | None = (
            None  # a gap in the stream that ended with the program stopped, while it has not run since
        )
        self._payload: tuple[float, list[float]] | None = None

    # ------------------------------------------------------------------ link
    def connect(self) -> None:
        """Connect (again), with backoff; start the program, arm the watchdog, restore TCP and payload."""
        self._closing.clear()
        delay = self.settings.backoff_s
        for attempt in range(1, self.settings.connect_attempts + 1):
            try:
                self._start_link()
                break
            except DeviceConnectionError as error:
                log.warning("robot_connect_failed", host=self.host, attempt=attempt, error=str(error))
                if attempt == self.settings.connect_attempts:
                    raise
                time.sleep(delay)
                delay = min(delay * 2, self.settings.backoff_max_s)
        self._check_model()
        self._wait_program()
        self._configure_program()
        if self._kicker is None or not self._kicker.is_alive():
            self._kicker = threading.Thread(target=self._kick, name="ur-watchdog", daemon=True)
            self._kicker.start()
        log.info("robot_connected", host=self.host)

    def _check_model(self) -> None:
        """The cell's reach, walls and speeds are planned for one arm: another one must not run them."""
        if self.model is None:
            return
        reported = str(self._call("dashboard", "getRobotModel")).strip()
        if reported.upper() != self.model.removesuffix("e").upper():
            self.close()
            raise DeviceError(
                self.device, f"the controller reports a {reported} arm, the cell is configured for a {self.model}"
            )

    def _start_link(self) -> None:
        self._end_link()
        self._first_stamp = None  # a controller restarted meanwhile starts its clock again
        parent, child = socket.socketpair()
        process = subprocess.Popen(
            [sys.executable, "-m", "drivers.ur_link", self.host, str(child.fileno())],
            pass_fds=[child.fileno()],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
        )
        child.close()
        pipe = Connection(parent.detach())
        try:
            if not pipe.poll(self.settings.connect_timeout_s):
                raise DeviceConnectionError(
                    self.device, f"no answer in {self.settings.connect_timeout_s:g} s while connecting"
                )
            reply = pipe.recv()
        except (EOFError, OSError):
            reply = ("error", "EOFError", "the link process ended while connecting")
        except DeviceConnectionError:
            _stop_process(process)
            pipe.close()
            raise
        if reply[0] != "ok":
            _stop_process(process)
            pipe.close()
            raise DeviceConnectionError(self.device, f"cannot connect: {reply[2]}")
        with self._lock:
            self._process, self._pipe = process, pipe

    def _end_link(self) -> None:
        with self._lock:
            process, pipe = self._process, self._pipe
            self._process = self._pipe = None
        if pipe is not None:
            try:
                pipe.send(("close", "", ()))
                pipe.poll(2.0)
            except (OSError, EOFError):
                pass
            pipe.close()
        if process is not None:
            _stop_process(process)

    def close(self) -> None:
        self._closing.set()
        if self._kicker is not None:
            self._kicker.join(timeout=2)
        self._end_link()

    @property
    def connected(self) -> bool:
        return self._pipe is not None and self._process is not None and self._process.poll() is None

    def _call(self, target: str, method: str = "", *args: Any) -> Any:
        """One ur-rtde call; a link that was lost is first reconnected (with backoff)."""
        if not self.connected and not self._closing.is_set():
            self.connect()
        return self._round_trip(target, method, *args)

    def _round_trip(self, target: str, method: str = "", *args: Any) -> Any:
        """One ur-rtde call in the link process; a lost link is a DeviceConnectionError."""
        with self._lock:
            if not self.connected:
                raise DeviceConnectionError(self.device, "not connected")
            pipe = self._pipe
            assert pipe is not None
            started = time.monotonic()
            try:
                pipe.send((target, method, args))
                if not pipe.poll(self.settings.call_timeout_s):
                    self._lost(f"{method or target} got no answer in {self.settings.call_timeout_s:g} s")
                reply = pipe.recv()
            except (EOFError, OSError):
                self._lost("the connection to the controller dropped")
            if reply[0] == "lost":
                self._lost(f"{method or target}: {reply[2]} (the connection to the controller dropped)")
        if reply[0] != "ok":
            # a refusal comes back at once; a failure after a wait, or while the stream stalls, was no answer in time
            if target != "status":
                if time.monotonic() - started > self.settings.stale_s:
                    raise DeviceTimeout(self.device, f"{method}: {reply[2]} (no answer in time)")
                self._fresh_status()  # a stalled stream raises DeviceTimeout
            raise CommandRefused(self.device, f"{method}: {reply[2]}")
        return reply[1]

    def _lost(self, why: str) -> None:
        process = self._process
        self._process = self._pipe = None
        if process is not None:
            process.kill()  # hung or already ending: it must not hold the controller's sockets
            process.wait(timeout=3)
        log.error("robot_connection_lost", host=self.host, reason=why)
        raise DeviceConnectionError(self.device, why)

    def _kick(self) -> None:
        """Kick the controller's watchdog, and watch the state stream between the cell's calls, so that a
        stall is seen even while the arm is at rest."""
        while not self._closing.wait(1.0 / self.settings.kick_hz):
            if not self.connected:
                continue
            try:
                self._round_trip("control", "kickWatchdog")
                self._note_stream(self._round_trip("status"), "watch")
            except DeviceError:
                pass  # the next command reports it; a missed kick is what the watchdog is for

    def _checked(self, what: str, result: object) -> None:
        """ur-rtde's False: find out why from the controller's state and raise that."""
        if result is not False:
            return
        self._fresh_status()  # a stalled stream raises DeviceTimeout: no answer could have come back, not a refusal
        state = self.safety()
        settled = time.monotonic() + self.settings.settle_s
        while state.ready and time.monotonic() < settled:  # the cause may reach the state stream a packet later
            time.sleep(self.settings.poll_s)
            state = self.safety()
        self._raise_for(state, what)
        self._raise_if_stopped_by_a_stall(state, what)
        if not state.program_running:
            log.warning("robot_program_stopped", host=self.host, command=what)
            self._restart_program()
            raise CommandRefused(
                self.device,
                f"{what}: the controller refused it and stopped the program "
                "(target out of reach, beyond the limits or singular)",
            )
        raise CommandRefused(self.device, f"{what}: refused by the controller")

    def _raise_for(self, state: SafetyState, what: str) -> None:
        raise_for_safety(self.device, state, what)

    def _status(self) -> dict[str, Any]:
        """The latest state; one that has not changed for stale_s between reads is a stalled stream
        (what it says, the tool inputs included, may be old)."""
        status = self._call("status")
        if not status["q"]:
            raise DeviceTimeout(self.device, "the controller's state stream has stopped")
        self._note_stream(status, "state")
        return status

    def _note_stream(self, status: dict[str, Any], what: str) -> None:
        """Track the stream's timestamp, read at least at the kicker's rate: one unchanged for stale_s is a
        stall (DeviceTimeout). A gap that long (the reads came back unchanged, or not at all: ur-rtde's
        kick waits on its stalled stream) and a program first seen stopped within stale_s of its end
        is a program that did not outlive the stall. Within, not at: the first packets after a gap can
        be ones ur-rtde received as the stall began, still showing the program running. A packet sent
        after the stall (its timestamp past the one before the gap by more than half the gap, on the
        controller's clock) that shows the program running closes the gap: a later stop is not the stall's."""
        with self._lock:  # the watchdog kicker notes the stream too
            now = time.monotonic()
            gap = now - self._stamp[1]
            if status["timestamp"] == self._stamp[0]:
                if gap > self.settings.stale_s:
                    raise DeviceTimeout(self.device, f"{what}: the controller's state stream stalled for {gap:.1f} s")
                return
            stamp = float(status["timestamp"])
            if self._first_stamp is None:
                self._first_stamp = (stamp, now)
            before, seen = self._stamp
            if gap > self.settings.stale_s and before is not None:  # the first packet ends no gap
                self._last_gap = Gap(gap, now, before + self._stream_rate(before, seen) * gap / 2)
            if status["runtime_state"] == RuntimeState.PLAYING:
                self._stall_gap_s = None
                if stamp > self._last_gap.sent_after:
                    self._last_gap = NO_GAP
            elif self._stall_gap_s is None and now - self._last_gap.ended_at <= self.settings.stale_s:
                self._stall_gap_s = self._last_gap.seconds
                log.warning("robot_program_stopped_in_a_gap", host=self.host, gap_s=round(self._stall_gap_s, 2))
            self._stamp = (status["timestamp"], now)

    def _stream_rate(self, stamp: float, now: float) -> float:
        """The controller's clock against ours, from the first packet to this one (seen at `now`): 1 on a UR,
        faster on a simulator run sped up; 1 until there is a baseline to tell."""
        assert self._first_stamp is not None
        first, since = self._first_stamp
        return (stamp - first) / (now - since) if now - since > RATE_BASELINE_S else 1.0

    def _raise_if_stopped_by_a_stall(self, state: SafetyState, what: str) -> None:
        """A program found stopped that stopped during a stall of the stream (its watchdog's kicks and the
        cell's commands went unanswered with it) is the stall's timeout, not a refusal or an interruption."""
        if not state.program_running and self._stall_gap_s is not None:
            raise DeviceTimeout(
                self.device,
                f"{what}: the controller's program stopped while no new state reached the "
                f"cell for {self._stall_gap_s:.1f} s (its stream or the link stalled)",
            )

    # ------------------------------------------------------------------ program
    def _wait_program(self) -> None:
        """Until both streams show the program running: ur-rtde's control interface refuses before."""
        deadline = time.monotonic() + self.settings.program_start_s
        while self._status()["runtime_state"] != RuntimeState.PLAYING or not self._call("control", "isProgramRunning"):
            if time.monotonic() > deadline:
                raise DeviceTimeout(self.device, "the control program did not start")
            time.sleep(self.settings.poll_s)

    def _configure_program(self) -> None:
        """What a (re)started control script forgets: the watchdog, the TCP (the flange: the cell plans
        flange poses with its own tool transform), the payload."""
        self._checked("setWatchdog", self._call("control", "setWatchdog", self.settings.watchdog_hz))
        self._checked("setTcp", self._call("control", "setTcp", [0.0] * 6))
        if self._payload is not None:
            self._checked("setPayload", self._call("control", "setPayload", *self._payload))

    def _program_running(self, what: str) -> None:
        """Before a command for the control script: the program stopped under the cell (its RTDE watchdog
        expired, or a stop from outside) is said so, not taken for a refusal of this command."""
        state = self.safety()
        self._raise_for(state, what)
        self._raise_if_stopped_by_a_stall(state, what)
        if not state.program_running:
            raise MotionInterrupted(
                self.device,
                f"{what}: the controller's program had stopped (its RTDE watchdog "
                "expired, or it was stopped from outside)",
            )

    def _restart_program(self) -> None:
        self._call("dashboard", "stop")
        self._call("control", "reuploadScript")
        self._wait_program()
        self._configure_program()

    # ------------------------------------------------------------------ state
    def tcp_pose(self) -> Array:
        return pose_transform(self._status()["pose"], 1000.0)

    def joints(self) -> Array:
        return np.array(self._status()["q"])

    def safety(self) -> SafetyState:
        status = self._status()
        return SafetyState(status["safety_mode"], status["robot_mode"], status["runtime_state"] == RuntimeState.PLAYING)

    def digital_output(self, index: int) -> bool:
        """The standard digital output as the controller reports it (set, not just asked for)."""
        return bool(int(self._status()["outputs"]) >> index & 1)

    def tool_inputs(self, fresh: bool = False) -> tuple[bool, bool]:
        """The two tool inputs; `fresh`: from a packet that arrived after this call (a stalled stream
        raises DeviceTimeout instead of showing old inputs)."""
        bits = int((self._fresh_status() if fresh else self._status())["inputs"])
        return bool(bits >> TOOL_SHIFT & 1), bool(bits >> (TOOL_SHIFT + 1) & 1)

    def wait_steady(self, timeout_s: float) -> SteadyPose:
        """Wait until the controller says the arm is at rest; the pose is the one read right then."""
        deadline = time.monotonic() + timeout_s
        while True:
            with self._lock:
                steady = self._call("control", "isSteady")
                status = self._status()
            if steady:
                return SteadyPose(pose_transform(status["pose"], 1000.0), np.array(status["q"]), status["timestamp"])
            self._raise_for(SafetyState(status["safety_mode"], status["robot_mode"], True), "wait for rest")
            if time.monotonic() > deadline:
                raise DeviceTimeout(self.device, f"the arm did not come to rest in {timeout_s:g} s")
            time.sleep(self.settings.poll_s)

    # ------------------------------------------------------------------ motion
    def move_joints(self, joints: Sequence[float] | Array, speed_rad_s: float, acceleration_rad_s2: float) -> None:
        target = [float(q) for q in joints]
        self._move(
            "moveJ",
            target,
            speed_rad_s,
            acceleration_rad_s2,
            linear=False,
            arrived=lambda s: (
                max(abs(a - b) for a, b in zip(s["q"], target, strict=True)) <= self.settings.joint_tolerance_rad
            ),
        )

    def move_linear(self, T_base_tool: Array, speed_mm_s: float, acceleration_mm_s2: float) -> None:
        pose = transform_pose(T_base_tool, 0.001).tolist()
        goal = np.asarray(T_base_tool, dtype=float)
        self._move(
            "moveL",
            pose,
            speed_mm_s / 1000.0,
            acceleration_mm_s2 / 1000.0,
            linear=True,
            arrived=lambda s: (
                _distance_mm(pose_transform(s["pose"], 1000.0), goal) <= self.settings.position_tolerance_mm
            ),
        )

    def _move(
        self,
        command: str,
        target: list[float],
        speed: float,
        acceleration: float,
        linear: bool,
        arrived: Callable[[dict[str, Any]], bool],
    ) -> None:
        if not (math.isfinite(speed) and math.isfinite(acceleration)) or speed <= 0 or acceleration <= 0:
            raise CommandRefused(self.device, f"{command}: speed and acceleration must be positive")
        self._stop_requested.clear()
        with self._lock:
            self._moving_linear = linear
            self._program_running(command)
            self._checked(command, self._call("control", command, target, speed, acceleration, True))
        started = time.monotonic()
        while True:
            time.sleep(self.settings.poll_s)
            status = self._round_trip("status")  # a link lost mid-move is reported, not papered over
            now = time.monotonic()
            self._note_stream(status, command)
            state = SafetyState(
                status["safety_mode"], status["robot_mode"], status["runtime_state"] == RuntimeState.PLAYING
            )
            self._raise_for(state, command)
            self._raise_if_stopped_by_a_stall(state, command)
            if not state.program_running:
                self._interrupted(command, f"the control program stopped during the move ({state})")
            if status["progress"] < 0:
                break
            if now - started > self.settings.move_timeout_s:
                self.stop()
                raise DeviceTimeout(self.device, f"{command}: not done after {self.settings.move_timeout_s:g} s")
        if self._stop_requested.is_set():
            raise MotionInterrupted(self.device, f"{command}: stopped on request")
        settled = time.monotonic() + self.settings.settle_s
        while not arrived(self._round_trip("status")):  # the state stream may trail the move's end by a packet
            if time.monotonic() > settled:
                self._interrupted(command, "ended away from its target")
            time.sleep(self.settings.poll_s)

    def _interrupted(self, command: str, why: str) -> None:
        """A move cut short: by a stop that the safety state shows a packet later (raised as that
        stop), or else a MotionInterrupted."""
        settled = time.monotonic() + self.settings.settle_s
        while True:
            state = self.safety()
            self._raise_for(state, command)
            if time.monotonic() > settled:
                raise MotionInterrupted(self.device, f"{command}: {why}")
            time.sleep(self.settings.poll_s)

    def stop(self) -> None:
        """Decelerate the current move to rest (callable from any thread while a move is watched). With
        the link down it does not reconnect first: the controller's watchdog has stopped the program."""
        self._stop_requested.set()
        if not self.connected:
            raise DeviceConnectionError(
                self.device, "stop: not connected (the controller's RTDE watchdog stops the arm)"
            )
        with self._lock:
            command = "stopL" if self._moving_linear else "stopJ"
            self._call("control", command, self.settings.stop_deceleration, False)

    # ------------------------------------------------------------------ set-up and kinematics
    def set_payload(self, mass_kg: float, cog_mm: Sequence[float] | Array) -> None:
        payload = (float(mass_kg), [float(c) / 1000.0 for c in cog_mm])
        self._checked("setPayload", self._call("control", "setPayload", *payload))
        self._payload = payload

    def inverse_kinematics(self, T_base_tool: Array, near: Sequence[float] | None = None) -> Array | None:
        """Joints for the TCP at this pose nearest `near` (default: the current joints), or None."""
        pose = transform_pose(T_base_tool, 0.001).tolist()
        with self._lock:
            seed = list(near) if near is not None else self._status()["q"]
            try:
                if not self._call("control", "getInverseKinematicsHasSolution", pose, seed):
                    return None
                return self._six("getInverseKinematics", self._call("control", "getInverseKinematics", pose, seed))
            except CommandRefused:  # the control script stops in a stop: say which stop, not that IK failed
                self._program_running("inverse kinematics")
                raise

    def _six(self, what: str, values: Any) -> Array:
        """Six finite numbers, as joints and poses are; anything else (ur-rtde answers an empty list for
        a command whose answer never came) is a failure of the call, not an answer."""
        array = np.asarray(values if values is not None else [], dtype=float)
        if array.shape != (6,) or not np.all(np.isfinite(array)):
            self._fresh_status()  # a stalled stream raises DeviceTimeout
            raise CommandRefused(self.device, f"{what}: the controller answered {values!r}, not six numbers")
        return array

    def forward_kinematics(self, joints: Sequence[float]) -> Array:
        """The TCP's pose (base frame) at these joints, by the controller's own (calibrated) kinematics."""
        with self._lock:
            try:
                return pose_transform(
                    self._six(
                        "getForwardKinematics",
                        self._call("control", "getForwardKinematics", [float(q) for q in joints]),
                    ),
                    1000.0,
                )
            except CommandRefused:
                self._program_running("forward kinematics")
                raise

    # ------------------------------------------------------------------ IO
    def set_digital_output(self, index: int, value: bool) -> None:
        self._checked(f"standard digital output {index}", self._call("io", "setStandardDigitalOut", index, value))

    def set_tool_output(self, index: int, value: bool) -> None:
        self._checked(f"tool digital output {index}", self._call("io", "setToolDigitalOut", index, value))

    # ------------------------------------------------------------------ recovery
    def recover(self) -> None:
        """The recovery ladder, run when the cell is told to (Unhold, Clear), never by itself.

        Protective stop: unlock (retrying while the controller refuses), stop the program, restart it.
        Violation or fault: restart the safety system, power on, release the brakes, restart.
        Emergency stop: nothing to do until a person releases it.
        """
        if not self.connected:
            self.connect()
        state = self._fresh_safety()
        log.info("robot_recovery_started", host=self.host, state=str(state))
        if state.emergency_stop:
            raise EmergencyStop(self.device, "the emergency stop must be released by a person first")
        if state.protective_stop:
            self._unlock_protective_stop()
        if state.fault:
            self._call("dashboard", "restartSafety")
            self._await(
                "the safety system to restart",
                lambda s: s.safety_mode == SafetyMode.NORMAL,
                self.settings.power_timeout_s,
            )
        if self._fresh_safety().robot_mode != RobotMode.RUNNING:
            self._call("dashboard", "powerOn")
            self._await(
                "power on", lambda s: s.robot_mode in (RobotMode.IDLE, RobotMode.RUNNING), self.settings.power_timeout_s
            )
            self._call("dashboard", "brakeRelease")
            self._await("brake release", lambda s: s.robot_mode == RobotMode.RUNNING, self.settings.power_timeout_s)
        for _ in range(RESTART_ATTEMPTS):  # a state read just after a stall may still be an old one: look again
            state = self._fresh_safety()
            # ur-rtde's control interface must see its script too: after a dropped link the controller
            # may play a program whose commands no longer reach it
            if state.ready and self._call("control", "isProgramRunning"):
                log.info("robot_recovered", host=self.host)
                return
            self._raise_for(state, "recover")
            self._restart_program()
        raise CommandRefused(self.device, f"recovery did not bring the arm back ({state})")

    def _fresh_safety(self) -> SafetyState:
        """The state from a packet that arrived after this call: what recovery decides on must not be stale
        (after a stall or a paused link the last packet can be seconds old)."""
        status = self._fresh_status()
        return SafetyState(status["safety_mode"], status["robot_mode"], status["runtime_state"] == RuntimeState.PLAYING)

    def _fresh_status(self) -> dict[str, Any]:
        """The status from a packet that arrived after this call; a stream that brings none within
        stale_s raises DeviceTimeout (in `_status`)."""
        first = self._status()["timestamp"]
        while (status := self._status())["timestamp"] == first:
            time.sleep(self.settings.poll_s)
        return status

    def _unlock_protective_stop(self) -> None:
        deadline = time.monotonic() + self.settings.unlock_timeout_s
        while True:
            try:
                self._call("dashboard", "unlockProtectiveStop")
                self._call("dashboard", "closeSafetyPopup")
                break
            except CommandRefused as refusal:  # UR refuses within 5 s of the stop
                if time.monotonic() > deadline:
                    raise ProtectiveStop(self.device, f"unlock refused until the timeout: {refusal}") from refusal
                time.sleep(0.5)
        self._await(
            "the protective stop to clear", lambda s: s.safety_mode == SafetyMode.NORMAL, self.settings.unlock_timeout_s
        )

    def _await(self, what: str, condition: Callable[[SafetyState], bool], timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not condition(state := self.safety()):
            if state.emergency_stop:
                raise EmergencyStop(self.device, f"emergency stop while waiting for {what}")
            if time.monotonic() > deadline:
                raise DeviceTimeout(self.device, f"waited {timeout_s:g} s for {what} ({state})")
            time.sleep(self.settings.poll_s)


def _stop_process(process: subprocess.Popen) -> None:
    """The link process ends by itself on close; one that does not is killed, by its PID."""
    try:
        process.wait(timeout=3)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait(timeout=3)


def _distance_mm(a: Array, b: Array) -> float:
    return float(np.linalg.norm(a[:3, 3] - b[:3, 3]))
