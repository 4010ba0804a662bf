"""The batched loop must be the plain loop, run by run, planar and spatial."""

import numpy as np
import pytest

from mdc_ros.analysis import spatial
from mdc_ros.core import Chain, SpatialChain, simulate
from mdc_ros.core import spatial as sp
from mdc_ros.core.batch import simulate_batch

CHAIN = Chain([100.0, 100.0, 100.0])
GOAL = np.array([0.0, 100.0])


def test_batch_matches_simulate_run_by_run():
    starts = np.radians([[-1.0, 0.0, 0.0], [40.0, -70.0, 120.0], [170.0, 10.0, -30.0]])
    batch = simulate_batch(CHAIN, starts, GOAL)
    for k, start in enumerate(starts):
        single = simulate(CHAIN, start, GOAL, record_eigs=False)
        assert batch.reason[k] == single.reason
        assert batch.steps[k] == single.steps
        np.testing.assert_allclose(batch.theta[k], single.final, atol=1e-12)
    assert batch.steps[0] == 807


def test_per_run_goals_and_locked_mask():
    starts = np.radians([[10.0, 20.0, 30.0], [-50.0, 60.0, 10.0]])
    goals = np.array([[50.0, 150.0], [-80.0, 120.0]])
    mask = np.array([[False, True, False], [True, False, False]])
    batch = simulate_batch(CHAIN, starts, goals, locked=mask)
    assert np.all(batch.converged)
    np.testing.assert_array_equal(batch.theta[mask], starts[mask])
    np.testing.assert_allclose(CHAIN.effector(batch.theta), goals, atol=1e-3)
    for k in range(2):
        single = simulate(CHAIN, starts[k], goals[k], locked=np.flatnonzero(mask[k]),
                          record_eigs=False)
        assert batch.steps[k] == single.steps


def test_recorded_path_is_frozen_after_the_stop():
    starts = np.radians([[-1.0, 0.0, 0.0], [40.0, -70.0, 120.0]])
    batch = simulate_batch(CHAIN, starts, GOAL, record_every=100)
    assert batch.path.shape == (batch.path_steps.size, 2, 3)
    first = int(np.argmin(batch.steps))
    after = batch.path_steps > batch.steps[first]
    np.testing.assert_array_equal(batch.path[after, first], batch.theta[first][None].repeat(
        after.sum(), axis=0))


def test_horizon_and_bad_input():
    batch = simulate_batch(CHAIN, [[0.3, 0.2, 0.1], [0.0, 0.0, 0.0]], [0.0, 250.0], max_steps=3)
    # The straight arm with the goal straight ahead is a true (line) equilibrium: it settles.
    assert batch.reason.tolist() == ['horizon', 'settled'] and batch.steps.tolist() == [3, 0]
    with pytest.raises(ValueError, match='shape'):
        simulate_batch(CHAIN, np.zeros(3), GOAL)
    with pytest.raises(ValueError, match='locked mask'):
        simulate_batch(CHAIN, np.zeros((2, 3)), GOAL, locked=np.zeros((3, 3), bool))
    with pytest.raises(ValueError, match='max_steps'):
        simulate_batch(CHAIN, np.zeros((2, 3)), GOAL, max_steps=-1)


def test_spatial_batch_matches_spatial_simulate():
    chain = SpatialChain([100.0] * 3)
    _, starts, goals = spatial.problems(3, 3, np.random.default_rng(0))
    near = np.array([0.3, 0.2, -0.5, 0.4, 0.7, -0.3])  # a run that converges in ~150 steps
    starts[2], goals[2] = near + 1e-4, chain.effector(near)
    batch = simulate_batch(chain, starts, goals, 1.0, 0.01, tol=1e-3, max_steps=300,
                           settle_speed=1e-9)
    assert batch.reason.tolist() == ['horizon', 'horizon', 'converged']
    for k in range(3):
        one = sp.simulate(chain, starts[k], goals[k], 1.0, 0.01, tol=1e-3, max_steps=300,
                          record_eigs=False)
        assert (one.reason, one.steps) == (batch.reason[k], batch.steps[k])
        np.testing.assert_array_equal(one.final, batch.theta[k])
        path = np.sum(np.linalg.norm(np.diff(one.theta, axis=0), axis=-1))
        assert batch.path_length[k] == pytest.approx(path, rel=1e-12)


def test_spatial_batch_locks_modules_and_refuses_planar_options():
    chain = SpatialChain([100.0] * 3)
    starts = np.radians([[10.0, 5.0, -20.0, 10.0, 30.0, 0.0]] * 2)
    goal = np.array([60.0, 180.0, 80.0])
    batch = simulate_batch(chain, starts, goal, locked=[1], max_steps=3000)
    np.testing.assert_array_equal(batch.theta[:, 2:4], starts[:, 2:4])
    one = sp.simulate(chain, starts[0], goal, locked=[1], max_steps=3000, record_eigs=False)
    assert (batch.reason[0], batch.steps[0]) == (one.reason, one.steps)
    for options in ({'delay': 2}, {'view_noise': 0.1}):
        with pytest.raises(ValueError, match='SpatialChain runs without delay'):
            simulate_batch(chain, starts, goal, **options)
    with pytest.raises(ValueError, match=r'shape \(2, 6\)'):
        simulate_batch(chain, starts, goal, locked=np.zeros((2, 3), bool))
    with pytest.raises(ValueError, match='goal'):
        simulate_batch(chain, starts, [0.0, 100.0])


def test_path_length_is_the_sum_of_the_steps():
    starts = np.radians([[-1.0, 0.0, 0.0], [40.0, -70.0, 120.0]])
    batch = simulate_batch(CHAIN, starts, GOAL)
    for k, start in enumerate(starts):
        single = simulate(CHAIN, start, GOAL, record_eigs=False)
        path = np.sum(np.linalg.norm(np.diff(single.theta, axis=0), axis=-1))
        assert batch.path_length[k] == pytest.approx(path, rel=1e-12)


@pytest.mark.parametrize('locked', [(), (1,), (0, 3)])
def test_modes_batch_is_modes_configuration_by_configuration(locked):
    # what the monitor analyses in lockstep as one batch: every entry the single call's modes,
    # bit for bit, and None where A does not exist (the goal on a joint)
    from mdc_ros.core import modes, modes_batch

    rng = np.random.default_rng(7)
    chain = Chain([100.0, 80.0, 120.0, 60.0, 90.0])
    goal = np.array([40.0, 210.0])
    thetas = rng.uniform(-1.5, 1.5, (40, chain.n))
    thetas[-1] = 0.0  # joint 3 sits at (0, 180) (not braked in any case): the last check
    batch = modes_batch(chain, thetas, goal, 2.0, dt=0.01,
                        locked=locked, tol=1e-3)
    assert len(batch) == len(thetas)
    for theta, found in zip(thetas[:-1], batch[:-1], strict=True):
        single = modes(chain, theta, goal, 2.0, dt=0.01, locked=locked, tol=1e-3)
        for field in ('eigenvalues', 'eigenvectors', 'effector_motion', 'moves_effector',
                      'stability', 'oscillatory', 'multipliers', 'live'):
            np.testing.assert_array_equal(getattr(found, field), getattr(single, field), field)
    on_joint = modes_batch(chain, thetas[-1:], [0.0, 180.0], locked=locked)
    assert on_joint == [None]
    with pytest.raises(ValueError, match='A does not exist'):
        modes(chain, thetas[-1], [0.0, 180.0], locked=locked)
    with pytest.raises(ValueError, match=r'shape \(K, 5\)'):
        modes_batch(chain, thetas[0], goal)
