"""Reachability with braked joints (core.reach): hand cases, sampling, and the law's behaviour."""

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import least_squares

from mdc_ros.core import Chain, SpatialChain, simulate
from mdc_ros.core.reach import (
    at_base,
    goal_refusal,
    joints_at,
    reachable_with_locked,
    workspace,
)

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


# the one rule for goals no module can close (goal_refusal) ----------------------------------
THREE = Chain([100.0, 100.0, 100.0])


@pytest.mark.parametrize(('goal', 'reason'), [
    ((np.nan, 100.0), r'^non-finite goal \(nan, 100\)$'),
    ((np.inf, -np.inf), r'^non-finite goal \(inf, -inf\)$'),
    ((0.0, 100.0, 5.0), r'^goal \(0, 100, 5\) must have 2 coordinates, got shape \(3,\)$'),
    ((0.0, 0.0), r'^goal \(0, 0\) is at the base: module 1 has no view of it$'),
    ((1e-8, -1e-8), r'^goal \(1e-08, -1e-08\) is at the base: module 1 has no view of it$'),
    ((500.0, 0.0), r'^goal \(500, 0\) is beyond the reach of the live joints: 500 from \(0, 0\), '
                   r'outside the workspace: annulus around \(0, 0\), radii \[0, 300\]$'),
])
def test_a_goal_no_module_can_close_is_refused_with_the_reason(goal, reason):
    for theta in (None, np.radians([30.0, -20.0, 10.0])):  # these hold at any angles
        assert re.match(reason, goal_refusal(THREE, goal, theta)), goal


def test_a_reachable_goal_passes_up_to_the_tolerance():
    for goal in ((0.0, 100.0), (100.0, 150.0), (0.0, 300.0), (-299.0, 1.0), (0.0, 1e-3)):
        assert goal_refusal(THREE, goal) is None, goal
    assert goal_refusal(THREE, (0.0, 300.5)) is not None
    assert goal_refusal(THREE, (0.0, 300.5), tol=0.5) is None
    # links 300, 100: the hole of radius 200 is beyond reach, its rim is not
    assert goal_refusal(Chain([300.0, 100.0]), (0.0, 200.0)) is None
    assert re.match(r'goal \(0, 150\) is beyond the reach of the live joints: 150 from \(0, 0\)'
                    r', outside the workspace: annulus around \(0, 0\), radii \[200, 400\]$',
                    goal_refusal(Chain([300.0, 100.0]), (0.0, 150.0)))


def test_with_braked_joints_the_reach_is_that_of_the_live_ones():
    theta = np.zeros(3)  # the arm straight along +y
    # joint 2 braked straight: links 1-2 are one 200 segment, then 100: radii [100, 300]
    assert goal_refusal(THREE, (0.0, 250.0), theta, locked=[1]) is None
    assert goal_refusal(THREE, (0.0, 50.0)) is None  # the whole arm reaches it ...
    assert goal_refusal(THREE, (0.0, 50.0), theta, locked=[1]) == (  # ... not what is left
        'goal (0, 50) is beyond the reach of the live joints (joint_1, joint_3): 50 from (0, 0),'
        ' outside the workspace: annulus around (0, 0), radii [100, 300]')
    # every joint braked: only where the effector is
    assert goal_refusal(THREE, (0.0, 300.0), theta, locked=[0, 1, 2]) is None
    assert goal_refusal(THREE, (0.0, 250.0), theta, locked=range(3)) == (
        'goal (0, 250) is beyond the reach of the live joints: every joint is braked, the '
        'effector stays at (0, 300)')
    with pytest.raises(ValueError, match=r'locked modules \[1\] need theta'):
        goal_refusal(THREE, (0.0, 250.0), locked=[1])


def test_a_goal_on_a_joint_that_cannot_move_is_refused_one_a_live_joint_moves_is_not():
    theta = np.radians([90.0, 0.0, 0.0])  # joint 2 at (100, 0), joint 3 at (200, 0)
    assert goal_refusal(THREE, (100.0, 0.0), theta, locked=[0]) == (
        'goal (100, 0) is on the centre of joint_2, which cannot move (joint_1 braked): '
        'module 2 has no view of it')
    assert goal_refusal(THREE, (200.0, 0.0), theta, locked=[0, 1]) == (
        'goal (200, 0) is on the centre of joint_3, which cannot move (joint_1, joint_2 '
        'braked): module 3 has no view of it')
    # joint 2 braked but joint 1 live: joint 2's centre moves away as module 1 turns
    assert goal_refusal(THREE, (100.0, 0.0), theta, locked=[1]) is None
    assert goal_refusal(THREE, (100.0, 0.0), theta) is None  # nothing braked: module 1 sees it


def test_the_spatial_arm_refuses_the_base_and_beyond_its_shell():
    chain = SpatialChain([100.0, 100.0])
    assert goal_refusal(chain, (0.0, 0.0, 0.0)) == (
        'goal (0, 0, 0) is at the base: module 1 has no view of it')
    assert goal_refusal(chain, (0.0, 120.0, 160.0)) is None  # on the shell, radius 200
    assert goal_refusal(chain, (0.0, 150.0, 160.0)).startswith(
        'goal (0, 150, 160) is beyond the reach of the live joints: 219.3 from (0, 0, 0)')
    assert goal_refusal(chain, (0.0, 100.0, 50.0)) is None
    assert goal_refusal(chain, (0.0, 100.0)).endswith('must have 3 coordinates, got shape (2,)')


def test_doctests():
    import doctest

    from mdc_ros.core import reach

    assert doctest.testmod(reach).failed == 0
