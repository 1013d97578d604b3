"""UR e-Series kinematics: closed-form poses from the DH table, and the inverse against the forward."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.ur_kinematics import MODELS, branch_of, forward, inverse, nearest, solve_branch


@pytest.mark.parametrize("name", sorted(MODELS))
def test_zero_and_upright_poses_follow_from_the_dh_table(name: str) -> None:
    m = MODELS[name]
    d1, d4, d5, d6 = m.d[0], m.d[3], m.d[4], m.d[5]
    a2, a3 = m.a[1], m.a[2]
    # All joints at zero: the arm stretched out along -x.
    assert np.allclose(forward(m, np.zeros(6))[:3, 3], [a2 + a3, -(d4 + d6), d1 - d5], atol=1e-12)
    # Shoulder and wrist 1 at -90 deg: the arm upright, the flange facing -y.
    upright = forward(m, np.array([0.0, -math.pi / 2, 0.0, -math.pi / 2, 0.0, 0.0]))
    assert np.allclose(upright[:3, 3], [0.0, -(d4 + d6), d1 - a2 - a3 + d5], atol=1e-12)
    assert np.allclose(upright[:3, 2], [0.0, -1.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_inverse_recovers_the_joints_and_every_solution_reaches_the_pose(name: str) -> None:
    m = MODELS[name]
    rng = np.random.default_rng(7)
    eight = 0
    for _ in range(150):
        q = rng.uniform(-math.pi, math.pi, 6)
        pose = forward(m, q)
        solutions = inverse(m, pose)
        assert solutions, "a pose the arm was put in is reachable"
        for s in solutions:
            assert np.allclose(forward(m, s), pose, atol=1e-6)
        assert len({tuple(np.round(s, 6)) for s in solutions}) == len(solutions)
        chosen = nearest(solutions, q)
        assert chosen is not None and np.allclose(chosen, q, atol=1e-6)
        eight += len(solutions) == 8
    assert eight > 100  # most poses have all eight: shoulder x elbow x wrist


def test_nearest_solution_stays_within_the_joint_limits_and_turns_the_short_way() -> None:
    m = MODELS["ur10e"]
    q = np.array([6.0, -1.2, 1.0, -1.4, 1.6, -6.1])  # beyond +-pi, within +-2 pi
    chosen = nearest(inverse(m, forward(m, q)), q)
    assert chosen is not None and np.allclose(chosen, q, atol=1e-6)


def test_poses_out_of_reach_have_no_solution() -> None:
    m = MODELS["ur10e"]
    far = np.eye(4)
    far[:3, 3] = [1.6, 0.2, 0.3]  # beyond 1.3 m of reach
    assert inverse(m, far) == []
    inside = np.eye(4)
    inside[:3, 3] = [0.02, 0.01, 0.4]  # the wrist inside the shoulder offset's cylinder
    inside[:3, :3] = np.diag([1.0, -1.0, -1.0])
    assert inverse(m, inside) == []


def test_each_solution_belongs_to_one_branch_that_solves_it_alone() -> None:
    m = MODELS["ur10e"]
    rng = np.random.default_rng(11)
    for _ in range(50):
        pose = forward(m, rng.uniform(-math.pi, math.pi, 6))
        solutions = inverse(m, pose)
        branches = [branch_of(m, s) for s in solutions]
        assert len(set(branches)) == len(solutions)  # eight solutions, eight branches
        for branch, s in zip(branches, solutions, strict=True):
            assert np.allclose(solve_branch(m, pose, branch), s, atol=1e-9)
