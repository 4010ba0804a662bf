"""The neighbour relay (core.relay): each module's view from its neighbours' two-float messages
equals the core's law, mdc_error, to rounding, for any chain."""

import doctest
import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from mdc_ros.core import Chain, mdc_error, relay
from mdc_ros.core.relay import effector_upstream, goal_downstream, relay_errors, view_error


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
