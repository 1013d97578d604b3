"""The simulated UR controller: arm state, motion, safety, IO and the emulated control script.

One lock guards all state. A stepping thread advances the simulated clock every 2 ms of wall
time (times `speedup`), moves the arm along its current profile, runs one pass of the emulated
ur-rtde control script's main loop and checks the RTDE watchdog. The servers only read values and
apply inputs through this object, so every connection sees one consistent controller.
"""

from __future__ import annotations

import itertools
import math
import re
import threading
import time
from collections import deque
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from drivers.ur_interface import (
    EMERGENCY_STOPPED_BIT,
    EMERGENCY_STOPS,
    MOVE_COMMANDS,
    SAFETY_STATUS_BIT,
    TOOL_SHIFT,
    RobotMode,
    RuntimeState,
    SafetyMode,
    ScriptCommand,
)
from drivers.ur_kinematics import (
    JOINT_LIMIT_RAD,
    MODELS,
    ArmModel,
    branch_of,
    forward,
    inverse,
    leading_speed,
    nearest,
    singularity,
    solve_branch,
)
from simulators.events import EventLog
from simulators.ur.fingers import Fingers
from simulators.ur.motion import Braking, JointMove, LinearMove
from simulators.ur.rtde_types import REGISTER_COUNT, TYPES, register
from vision.geometry import Array, invert_transform, pose_transform, transform_pose

STEP_S = 0.002  # the controller's 500 Hz cycle
PROTECTIVE_DECELERATION = 8.0  # rad/s^2 or m/s^2 of a category 2 stop
SINGULAR_MARGIN = 0.02  # rad (m at the shoulder): a moveL this near a singularity is refused, as a UR refuses one
LINE_SAMPLE = 0.005  # m (or rad) between the joint solutions a moveL is checked and followed at
LINE_TURN_SAMPLE = (
    0.02  # rad of the tool's turn between them at most: a line that turns the tool far is followed as closely
)
UNLOCK_DELAY_S = 5.0  # e-Series refuses to unlock a protective stop sooner
PATH_SAMPLES = 20_000  # the joints of the last cycles that moved the arm: 40 s of motion for the world to sweep
HOME_JOINTS = (0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0)


STOP_NAMES: dict[int, str] = {
    ScriptCommand.STOPL: "stopL",
    ScriptCommand.STOPJ: "stopJ",
    ScriptCommand.SPEED_STOP: "speedStop",
}
# The script commands this simulator carries out; any other stops the program with a runtime error, as a
# controller does for a script function it cannot run, rather than answering "done" without effect.
EMULATED_COMMANDS: frozenset[int] = frozenset(
    {
        *MOVE_COMMANDS,
        *STOP_NAMES,
        ScriptCommand.SET_PAYLOAD,
        ScriptCommand.SET_TCP,
        ScriptCommand.GET_TCP_OFFSET,
        ScriptCommand.GET_INVERSE_KINEMATICS_ARGS,
        ScriptCommand.GET_INVERSE_KINEMATICS_DEFAULT,
        ScriptCommand.GET_INVERSE_KINEMATICS_HAS_SOLUTION_ARGS,
        ScriptCommand.GET_FORWARD_KINEMATICS_DEFAULT,
        ScriptCommand.GET_FORWARD_KINEMATICS_ARGS,
        ScriptCommand.IS_POSE_WITHIN_SAFETY_LIMITS,
        ScriptCommand.IS_JOINTS_WITHIN_SAFETY_LIMITS,
        ScriptCommand.IS_STEADY,
        ScriptCommand.PROTECTIVE_STOP,
        ScriptCommand.SET_WATCHDOG,
    }
)
_OFFSET = re.compile(r"# int register offset\s*\n\s*(\d+)|reg_offset_int\s*=\s*(\d+)")


def command_name(command: int) -> str:
    """ur-rtde's name of a script command id, for the log."""
    try:
        return f"script command {ScriptCommand(command).name.lower()} ({command})"
    except ValueError:
        return f"script command {command}"


class ScriptError(Exception):
    """A runtime error of the control script: on the robot it stops the program with a popup."""


@dataclass
class MoveRecord:
    """One move as the log keeps it: what was asked, how long it lasted, how it ended."""

    number: int
    command: str
    speed: float
    acceleration: float
    start_q: list[float]
    target_q: list[float]
    planned_s: float  # the trapezoidal profile's duration, simulated seconds
    sim_s: float | None = None  # simulated seconds until at rest (None while moving)
    wall_s: float | None = None
    result: str = "moving"
    started_wall: float = field(default=0.0, repr=False)  # time.monotonic() when the move began


@dataclass
class FingerWorld:
    """A stand-in for the digital twin's world: when enabled, the fingers closed by tool output 0 find
    these pins (tool inputs 0 and 1), once they have travelled."""

    enabled: bool = False
    pins: tuple[bool, bool] = (True, True)
    fingers: Fingers = field(default_factory=Fingers)


@dataclass(frozen=True)
class _Plan:
    """A checked move with its joint path: joints at shares of the way, interpolated in between."""

    move: JointMove | LinearMove
    shares: Array
    joints: Array  # len(shares) x 6

    def joints_at(self, share: float) -> Array:
        return np.array([np.interp(share, self.shares, self.joints[:, j]) for j in range(6)])


@dataclass
class _Motion:
    plan: JointMove | LinearMove | Braking
    started: float  # simulated time
    record: MoveRecord
    path: _Plan
    asynchronous: bool

    def share(self, t: float) -> float:
        """Share of the way covered t simulated seconds after the start."""
        return self.plan.fraction(t)


@dataclass
class Timing:
    """How well the simulator kept real time since it started (or was last asked to start again): the
    worst gap between two controller cycles (due every STEP_S), between two packets of one RTDE output
    recipe (due at its frequency) and between two packets that fed the armed RTDE watchdog (the
    client's to keep), wall clock. Gaps that an injected stall or loss makes are not counted."""

    cycles: int = 0
    cycle_gap_max_s: float = 0.0
    cycle_work_max_s: float = 0.0  # the longest a cycle's own work took (a moveL's line is solved in its first)
    packets: int = 0
    packet_gap_max_s: float = 0.0
    packet_period_s: float = 0.0  # the due period of the recipe that had the worst gap
    kicks: int = 0  # input packets that fed the armed RTDE watchdog (the client's kicks and commands)
    kick_gap_max_s: float = 0.0
    watchdog_period_s: float = 0.0

    def cycle(self, gap_s: float, work_s: float) -> None:
        self.cycles += 1
        self.cycle_gap_max_s = max(self.cycle_gap_max_s, gap_s)
        self.cycle_work_max_s = max(self.cycle_work_max_s, work_s)

    def packet(self, gap_s: float, period_s: float) -> None:
        self.packets += 1
        if gap_s > self.packet_gap_max_s:
            self.packet_gap_max_s, self.packet_period_s = gap_s, period_s

    def kick(self, gap_s: float, period_s: float) -> None:
        self.kicks += 1
        self.kick_gap_max_s, self.watchdog_period_s = max(self.kick_gap_max_s, gap_s), period_s

    def report(self) -> dict[str, float]:
        return {**asdict(self), "cycle_s": STEP_S}


class Controller:
    def __init__(self, model: str = "ur10e", speedup: float = 1.0) -> None:
        if model not in MODELS:
            raise ValueError(f"unknown model {model!r}; expected one of {sorted(MODELS)}")
        if speedup <= 0:
            raise ValueError("speedup must be positive")
        self.model: ArmModel = MODELS[model]
        self.speedup = speedup
        self.lock = threading.RLock()
        self._wall_start = time.monotonic()
        self._sim_time = 0.0
        self.q = np.array(HOME_JOINTS)
        self.qd = np.zeros(6)
        self.tcp_offset = np.zeros(6)
        self.payload_kg = 0.0
        self.payload_cog = [0.0, 0.0, 0.0]
        self.safety_mode = SafetyMode.NORMAL
        self.robot_mode = RobotMode.RUNNING
        self.runtime_state = RuntimeState.STOPPED
        self.protective_stop_at: float | None = None
        self.estop_pressed = False
        self.digital_outputs = 0  # bits 0-7 standard, 8-15 configurable, 16-17 tool
        self.digital_inputs = 0  # same layout
        self.input_int = [0] * REGISTER_COUNT
        self.input_double = [0.0] * REGISTER_COUNT
        self.output_int = [0] * REGISTER_COUNT
        self.output_double = [0.0] * REGISTER_COUNT
        self.input_bits = [False] * 128
        self.output_bits = [False] * 128
        self.fingers = FingerWorld()
        self.moves: list[MoveRecord] = []
        self.events = EventLog(self.now)
        self.program = ""  # the control script running (or paused), "" when none
        self.loaded_program = ""
        self.refuse_scripts = 0  # fault: this many uploads are ignored
        self.protective_stop_at_fraction: float | None = None  # fault: on the next move at this share
        self._motion: _Motion | None = None
        self._offset = 0
        self._executing = False
        self._command_fields: frozenset[str] = frozenset()  # the fields of the packet that set the command
        self._async_word = 0
        self._watchdog_hz = 0.0
        self._watchdog_kicked = 0.0
        self.kicks_lost_until = 0.0  # wall clock: the watchdog kicks are lost until then (an injected fault)
        self._late_since_kick_s = 0.0  # how late this simulator's own cycles came since the last kick
        self._tcp_pose = transform_pose(self._flange())
        self.path: deque[tuple[int, float, list[float]]] = deque(maxlen=PATH_SAMPLES)
        self._path_seq = 0
        self.timing = Timing()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="ur-controller", daemon=True)

    # ------------------------------------------------------------------ life cycle
    def start(self) -> None:
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)

    def _run(self) -> None:
        next_step = previous = time.monotonic()
        while not self._stop.is_set():
            with self.lock:
                started = time.monotonic()
                self._late_since_kick_s += max(started - previous - STEP_S, 0.0)
                self.step()
                self.timing.cycle(started - previous, time.monotonic() - started)
                previous = started
            next_step += STEP_S
            delay = next_step - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                next_step = time.monotonic()

    def now(self) -> float:
        """Simulated seconds since the controller booted."""
        return self._sim_time

    def step(self) -> None:
        """One controller cycle: clock, motion, script, watchdog."""
        wall = time.monotonic()
        self._sim_time = (wall - self._wall_start) * self.speedup
        previous = self.q.copy()
        self._advance_motion()
        if not np.array_equal(self.q, previous):
            self._path_seq += 1
            self.path.append((self._path_seq, wall, self.q.tolist()))
        self.qd = (self.q - previous) / (STEP_S * self.speedup)
        self._tcp_pose = transform_pose(self._flange() @ pose_transform(self.tcp_offset))
        self._fingers_step()
        if self.program and self.runtime_state == RuntimeState.PLAYING:
            self._check_watchdog(wall)
            if self.runtime_state == RuntimeState.PLAYING:
                self._script_step()

    def _fingers_step(self) -> None:
        fingers = self.fingers
        if not fingers.enabled:
            return
        closed = bool(self.digital_outputs >> TOOL_SHIFT & 1)
        fingers.fingers.valve(closed, self.now())
        if fingers.fingers.arrived(self.now()):
            bits = sum(1 << (TOOL_SHIFT + i) for i, pin in enumerate(fingers.pins) if pin and closed)
            self.set_digital_inputs(bits, 0b11 << TOOL_SHIFT)

    def log(self, event: str) -> None:
        self.events.add(event)

    def path_since(self, seq: int, limit: int) -> dict[str, Any]:
        """The joints of the first `limit` cycles that moved the arm after sample `seq`, with the wall-clock
        time of each (the world sweeps the tool along them), and the arm's `io` of this moment; `lost` when
        the oldest asked for is gone from the buffer."""
        oldest = self.path[0][0] if self.path else self._path_seq + 1  # the samples' numbers run on by one
        start = max(seq + 1 - oldest, 0)
        samples = list(itertools.islice(self.path, start, start + limit))
        lost = bool(samples) and samples[0][0] > seq + 1 and seq > 0
        return {"samples": samples, "lost": lost, **self.io()}

    def io(self) -> dict[str, Any]:
        """What a physical world sees of the arm now: its joints, its outputs, its clock."""
        return {"joints": self.q.tolist(), "digital_outputs": self.digital_outputs, "sim_time_s": self.now()}

    # ------------------------------------------------------------------ kinematics
    def _flange(self, q: Array | None = None) -> Array:
        return forward(self.model, self.q if q is None else q)

    def tcp_transform(self, q: Array | None = None, tcp: Array | None = None) -> Array:
        return self._flange(q) @ pose_transform(self.tcp_offset if tcp is None else tcp)

    def solve(self, pose: Array, near: Array | None = None) -> Array | None:
        """Joints within the limits nearest `near` that put the TCP at this pose, or None."""
        flange = pose_transform(pose) @ invert_transform(pose_transform(self.tcp_offset))
        return nearest(inverse(self.model, flange), self.q if near is None else near)

    # ------------------------------------------------------------------ motion
    @property
    def moving(self) -> bool:
        return self._motion is not None

    def steady(self) -> bool:
        return self._motion is None and float(np.max(np.abs(self.qd))) < 1e-6

    def plan_move(self, command: str, target: Array, speed: float, acceleration: float) -> _Plan:
        """The move for a command, or ScriptError when the controller would refuse it."""
        if speed <= 0 or acceleration <= 0:
            raise ScriptError(f"{command}: speed and acceleration must be positive")
        if command in ("moveJ", "moveJ_IK"):
            joints = target if command == "moveJ" else self.solve(target)
            if joints is None:
                raise ScriptError(f"{command}: inverse kinematics failed, the pose is out of reach")
            if np.any(np.abs(joints) > JOINT_LIMIT_RAD):
                raise ScriptError(f"{command}: target joints beyond the joint limits")
            # the arm's motors go no faster than their rating, whatever the command asks
            move = JointMove.plan(self.q, joints, leading_speed(self.model, self.q, joints, speed), acceleration)
            return _Plan(move, np.array([0.0, 1.0]), np.array([self.q, joints]))
        end = pose_transform(target) if command == "moveL" else self.tcp_transform(np.asarray(target))
        line = LinearMove.plan(self.tcp_transform(), end, speed, acceleration)
        samples = max(line.profile.distance / LINE_SAMPLE, line.angle / LINE_TURN_SAMPLE)
        shares = np.linspace(0.0, 1.0, max(2, int(samples) + 2))
        try:
            branch = branch_of(self.model, self.q)
        except ValueError:
            raise ScriptError(f"{command}: the arm starts at a singularity") from None
        tool_inverse = invert_transform(pose_transform(self.tcp_offset))
        path = [self.q]
        for share in shares[1:]:
            on_branch = solve_branch(self.model, line.along(float(share)) @ tool_inverse, branch)
            solution = None if on_branch is None else nearest([on_branch], path[-1])
            if solution is None:
                raise ScriptError(f"{command}: the line leaves the reachable space")
            reason = singularity(self.model, solution, SINGULAR_MARGIN)
            if not reason and float(np.max(np.abs(solution - path[-1]))) > 0.2:
                # the joints jump where the line passes close to a singularity between two samples
                reason = singularity(self.model, path[-1], 0.2) or "a joint flip"
            if reason:
                raise ScriptError(f"{command}: {reason} on the line")
            path.append(solution)
        joints = np.array(path)
        # the arm's motors go no faster than their rating: a line that turns the tool far over a short way
        # (the last wrist half round in 60 mm) is slowed until no joint exceeds it
        turns_per_share = np.abs(np.diff(joints, axis=0)) / np.diff(shares)[:, None]
        fastest = np.max(turns_per_share / np.asarray(self.model.joint_speed_rad_s), axis=0)
        needed = float(np.max(fastest)) / max(line.profile.distance, 1e-12)  # joint rating used per m/s of path speed
        if needed * speed > 1.0:
            line = LinearMove.plan(line.start, line.target, 1.0 / needed, acceleration)
        return _Plan(line, shares, joints)

    def start_move(self, command: str, target: Array, speed: float, acceleration: float, asynchronous: bool) -> None:
        plan = self.plan_move(command, np.asarray(target, dtype=float), speed, acceleration)
        if self._motion is not None:
            self._finish_motion("replaced")
        record = MoveRecord(
            len(self.moves) + 1,
            command,
            speed,
            acceleration,
            self.q.tolist(),
            plan.joints[-1].tolist(),
            plan.move.duration,
            started_wall=time.monotonic(),
        )
        self.moves.append(record)
        self._motion = _Motion(plan.move, self.now(), record, plan, asynchronous)
        if asynchronous:
            self._async_word = self._async_status(running=True, progress=0)
            self.output_int[self._offset + 2] = self._async_word

    def brake(self, deceleration: float, result: str) -> None:
        """Bring the current move to rest at this deceleration (stopJ, stopL, a protective stop)."""
        motion = self._motion
        if motion is None or isinstance(motion.plan, Braking):
            return
        motion.plan = Braking(motion.path.move, self.now() - motion.started, deceleration)
        motion.record.result = result

    def _advance_motion(self) -> None:
        motion = self._motion
        if motion is None:
            return
        t = self.now() - motion.started
        trigger = self.protective_stop_at_fraction
        if trigger is not None and not isinstance(motion.plan, Braking) and motion.share(t) >= trigger:
            self.protective_stop_at_fraction = None
            self.protective_stop("injected fault")
        self.q = motion.path.joints_at(motion.share(t))
        if t >= motion.plan.duration:
            self._finish_motion(
                "reached" if motion.record.result == "moving" else motion.record.result, motion.plan.duration
            )

    def _finish_motion(self, result: str, sim_s: float | None = None) -> None:
        motion = self._motion
        if motion is None:
            return
        record = motion.record
        record.result = result
        record.sim_s = sim_s if sim_s is not None else self.now() - motion.started
        record.wall_s = time.monotonic() - record.started_wall
        self._motion = None
        if motion.asynchronous:
            self._async_word = self._async_status(running=False, progress=0)
        if self._executing and not motion.asynchronous and result == "reached":
            self.output_int[self._offset] = 2  # a synchronous move reports done when at rest

    def _halt(self, result: str) -> None:
        """Stop at once (power cut, program end): no braking profile."""
        if self._motion is not None:
            self._finish_motion(result)

    # ------------------------------------------------------------------ safety
    def protective_stop(self, cause: str) -> None:
        if self.safety_mode != SafetyMode.NORMAL:
            return
        self.log(f"protective stop: {cause}")
        self.safety_mode = SafetyMode.PROTECTIVE_STOP
        self.protective_stop_at = self.now()
        self.brake(PROTECTIVE_DECELERATION, "protective stop")
        if self.runtime_state == RuntimeState.PLAYING:
            self.runtime_state = RuntimeState.PAUSED

    def emergency_stop(self) -> None:
        self.log("emergency stop pressed")
        self.estop_pressed = True
        self.safety_mode = SafetyMode.ROBOT_EMERGENCY_STOP
        self._halt("emergency stop")
        self.robot_mode = RobotMode.POWER_OFF
        self.stop_program("emergency stop")

    def release_emergency_stop(self) -> None:
        """A person turns the button back; the arm stays powered off until powered on."""
        self.log("emergency stop released")
        self.estop_pressed = False
        if self.safety_mode in EMERGENCY_STOPS:
            self.safety_mode = SafetyMode.NORMAL

    def safety_fault(self, mode: SafetyMode) -> None:
        self.log(f"safety {mode.name.lower()}")
        self.safety_mode = mode
        self._halt(mode.name.lower())
        self.robot_mode = RobotMode.POWER_OFF
        self.stop_program(mode.name.lower())

    def unlock_protective_stop(self) -> str:
        if self.safety_mode != SafetyMode.PROTECTIVE_STOP:
            return "Protective stop releasing"  # nothing to release: the controller answers the same
        since = self.now() - (self.protective_stop_at or 0.0)
        if since < UNLOCK_DELAY_S:
            return (
                "Cannot unlock protective stop until 5s after occurrence. "
                "Always inspect cause of protective stop before unlocking"
            )
        self.safety_mode = SafetyMode.NORMAL
        self.log("protective stop unlocked")
        return "Protective stop releasing"

    def restart_safety(self) -> None:
        if self.estop_pressed:
            return
        self.log("safety restarted")
        self.safety_mode = SafetyMode.NORMAL
        self._halt("safety restart")
        self.robot_mode = RobotMode.POWER_OFF
        self.stop_program("safety restart")

    def power_on(self) -> bool:
        if self.safety_mode != SafetyMode.NORMAL:
            return False
        if self.robot_mode == RobotMode.POWER_OFF:
            self.robot_mode = RobotMode.IDLE
        return True

    def power_off(self) -> None:
        self._halt("power off")
        self.robot_mode = RobotMode.POWER_OFF
        self.stop_program("power off")

    def brake_release(self) -> bool:
        if self.safety_mode != SafetyMode.NORMAL or self.robot_mode == RobotMode.POWER_OFF:
            return False
        self.robot_mode = RobotMode.RUNNING
        return True

    def robot_status_bits(self) -> int:
        powered = self.robot_mode != RobotMode.POWER_OFF
        return int(powered) | (int(self.runtime_state == RuntimeState.PLAYING) << 1)

    def safety_status_bits(self) -> int:
        bits = 1 << SAFETY_STATUS_BIT[self.safety_mode]
        if self.safety_mode in EMERGENCY_STOPS:
            bits |= 1 << EMERGENCY_STOPPED_BIT
        return bits

    # ------------------------------------------------------------------ program
    def load_script(self, text: str) -> bool:
        """A `def name(): ... end` program arrived on the script socket: run it (False if refused)."""
        if self.refuse_scripts > 0:
            self.refuse_scripts -= 1
            self.log("script refused (injected fault)")
            return False
        if self.safety_mode != SafetyMode.NORMAL or self.robot_mode != RobotMode.RUNNING:
            self.log("script ignored: the arm is not running")
            return False
        match = _OFFSET.search(text)
        self._offset = int(next(g for g in match.groups() if g)) if match else 0
        name = re.match(r"\s*def\s+(\w+)\s*\(", text)
        self.program = name.group(1) if name else "script"
        self._executing = False
        self._watchdog_hz = 0.0
        self._async_word = self._async_status(running=False, progress=0)
        self.runtime_state = RuntimeState.PLAYING
        self.output_int[self._offset] = 1
        self.log(f"program {self.program} started (register offset {self._offset})")
        return True

    def stop_program(self, cause: str) -> None:
        if self.program or self.runtime_state != RuntimeState.STOPPED:
            self.log(f"program stopped: {cause}")
        if self._motion is not None and not isinstance(self._motion.plan, Braking):
            self.brake(PROTECTIVE_DECELERATION, f"program stopped: {cause}")
        self.program = ""
        self.runtime_state = RuntimeState.STOPPED
        self._watchdog_hz = 0.0

    def play(self) -> bool:
        if self.safety_mode != SafetyMode.NORMAL or self.robot_mode != RobotMode.RUNNING:
            return False
        if self.runtime_state == RuntimeState.PAUSED:
            self.runtime_state = RuntimeState.PLAYING
            return True
        if self.runtime_state == RuntimeState.STOPPED and self.loaded_program:
            self.program = ""  # a loaded .urp runs, but it is no control script: it serves no commands
            self.runtime_state = RuntimeState.PLAYING
            return True
        return self.runtime_state == RuntimeState.PLAYING

    def pause(self) -> bool:
        if self.runtime_state != RuntimeState.PLAYING:
            return False
        self.brake(PROTECTIVE_DECELERATION, "paused")
        self.runtime_state = RuntimeState.PAUSED
        return True

    def lose_kicks_until(self, wall: float) -> None:
        """The RTDE watchdog's kicks arriving before this wall-clock time are lost (an injected fault)."""
        with self.lock:
            self.kicks_lost_until = wall

    def _check_watchdog(self, wall: float) -> None:
        """Expired when no kick came within its period, counted on the time this simulator kept: while its own
        cycles came late (its process starved on a busy machine), a kick may have waited unread in its socket,
        which a real controller, never late, would have read in time."""
        waited_s = wall - self._watchdog_kicked - self._late_since_kick_s
        if self._watchdog_hz > 0 and waited_s > 1.0 / self._watchdog_hz:
            self.stop_program(f"RTDE watchdog: input_int_register_{self._offset} not updated in time")

    def _async_status(self, running: bool, progress: int) -> int:
        counter = ((self._async_word >> 16) & 0xFF) + 1
        operation = (self._async_word >> 24) & 0x7F
        if running:
            operation = (operation + 1) & 0x7F
        return (operation << 24) | ((counter & 0xFF) << 16) | (int(running) << 15) | (progress & 0x7FFF)

    def _script_step(self) -> None:
        o = self._offset
        if self._motion is not None and self._motion.asynchronous and (self._async_word >> 15) & 1:
            motion = self._motion
            share = motion.share(self.now() - motion.started)
            self._async_word = (self._async_word & ~0x7FFF) | int(round(share * 1000))
        self.output_int[o + 2] = self._async_word
        command = self.input_int[o]
        if command == ScriptCommand.STOP_SCRIPT:
            self.stop_program("stopScript")
        elif command == ScriptCommand.NO_CMD:
            self._executing = False
            self.output_int[o] = 1
        elif not self._executing:
            self._executing = True
            try:
                if command not in EMULATED_COMMANDS:
                    raise ScriptError(f"{command_name(command)} is not emulated by this simulator")
                if self._execute(command):
                    self.output_int[o] = 2
            except ScriptError as error:
                self.log(f"runtime error: {error}")
                self.stop_program(str(error))

    def _doubles(self, first: int, count: int) -> Array:
        o = self._offset
        return np.array(self.input_double[o + first : o + first + count])

    def _result(self, values: Array) -> None:
        o = self._offset
        for i, value in enumerate(values):
            self.output_double[o + i] = float(value)

    def _execute(self, command: int) -> bool:
        """Run one command; True when it is done now, False when done comes later (a synchronous move)."""
        o = self._offset
        if command in MOVE_COMMANDS:
            asynchronous = self.input_int[o + 1] == 1
            speed, acceleration = self._doubles(6, 2)
            self.start_move(
                MOVE_COMMANDS[command], self._doubles(0, 6), float(speed), float(acceleration), asynchronous
            )
            return asynchronous
        if command in (ScriptCommand.STOPL, ScriptCommand.STOPJ, ScriptCommand.SPEED_STOP):
            self.brake(
                max(float(self._doubles(0, 1)[0]), 1e-3),
                STOP_NAMES[command],
            )
            return True
        if command == ScriptCommand.SET_PAYLOAD:
            self.payload_kg = float(self._doubles(0, 1)[0])
            self.payload_cog = self._doubles(1, 3).tolist()
        elif command == ScriptCommand.SET_TCP:
            self.tcp_offset = self._doubles(0, 6)
        elif command == ScriptCommand.GET_TCP_OFFSET:
            self._result(self.tcp_offset)
        elif command in (
            ScriptCommand.GET_INVERSE_KINEMATICS_ARGS,
            ScriptCommand.GET_INVERSE_KINEMATICS_DEFAULT,
            ScriptCommand.GET_INVERSE_KINEMATICS_HAS_SOLUTION_ARGS,
        ):
            near = self._doubles(6, 6) if command != ScriptCommand.GET_INVERSE_KINEMATICS_DEFAULT else None
            solution = self.solve(self._doubles(0, 6), near)
            if command == ScriptCommand.GET_INVERSE_KINEMATICS_HAS_SOLUTION_ARGS:
                self.output_int[o + 1] = int(solution is not None)
            elif solution is None:
                raise ScriptError("get_inverse_kin: no solution for the pose")
            else:
                self._result(solution)
        elif command == ScriptCommand.GET_FORWARD_KINEMATICS_DEFAULT:
            self._result(transform_pose(self.tcp_transform()))
        elif (
            command == ScriptCommand.GET_FORWARD_KINEMATICS_ARGS
        ):  # ur-rtde leaves the TCP out of the recipe for a zero or absent offset
            given = f"input_double_register_{o + 6}" in self._command_fields
            self._result(
                transform_pose(self.tcp_transform(self._doubles(0, 6), self._doubles(6, 6) if given else None))
            )
        elif command == ScriptCommand.IS_POSE_WITHIN_SAFETY_LIMITS:
            self.output_int[o + 1] = int(self.solve(self._doubles(0, 6)) is not None)
        elif command == ScriptCommand.IS_JOINTS_WITHIN_SAFETY_LIMITS:
            self.output_int[o + 1] = int(bool(np.all(np.abs(self._doubles(0, 6)) <= JOINT_LIMIT_RAD)))
        elif command == ScriptCommand.IS_STEADY:
            self.output_int[o + 1] = int(self.steady())
        elif command == ScriptCommand.PROTECTIVE_STOP:
            self.protective_stop("protectiveStop() from the script")
            return False
        elif command == ScriptCommand.SET_WATCHDOG:
            self._watchdog_hz = float(self._doubles(0, 1)[0])
            self._watchdog_kicked = time.monotonic()
            self._late_since_kick_s = 0.0
            self.log(f"watchdog armed at {self._watchdog_hz:g} Hz")
        return True

    # ------------------------------------------------------------------ RTDE values
    def apply_inputs(self, names: list[str], values: list[object], received: float) -> None:
        """Input fields from any RTDE connection (arrived at wall time `received`): they take effect at once."""
        fields = dict(zip(names, values, strict=True))
        for name, value in fields.items():
            found = register(name)
            if found is None or found[0] != "input":
                continue
            _, kind, index = found
            if kind == "int":
                self.input_int[index] = int(value)  # type: ignore[call-overload]  # an int32 field
                if index == self._offset and received >= self.kicks_lost_until:
                    if (
                        self._watchdog_hz > 0 and self.kicks_lost_until < self._watchdog_kicked
                    ):  # no injected loss between
                        self.timing.kick(received - self._watchdog_kicked, 1.0 / self._watchdog_hz)
                    self._watchdog_kicked = received
                    self._late_since_kick_s = 0.0
                    self._command_fields = frozenset(names)
            elif kind == "double":
                self.input_double[index] = float(value)  # type: ignore[arg-type]  # a double field
            else:
                self.input_bits[index] = bool(value)
        for prefix, shift in (("standard", 0), ("configurable", 8), ("tool", TOOL_SHIFT)):
            mask = int(fields.get(f"{prefix}_digital_output_mask", 0))  # type: ignore[call-overload]  # uint8
            if mask:
                value = int(fields.get(f"{prefix}_digital_output", 0))  # type: ignore[call-overload]  # uint8
                self.digital_outputs = (self.digital_outputs & ~(mask << shift)) | ((value & mask) << shift)

    def set_digital_inputs(self, bits: int, mask: int) -> None:
        """A world (or the digital twin) drives the arm's inputs, e.g. the gripper's finger sensors."""
        self.digital_inputs = (self.digital_inputs & ~mask) | (bits & mask)

    def value(self, name: str) -> object:
        """The current value of one RTDE output variable."""
        getter = _GETTERS.get(name)
        if getter is not None:
            return getter(self)
        found = register(name)
        if found is not None:
            direction, kind, index = found
            tables: dict[tuple[str, str], list[Any]] = {
                ("input", "int"): self.input_int,
                ("input", "double"): self.input_double,
                ("output", "int"): self.output_int,
                ("output", "double"): self.output_double,
                ("input", "bit"): self.input_bits,
                ("output", "bit"): self.output_bits,
            }
            return tables[(direction, kind)][index]
        kind = TYPES[name]
        return {"VECTOR6D": [0.0] * 6, "VECTOR3D": [0.0] * 3, "VECTOR6INT32": [0] * 6, "DOUBLE": 0.0}.get(kind, 0)

    def snapshot(self) -> dict[str, object]:
        """The state a person or a test wants to see, JSON-ready."""
        return {
            "model": self.model.name,
            "speedup": self.speedup,
            "sim_time_s": self.now(),
            "joints": self.q.tolist(),
            "tcp_pose": self._tcp_pose.tolist(),
            "tcp_offset": self.tcp_offset.tolist(),
            "payload_kg": self.payload_kg,
            "safety_mode": self.safety_mode.name,
            "robot_mode": self.robot_mode.name,
            "runtime_state": self.runtime_state.name,
            "program": self.program,
            "moving": self.moving,
            "digital_outputs": self.digital_outputs,
            "digital_inputs": self.digital_inputs,
            "watchdog_hz": self._watchdog_hz,
            "events": self.events.recent(),
        }

    def move_log(self) -> list[dict[str, object]]:
        return [
            asdict(r) for r in self.moves
        ]  # started_wall: CLOCK_MONOTONIC, comparable with other processes' readings


_GETTERS = {
    "timestamp": lambda c: c.now(),
    "target_q": lambda c: c.q.tolist(),
    "actual_q": lambda c: c.q.tolist(),
    "target_qd": lambda c: c.qd.tolist(),
    "actual_qd": lambda c: c.qd.tolist(),
    "actual_TCP_pose": lambda c: c._tcp_pose.tolist(),
    "target_TCP_pose": lambda c: c._tcp_pose.tolist(),
    "tcp_offset": lambda c: c.tcp_offset.tolist(),
    "robot_mode": lambda c: int(c.robot_mode),
    "safety_mode": lambda c: int(c.safety_mode),
    "safety_status": lambda c: int(c.safety_mode),
    "runtime_state": lambda c: int(c.runtime_state),
    "robot_status_bits": Controller.robot_status_bits,
    "safety_status_bits": Controller.safety_status_bits,
    "joint_mode": lambda c: [253 if c.robot_mode == RobotMode.RUNNING else 236] * 6,
    "actual_digital_input_bits": lambda c: c.digital_inputs,
    "actual_digital_output_bits": lambda c: c.digital_outputs,
    "speed_scaling": lambda c: 1.0,
    "target_speed_fraction": lambda c: 1.0,
    "payload": lambda c: c.payload_kg,
    "payload_cog": lambda c: list(c.payload_cog),
    "actual_main_voltage": lambda c: 48.0,
    "actual_robot_voltage": lambda c: 48.0,
    "actual_tool_accelerometer": lambda c: [0.0, 0.0, -9.81],
    "joint_temperatures": lambda c: [30.0] * 6,
    "tool_output_voltage": lambda c: 24,
}
