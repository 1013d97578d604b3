"""The close-up's choice of view: clear of the walls, reached in the working configuration, and soonest."""

from __future__ import annotations

import numpy as np

from cell.config import load_cell
from cell.pick import PickCycle
from simulators.harness.run import TWIN_CONFIG
from simulators.inprocess.robot import ModelRobot
from simulators.ur.controller import Controller
from vision.geometry import invert_transform


def test_a_close_up_is_taken_from_the_view_the_arm_gets_to_soonest() -> None:
    """Of the clear views of a pin (four sides, four quarter turns), the first in a fixed order put the next
    pin's view half a turn of the last wrist away: a second of the cycle. The one the arm reaches soonest
    from where it stands is taken, so two arms standing half a turn of the wrist apart take different views."""
    config = load_cell(TWIN_CONFIG)
    controller = Controller("ur10e", 10.0)
    cycle = PickCycle(config, ModelRobot(controller), None)  # no shot taken, no move made
    target = np.array([400.0, 350.0, 90.0])
    distance = config.file.capture.second_distance_mm
    chosen = []
    for wrist in (0.3, 0.3 + np.pi):
        controller.q = np.array([-1.69, -0.68, 1.91, -2.44, -1.31, wrist])
        view = cycle._close_up(target, distance)
        tool = view @ invert_transform(config.T_tool_camera) @ cycle.motion.T_flange_tcp
        joints = cycle.motion.reach(tool)
        assert joints is not None and cycle.motion.off_walls(tool)
        chosen.append((view, cycle.motion.joint_move_s(joints)))
    (first, first_s), (second, second_s) = chosen
    assert not np.allclose(first, second)
    controller.q = np.array([-1.69, -0.68, 1.91, -2.44, -1.31, 0.3 + np.pi])
    other = cycle.motion.reach(first @ invert_transform(config.T_tool_camera) @ cycle.motion.T_flange_tcp)
    assert other is not None and second_s < cycle.motion.joint_move_s(other)
