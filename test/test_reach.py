"""Reachability with braked joints (core.reach): hand cases, sampling, and the law's behaviour."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import least_squares

from mdc_ros.core import Chain, simulate
from mdc_ros.core.reach import at_base, joints_at, reachable_with_locked, workspace

ARM = Chain([100.0, 100.0, 100.0, 100.0])


def test_hand_cases_of_the_annulus():
    theta = np.zeros(4)
    free = workspace(ARM, theta)
    assert free.centre.tolist() == [0.0, 0.0] and (free.inner, free.outer) == (0.0, 400.0)
    # joint 2 braked straight: links 1 and 2 are one 200 mm segment, then 100 + 100
    w = workspace(ARM, theta, locked=[1])
    assert w.live == (0, 2, 3) and (w.inner, w.outer) == (0.0, 400.0)
    # joints 2 and 3 braked straight: a 300 mm segment and a 100 mm one: radii 200 .. 400
    w = workspace(ARM, theta, locked=[1, 2])
    assert (w.inner, w.outer) == (200.0, 400.0)
    assert not reachable_with_locked(ARM, theta, [0.0, 150.0], locked=[1, 2])
    assert reachable_with_locked(ARM, theta, [0.0, 150.0], locked=[1, 2], tol=50.0)
    # the base braked: the annulus is centred on joint 2, wherever joint 1 holds it
    w = workspace(ARM, np.radians([90.0, 0.0, 0.0, 0.0]), locked=[0])
    np.testing.assert_allclose(w.centre, [100.0, 0.0], atol=1e-12)
    assert (w.inner, w.outer) == pytest.approx((0.0, 300.0))
    # a folded braked joint shortens its segment: joint 2 at 180 deg puts p_2 back on the base
    w = workspace(ARM, np.radians([0.0, 180.0, 0.0, 0.0]), locked=[1])
    assert w.outer == pytest.approx(200.0, abs=1e-9)
    # every joint braked: only the effector itself
    w = workspace(ARM, theta, locked=range(4))
    assert w.live == () and w.outer == 0.0
    assert reachable_with_locked(ARM, theta, [0.0, 400.0], locked=range(4))
    assert not reachable_with_locked(ARM, theta, [0.0, 399.0], locked=range(4))
    assert 'annulus around (0, 0), radii [0, 400]' in free.describe()


def test_degenerate_goals_are_named():
    assert at_base(ARM, [0.0, 0.0]) and not at_base(ARM, [0.0, 1e-3])
    assert joints_at(ARM, np.zeros(4), [0.0, 0.0]) == [1]
    assert joints_at(ARM, np.zeros(4), [0.0, 200.0]) == [3]
    assert joints_at(ARM, np.zeros(4), [0.0, 400.0]) == []  # the effector is no joint
    with pytest.raises(ValueError, match='goal must be finite'):
        reachable_with_locked(ARM, np.zeros(4), [np.nan, 1.0])
    with pytest.raises(ValueError, match='locked joints must be indices in 0..3'):
        workspace(ARM, np.zeros(4), locked=[4])
    with pytest.raises(ValueError, match=r'theta must have shape \(4,\)'):
        workspace(ARM, np.zeros(3))


case = st.tuples(
    st.lists(st.floats(-np.pi, np.pi), min_size=4, max_size=4),
    st.sets(st.integers(0, 3), max_size=3),
    st.integers(0, 2**31 - 1),
)


@settings(max_examples=60, deadline=None)
@given(case)
def test_every_setting_of_the_live_joints_lands_in_the_annulus(data):
    theta, locked, seed = data
    theta = np.array(theta)
    w = workspace(ARM, theta, locked)
    rng = np.random.default_rng(seed)
    samples = np.tile(theta, (500, 1))
    live = list(w.live)
    samples[:, live] = rng.uniform(-np.pi, np.pi, (500, len(live)))
    distance = np.linalg.norm(ARM.effector(samples) - w.centre, axis=-1)
    assert np.all(distance >= w.inner - 1e-9) and np.all(distance <= w.outer + 1e-9)


@settings(max_examples=40, deadline=None)
@given(case, st.floats(0.0, 1.0), st.floats(-np.pi, np.pi))
def test_every_point_of_the_annulus_is_reached_by_some_setting(data, fraction, direction):
    theta, locked, seed = data
    theta = np.array(theta)
    w = workspace(ARM, theta, locked)
    if not w.live:
        return
    radius = w.inner + fraction * (w.outer - w.inner)
    goal = w.centre + radius * np.array([np.sin(direction), np.cos(direction)])
    live = list(w.live)

    def residual(angles):
        full = theta.copy()
        full[live] = angles
        return ARM.effector(full) - goal

    rng = np.random.default_rng(seed)
    best = min(
        np.linalg.norm(least_squares(residual, rng.uniform(-np.pi, np.pi, len(live))).fun)
        for _ in range(8)
    )
    assert best <= 1e-6
    assert reachable_with_locked(ARM, theta, goal, locked, tol=1e-9)


@pytest.mark.parametrize('seed', range(4))
def test_where_the_law_converges_with_a_braked_joint_the_goal_was_reachable(seed):
    rng = np.random.default_rng(seed)
    goal = np.array([0.0, 100.0])
    theta = simulate(ARM, np.radians([-1.0, 0.0, 0.0, 0.0]), goal, tol=-1.0,
                     max_steps=int(rng.integers(0, 600)), record_eigs=False).final
    for k in range(4):
        run = simulate(ARM, theta, goal, locked=[k], max_steps=4000, record_eigs=False)
        if run.converged:
            assert reachable_with_locked(ARM, theta, goal, [k], tol=1e-3)
        if not reachable_with_locked(ARM, theta, goal, [k], tol=1e-3):
            assert not run.converged
