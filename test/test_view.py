"""module_error is exactly one row of mdc_error (no ROS)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mdc_ros.core import Chain, mdc_error
from mdc_ros.core.view import module_error

angles = st.floats(-np.pi, np.pi, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(
    st.integers(1, 6).flatmap(
        lambda n: st.tuples(
            st.lists(st.floats(1.0, 200.0), min_size=n, max_size=n),
            st.lists(angles, min_size=n, max_size=n),
            st.tuples(st.floats(-500.0, 500.0), st.floats(-500.0, 500.0)),
        )
    )
)
def test_module_error_is_bitwise_the_row_of_mdc_error(case):
    lengths, theta, goal = case
    chain = Chain(lengths)
    whole = mdc_error(chain, theta, goal)
    for i in range(1, chain.n + 1):
        assert module_error(chain, theta, goal, i) == whole[i - 1]


def test_module_error_paper_start():
    chain = Chain([100.0, 100.0, 100.0])
    theta = np.radians([-1.0, 0.0, 0.0])
    errors = [module_error(chain, theta, [0.0, 100.0], i) for i in (1, 2, 3)]
    np.testing.assert_array_equal(errors, mdc_error(chain, theta, [0.0, 100.0]))
    assert errors[0] == pytest.approx(np.radians(1.0))


def test_module_error_without_view_is_zero():
    chain = Chain([1.0, 1.0])
    # the goal sits on joint 2
    assert module_error(chain, [0.0, 0.0], [0.0, 1.0], 2) == 0.0


@pytest.mark.parametrize('index', [0, 4, -1])
def test_module_error_refuses_bad_index(index):
    with pytest.raises(ValueError, match='module index must be in 1..3'):
        module_error(Chain([1.0, 1.0, 1.0]), [0.0, 0.0, 0.0], [1.0, 1.0], index)


def test_module_error_refuses_nan():
    with pytest.raises(ValueError, match='finite'):
        module_error(Chain([1.0]), [np.nan], [1.0, 1.0], 1)
    with pytest.raises(ValueError, match='finite'):
        module_error(Chain([1.0]), [0.0], [np.nan, 1.0], 1)
