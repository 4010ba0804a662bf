"""The neighbour relay (core.relay): each module's view from its neighbours' two-float messages
equals the core's law, mdc_error, to rounding, for any chain."""

import doctest
import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from mdc_ros.core import Chain, mdc_error, relay
from mdc_ros.core.law import DEGENERATE_DISTANCE, _views
from mdc_ros.core.laws import BOOST_CAP_SIGMA, Law, alignment, boost_term
from mdc_ros.core.relay import (
    alignment_relay,
    boost_view_term,
    effector_upstream,
    goal_downstream,
    relay_errors,
    view_error,
)


@pytest.mark.parametrize('n', [1, 2, 3, 6, 12, 24, 48, 64])
def test_the_relay_is_the_core_law_for_random_chains(n):
    rng = np.random.default_rng(1000 + n)
    for _ in range(50):
        chain = Chain(rng.uniform(10.0, 200.0, n))
        theta = rng.uniform(-4.0, 4.0, n)
        goal = rng.uniform(-1.0, 1.0, 2) * chain.reach
        np.testing.assert_allclose(relay_errors(chain, theta, goal), mdc_error(chain, theta, goal),
                                   rtol=0.0, atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(0.1, 100.0), min_size=2, max_size=64).flatmap(lambda lengths: st.tuples(
    st.just(lengths),
    st.lists(st.floats(-math.pi, math.pi), min_size=len(lengths), max_size=len(lengths)),
    st.tuples(st.floats(-300.0, 300.0), st.floats(-300.0, 300.0)))))
# the goal 6.3e-8 from joint 2: the two ways round off the vector to the goal differently by
# 1e-16, which turns its bearing by 3.5e-9 rad (found by hypothesis in a make test)
@example(([1.0625, 1.0], [5.960464477539063e-08, 0.0], (0.0, 1.0625)))
def test_the_relay_equals_mdc_error_for_any_chain(case):
    lengths, theta, goal = case
    chain = Chain(lengths)
    expected = mdc_error(chain, theta, goal)
    got = np.array(relay_errors(chain, theta, goal))
    # compare as angles: a view error at +-pi may round to either end
    difference = np.abs(np.angle(np.exp(1j * (got - expected))))
    # the relay composes each view through the frames of the joints before it, mdc_error in
    # base coordinates: both round each vector to about n * eps * reach, so a bearing agrees to
    # that over the view's length, which is ill-conditioned when goal or effector nearly sits
    # on the joint (views under DEGENERATE_DISTANCE * reach are no view: 0 in both)
    points = chain.points(theta)
    nearest = np.minimum(np.linalg.norm(np.asarray(goal) - points[:-1], axis=-1),
                         np.linalg.norm(points[-1] - points[:-1], axis=-1))
    rounding = 64 * chain.n * np.finfo(float).eps * chain.reach / np.maximum(nearest, 1e-300)
    assert np.all(difference <= 1e-10 + rounding), (difference, rounding)


def test_each_message_is_two_floats_whatever_the_chain():
    down = goal_downstream((0.0, 100.0), 0.3, 100.0)
    up = effector_upstream((0.0, 0.0), 0.3, 100.0)
    assert len(down) == 2 and len(up) == 2 and all(isinstance(v, float) for v in down + up)
    # the last module: the effector is the end of its own link, at bearing theta
    assert up == pytest.approx((100.0 * math.sin(0.3), 100.0 * math.cos(0.3)))
    # the first module's goal, moved to joint 2 and turned into link 1's frame
    assert down == pytest.approx((-100.0 * math.sin(0.3), 100.0 * math.cos(0.3) - 100.0))


def test_no_view_is_zero_and_the_error_is_wrapped():
    assert view_error((0.0, 0.0), (1.0, 0.0), 1e-9) == 0.0  # goal on the joint
    assert view_error((1.0, 0.0), (0.0, 1e-12), 1e-9) == 0.0  # effector on the joint
    assert view_error((0.0, -1.0), (0.0, 1.0), 1e-9) == pytest.approx(math.pi)  # behind: +pi
    chain = Chain([1.0, 1.0])
    folded = [0.0, math.pi]  # the effector back on joint 1
    assert relay_errors(chain, folded, (0.5, 0.5))[0] == mdc_error(chain, folded, [0.5, 0.5])[0]


def test_bad_angles_are_refused_by_name():
    with pytest.raises(ValueError, match='theta'):
        relay_errors(Chain([1.0, 1.0]), [0.0, math.nan], (1.0, 1.0))
    with pytest.raises(ValueError, match='theta'):
        relay_errors(Chain([1.0, 1.0]), [0.0, 0.0, 0.0], (1.0, 1.0))


def test_the_module_docstring_examples_hold():
    assert doctest.testmod(relay).failed == 0


# the boost term from the alignment relay ---------------------------------------------------------
def relay_boost_terms(chain, theta, goal, law):
    """Every module's boost term from what the relay gives it: G_i, E_i and Z_i."""
    lengths = [float(length) for length in chain.lengths]
    goals = [(float(goal[0]), float(goal[1]))]
    for t, length in zip(theta[:-1], lengths[:-1], strict=True):
        goals.append(goal_downstream(goals[-1], float(t), length))
    effectors = [(0.0, 0.0)]
    for t, length in zip(reversed(theta), reversed(lengths), strict=True):
        effectors.insert(0, effector_upstream(effectors[0], float(t), length))
    limit = DEGENERATE_DISTANCE * chain.reach
    return [boost_view_term(g, e, z, chain.n, law.floor, law.near, chain.reach, limit)
            for g, e, z in zip(goals, effectors[:-1], alignment_relay(chain, theta), strict=True)]


def smallest_sigma(chain, theta):
    _, _, to_effector = _views(chain, np.asarray(theta), np.zeros(2))
    return np.linalg.eigvalsh(alignment(to_effector))[0]


def boost_cases(rng, n):
    """(chain, theta, goal) with the goal where the gate is on, at its two edges and beyond;
    straight-ish chains (S's small eigenvalue below BOOST_CAP_SIGMA) and bent ones."""
    law = Law('boost')
    for spread in (1e-3, 0.05, 0.3, 1.5):
        chain = Chain(rng.uniform(10.0, 200.0, n))
        theta = rng.normal(0.0, spread, n)
        effector = chain.points(theta)[-1]
        for share in (rng.uniform(0.0, 1.0), 1.0, rng.uniform(1.0, 2.0), 2.0, 2.5):
            direction = rng.normal(size=2)
            offset = share * law.near * chain.reach * direction / np.linalg.norm(direction)
            yield chain, theta, effector + offset


@pytest.mark.parametrize('n', [2, 3, 4, 6, 12, 24])
def test_the_boost_term_from_the_relay_is_the_cores(n):
    rng = np.random.default_rng(2000 + n)
    law, worst, below_cap, gated = Law('boost'), 0.0, 0, 0
    for chain, theta, goal in boost_cases(rng, n):
        got = relay_boost_terms(chain, theta, goal, law)
        expected = [boost_term(chain, theta, goal, law, i) for i in range(1, n + 1)]
        worst = max(worst, float(np.max(np.abs(np.subtract(got, expected)))))
        below_cap += smallest_sigma(chain, theta) < BOOST_CAP_SIGMA
        gated += any(expected)
    print(f'n = {n}: largest |relay - core| {worst:.2g} rad')
    assert worst <= 1e-12
    assert below_cap >= 5 and gated >= 10  # the cases reach the cap and the gate
