"""The classical IK baselines: they solve, keep locked joints and use the paper's angles."""

import numpy as np
import pytest

from mdc_ros.analysis import spatial
from mdc_ros.analysis.baselines import SOLVERS, ccd, damped_least_squares, fabrik
from mdc_ros.core import Chain, SpatialChain, goal_configurations, mdc_error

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


def test_dls_reaches_a_reachable_goal_in_space():
    chain = SpatialChain([100.0] * 4)
    _, starts, goals = spatial.problems(4, 5, np.random.default_rng(1))
    for start, goal in zip(starts, goals, strict=True):
        result = damped_least_squares(chain, start, goal, tol=1e-3, max_iterations=1000)
        assert result.converged and result.distance <= 1e-3 and result.iterations < 1000
        assert np.linalg.norm(chain.effector(result.theta) - goal) <= 1e-3
        assert result.path_length >= np.linalg.norm(result.theta - start) - 1e-9


def test_dls_keeps_a_locked_spatial_module():
    chain = SpatialChain([100.0] * 3)
    start = np.radians([10.0, 5.0, -20.0, 10.0, 30.0, 0.0])
    result = damped_least_squares(chain, start, [60.0, 180.0, 80.0], locked=(1,))
    np.testing.assert_array_equal(result.theta[2:4], start[2:4])
    assert result.converged


@pytest.mark.parametrize('solver', [ccd, fabrik])
def test_planar_solvers_refuse_a_spatial_chain(solver):
    with pytest.raises(ValueError, match='planar'):
        solver(SpatialChain([100.0] * 2), np.zeros(4), [0.0, 100.0, 50.0])
