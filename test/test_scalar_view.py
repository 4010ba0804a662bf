"""ScalarView, the module node's per-message law, against the core's module_error and mdc_error."""

import numpy as np
import pytest

from mdc_ros.core import Chain, mdc_error
from mdc_ros.core.scalar_view import ScalarView
from mdc_ros.core.view import module_error


@pytest.mark.parametrize('n', [1, 2, 3, 6, 24, 64])
def test_scalar_view_is_the_core_law_restricted_to_one_module(n):
    rng = np.random.default_rng(n)
    chain = Chain(rng.uniform(10.0, 200.0, n))
    views = [ScalarView(chain, i) for i in range(1, n + 1)]
    for _ in range(50):
        theta = rng.uniform(-4.0, 4.0, n)
        goal = rng.uniform(-1.0, 1.0, 2) * chain.reach
        expected = mdc_error(chain, theta, goal)
        got = [view.error(theta.tolist(), goal[0], goal[1]) for view in views]
        np.testing.assert_allclose(got, expected, rtol=0.0, atol=1e-12)


def test_no_view_gives_zero_like_module_error():
    chain = Chain([1.0, 1.0])
    folded = [0.0, np.pi]  # the effector back on joint 1
    assert module_error(chain, folded, [0.5, 0.5], 1) == 0.0
    assert ScalarView(chain, 1).error(folded, 0.5, 0.5) == 0.0
    assert ScalarView(chain, 2).error([0.0, 0.0], 0.0, 1.0) == 0.0  # goal on joint 2


def test_the_result_is_wrapped_to_minus_pi_pi():
    chain = Chain([1.0])
    assert ScalarView(chain, 1).error([0.0], 0.0, -1.0) == pytest.approx(np.pi)  # behind: +pi
    assert ScalarView(chain, 1).error([3.0], 0.0, 1.0) == pytest.approx(-3.0)


@pytest.mark.parametrize('index', [0, 4])
def test_a_module_index_outside_the_chain_is_refused(index):
    with pytest.raises(ValueError, match=rf'module index must be in 1..3, got {index}'):
        ScalarView(Chain([1.0, 1.0, 1.0]), index)
