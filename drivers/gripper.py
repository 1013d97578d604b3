"""The two-finger pin gripper of the cell, on the arm's tool IO.

One tool digital output closes both fingers (a spring opens them when it drops); each finger has a
sensor on one tool digital input that is on while it holds a pin. A grip is good only when both
fingers report a pin: a one-pin grip would swing the wicket off the other pin.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import structlog

from drivers.errors import GripError
from drivers.robot import Robot

log = structlog.get_logger("drivers.gripper")


@dataclass(frozen=True)
class GripperSettings:
    close_output: int = 0  # tool digital output that closes the fingers
    close_timeout_s: float = 1.0  # both fingers must report a pin by then
    open_timeout_s: float = 1.0  # both sensors must be clear by then
    close_budget_s: float = 0.35  # slower than this is logged: the valve or the fingers are wearing
    open_budget_s: float = 0.35
    poll_s: float = 0.01


class PinGripper:
    def __init__(self, robot: Robot, settings: GripperSettings = GripperSettings()) -> None:
        self.robot = robot
        self.settings = settings

    def holding(self) -> tuple[bool, bool]:
        """Whether each finger (1, 2) reports a pin."""
        return self.robot.tool_inputs()

    def close(self) -> float:
        """Close on both pins; the seconds it took. GripError names a finger that found no pin."""
        self.robot.set_tool_output(self.settings.close_output, True)
        held, elapsed = self._wait(all, self.settings.close_timeout_s)
        if not all(held):
            empty = [str(i + 1) for i, pin in enumerate(held) if not pin]
            what = "one-pin grip: finger " + empty[0] + " has no pin" if len(empty) == 1 else "no pin in either finger"
            raise GripError("gripper", f"{what} after {self.settings.close_timeout_s:g} s")
        return self._within_budget("close", elapsed, self.settings.close_budget_s)

    def open(self) -> float:
        """Open and let go of both pins; the seconds it took. GripError names a finger still holding one."""
        self.robot.set_tool_output(self.settings.close_output, False)
        held, elapsed = self._wait(lambda fingers: not any(fingers), self.settings.open_timeout_s)
        if any(held):
            stuck = ", ".join(str(i + 1) for i, pin in enumerate(held) if pin)
            raise GripError(
                "gripper", f"finger {stuck} still reports a pin {self.settings.open_timeout_s:g} s after opening"
            )
        return self._within_budget("open", elapsed, self.settings.open_budget_s)

    def _wait(self, done: Callable[[tuple[bool, bool]], bool], timeout_s: float) -> tuple[tuple[bool, bool], float]:
        """Poll the finger sensors until `done` or the timeout: what they last showed, and when. The
        verdict at the timeout is on a reading taken after it: inputs a stalled stream kept old are
        the stream's fault (DeviceTimeout), not the fingers'."""
        started = time.monotonic()
        while True:
            held = self.holding()
            elapsed = time.monotonic() - started
            if done(held):
                return held, elapsed
            if elapsed > timeout_s:
                return self.robot.tool_inputs(fresh=True), elapsed
            time.sleep(self.settings.poll_s)

    @staticmethod
    def _within_budget(action: str, elapsed: float, budget_s: float) -> float:
        if elapsed > budget_s:
            log.warning("gripper_slow", action=action, seconds=round(elapsed, 3), budget_s=budget_s)
        return elapsed
