"""The cell's `Robot` over the UR controller model in this process: the same motion profiles, path
checks, kinematics, safety modes and IO that the UR simulator serves over RTDE, called directly. What
only the wire and ur-rtde do (the link process, the stream's stalls, the RTDE watchdog) is the socket
tier's to test (tests/test_ur_driver.py).
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from drivers.errors import CommandRefused, DeviceTimeout, EmergencyStop, MotionInterrupted
from drivers.robot import SafetyState, SteadyPose, raise_for_safety
from drivers.ur_interface import TOOL_SHIFT, RuntimeState, SafetyMode
from simulators.ur.controller import UNLOCK_DELAY_S, Controller, ScriptError
from vision.geometry import Array, scaled, transform_pose

POLL_S = 0.002  # the controller's cycle
CONTROL_SCRIPT = "def rtde_control():\n  # int register offset\n  0\nend\n"
STOP_DECELERATION = 2.0  # rad/s^2 or m/s^2, as the UR driver's stopJ and stopL


class ModelRobot:
    def __init__(self, controller: Controller, move_timeout_s: float = 120.0) -> None:
        self.controller = controller
        self.move_timeout_s = move_timeout_s
        self.device = f"UR model {controller.model.name}"
        self._connected = False
        self._stop_requested = False

    # ------------------------------------------------------------------ connection
    def connect(self) -> None:
        with self.controller.lock:
            if self.controller.runtime_state != RuntimeState.PLAYING:
                self._start_program()
        self._connected = True

    def close(self) -> None:
        self._connected = False

    @property
    def connected(self) -> bool:
        return self._connected

    def _start_program(self) -> None:
        if not self.controller.load_script(CONTROL_SCRIPT):
            raise CommandRefused(self.device, f"the control program did not start ({self.safety()})")

    # ------------------------------------------------------------------ state
    def safety(self) -> SafetyState:
        c = self.controller
        with c.lock:
            return SafetyState(c.safety_mode, c.robot_mode, c.runtime_state == RuntimeState.PLAYING)

    def tcp_pose(self) -> Array:
        with self.controller.lock:
            return scaled(self.controller.tcp_transform(), 1000.0)

    def joints(self) -> Array:
        with self.controller.lock:
            return self.controller.q.copy()

    def inverse_kinematics(self, T_base_tool: Array, near: Sequence[float] | None = None) -> Array | None:
        with self.controller.lock:
            pose = transform_pose(T_base_tool, 0.001)
            return self.controller.solve(pose, None if near is None else np.asarray(near, dtype=float))

    def forward_kinematics(self, joints: Sequence[float]) -> Array:
        with self.controller.lock:
            return scaled(self.controller.tcp_transform(np.asarray(joints, dtype=float)), 1000.0)

    def wait_steady(self, timeout_s: float) -> SteadyPose:
        deadline = time.monotonic() + timeout_s
        while True:
            c = self.controller
            with c.lock:
                if c.steady():
                    return SteadyPose(scaled(c.tcp_transform(), 1000.0), c.q.copy(), c.now())
            raise_for_safety(self.device, self.safety(), "wait for rest")
            if time.monotonic() > deadline:
                raise DeviceTimeout(self.device, f"the arm did not come to rest in {timeout_s:g} s")
            time.sleep(POLL_S)

    # ------------------------------------------------------------------ motion
    def move_joints(self, joints: Sequence[float] | Array, speed_rad_s: float, acceleration_rad_s2: float) -> None:
        self._move("moveJ", np.asarray(joints, dtype=float), speed_rad_s, acceleration_rad_s2)

    def move_linear(self, T_base_tool: Array, speed_mm_s: float, acceleration_mm_s2: float) -> None:
        pose = transform_pose(T_base_tool, 0.001)
        self._move("moveL", pose, speed_mm_s / 1000.0, acceleration_mm_s2 / 1000.0)

    def _move(self, command: str, target: Array, speed: float, acceleration: float) -> None:
        c = self.controller
        self._stop_requested = False
        with c.lock:
            state = SafetyState(c.safety_mode, c.robot_mode, c.runtime_state == RuntimeState.PLAYING)
            raise_for_safety(self.device, state, command)
            if not state.program_running:
                self._start_program()
            try:
                c.start_move(command, target, speed, acceleration, asynchronous=True)
            except ScriptError as error:
                raise CommandRefused(self.device, f"{command}: {error}") from error
            record = c.moves[-1]
        deadline = time.monotonic() + self.move_timeout_s
        while True:
            time.sleep(POLL_S)
            state = self.safety()
            raise_for_safety(self.device, state, command)
            if not state.program_running:
                raise MotionInterrupted(self.device, f"{command}: the control program stopped during the move")
            with c.lock:
                if record.sim_s is not None:
                    break
            if time.monotonic() > deadline:
                self.stop()
                raise DeviceTimeout(self.device, f"{command}: not done after {self.move_timeout_s:g} s")
        if self._stop_requested or record.result != "reached":
            raise MotionInterrupted(self.device, f"{command}: {record.result}")

    def stop(self) -> None:
        self._stop_requested = True
        with self.controller.lock:
            self.controller.brake(STOP_DECELERATION, "stopped")

    def set_payload(self, mass_kg: float, cog_mm: Sequence[float] | Array) -> None:
        with self.controller.lock:
            self.controller.payload_kg = float(mass_kg)
            self.controller.payload_cog = [float(v) / 1000.0 for v in cog_mm]

    # ------------------------------------------------------------------ IO
    def _set_output(self, bit: int, value: bool) -> None:
        c = self.controller
        with c.lock:
            c.digital_outputs = (c.digital_outputs & ~(1 << bit)) | (int(value) << bit)

    def set_digital_output(self, index: int, value: bool) -> None:
        self._set_output(index, value)

    def digital_output(self, index: int) -> bool:
        return bool(self.controller.digital_outputs >> index & 1)

    def set_tool_output(self, index: int, value: bool) -> None:
        self._set_output(TOOL_SHIFT + index, value)

    def tool_inputs(self, fresh: bool = False) -> tuple[bool, bool]:
        bits = self.controller.digital_inputs
        return bool(bits >> TOOL_SHIFT & 1), bool(bits >> (TOOL_SHIFT + 1) & 1)

    # ------------------------------------------------------------------ recovery
    def recover(self) -> None:
        """The UR driver's ladder, on the model: unlock a protective stop once the controller allows it,
        restart the safety system after a fault, power on and release the brakes, start the program."""
        c = self.controller
        state = self.safety()
        if state.emergency_stop:
            raise EmergencyStop(self.device, "the emergency stop must be released by a person first")
        if state.protective_stop:
            deadline = time.monotonic() + UNLOCK_DELAY_S / c.speedup + 10.0
            while self.safety().protective_stop:
                with c.lock:
                    c.unlock_protective_stop()
                if time.monotonic() > deadline:
                    raise CommandRefused(self.device, "the protective stop was not unlocked")
                time.sleep(0.05)
        with c.lock:
            if c.safety_mode in (SafetyMode.VIOLATION, SafetyMode.FAULT):
                c.restart_safety()
            c.power_on()
            c.brake_release()
            if c.runtime_state != RuntimeState.PLAYING:
                self._start_program()
        raise_for_safety(self.device, self.safety(), "recover")
        self._connected = True
