"""The classical IK baselines: they solve, keep locked joints and use the paper's angles."""

import numpy as np
import pytest

from mdc_ros.analysis.baselines import SOLVERS, ccd, fabrik
from mdc_ros.core import Chain, goal_configurations, mdc_error

CHAIN = Chain([100.0, 100.0, 100.0])


@pytest.mark.parametrize('name', list(SOLVERS))
def test_every_solver_reaches_reachable_goals(name):
    rng = np.random.default_rng(3)
    for _ in range(5):
        goal = rng.uniform(-150.0, 150.0, 2)
        start = rng.uniform(-np.pi, np.pi, 3)
        result = SOLVERS[name](CHAIN, start, goal, tol=1e-3, max_iterations=2000)
        assert result.converged, (name, goal, start, result.distance)
        # The returned angles are the paper's: the chain's own kinematics puts them on the goal.
        assert np.linalg.norm(CHAIN.effector(result.theta) - goal) <= 1e-3
        assert 0 < result.iterations <= 2000


@pytest.mark.parametrize('name', list(SOLVERS))
def test_locked_joint_keeps_its_angle(name):
    start = np.radians([20.0, -40.0, 30.0, 10.0])
    chain = Chain([100.0] * 4)
    goal = np.array([120.0, 180.0])
    result = SOLVERS[name](chain, start, goal, locked=(1,), max_iterations=2000)
    assert result.theta[1] == pytest.approx(start[1], abs=1e-12)
    assert result.converged


def test_two_link_answers_are_the_closed_form_solutions():
    chain = Chain([100.0, 100.0])
    goal = np.array([0.0, 100.0])
    exact = goal_configurations(chain, goal)
    for name, solver in SOLVERS.items():
        result = solver(chain, np.radians([-30.0, 60.0]), goal, tol=1e-6)
        gap = np.min(np.linalg.norm(np.angle(np.exp(1j * (exact - result.theta))), axis=1))
        assert gap < 1e-4, name


def test_ccd_turns_the_last_joint_by_its_mdc_error():
    start = np.radians([10.0, 20.0, 30.0])
    goal = np.array([80.0, 150.0])
    one_sweep_of_last = ccd(CHAIN, start, goal, max_iterations=1, locked=(0, 1))
    assert one_sweep_of_last.theta[2] == pytest.approx(
        start[2] + mdc_error(CHAIN, start, goal)[2])


def test_unreachable_goal_stops_unconverged():
    result = fabrik(CHAIN, np.zeros(3), [0.0, 400.0], max_iterations=50)
    assert not result.converged and result.distance == pytest.approx(100.0, abs=1e-6)
    locked = SOLVERS['DLS'](Chain([100.0, 100.0]), [0.3, 0.2], [0.0, 150.0], locked=(0,))
    assert not locked.converged
