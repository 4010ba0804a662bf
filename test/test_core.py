"""The core against hand-worked small cases, numerical derivatives and the paper's own formulas."""

import warnings

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from mdc_ros.core import (
    DEGENERATE_DISTANCE,
    Chain,
    SampledInstabilityWarning,
    default_dt,
    equilibria,
    goal_configurations,
    mdc_error,
    mdc_field,
    mdc_step,
    modes,
    simulate,
    system_matrix,
    wrap_angle,
)
from mdc_ros.core import spatial as sp
from mdc_ros.core.kinematics import bearing
from mdc_ros.core.law import BEHIND
from mdc_ros.core.laws import law_field
from mdc_ros.core.paper import appendix_a, printed_errors
from mdc_ros.core.relay import relay_errors, spatial_relay_errors
from mdc_ros.core.scalar_view import ScalarView, SpatialView
from mdc_ros.core.view import module_error

PAPER_ARM = Chain([100.0, 100.0, 100.0])


@st.composite
def chain_config_goal(draw, max_n=24):
    """A chain, a configuration and a goal in its workspace's neighbourhood."""
    n = draw(st.integers(1, max_n))
    lengths = draw(st.lists(st.floats(5.0, 150.0), min_size=n, max_size=n))
    theta = draw(st.lists(st.floats(-np.pi, np.pi), min_size=n, max_size=n))
    reach = sum(lengths)
    goal = draw(st.tuples(st.floats(-reach, reach), st.floats(-reach, reach)))
    return Chain(lengths), np.array(theta), np.array(goal)


def numerical_jacobian(function, theta, step=1e-6):
    columns = []
    for k in range(theta.size):
        offset = np.zeros_like(theta)
        offset[k] = step
        columns.append((function(theta + offset) - function(theta - offset)) / (2 * step))
    return np.stack(columns, axis=-1)


# --- kinematics -------------------------------------------------------------------------------


def test_straight_arm_points_along_plus_y_and_clockwise_is_positive():
    assert np.allclose(PAPER_ARM.effector(np.zeros(3)), [0.0, 300.0])
    # a quarter turn clockwise of the base joint points the arm along +x
    assert np.allclose(PAPER_ARM.effector([np.pi / 2, 0.0, 0.0]), [300.0, 0.0])
    points = Chain([1.0, 2.0]).points([np.pi / 2, -np.pi / 2])
    assert np.allclose(points, [[0, 0], [1, 0], [1, 2]])


def test_two_link_effector_by_hand():
    l1, l2, t1, t2 = 0.7, 1.3, 0.4, -1.1
    expected = [l1 * np.sin(t1) + l2 * np.sin(t1 + t2), l1 * np.cos(t1) + l2 * np.cos(t1 + t2)]
    assert np.allclose(Chain([l1, l2]).effector([t1, t2]), expected)


def test_two_link_jacobian_matches_paper_eq_8():
    l1, l2, t1, t2 = 100.0, 100.0, 0.3, 0.8
    c1, c12, s1, s12 = np.cos(t1), np.cos(t1 + t2), np.sin(t1), np.sin(t1 + t2)
    paper = [[l1 * c1 + l2 * c12, l2 * c12], [-l1 * s1 - l2 * s12, -l2 * s12]]
    assert np.allclose(Chain([l1, l2]).jacobian([t1, t2]), paper)


@settings(max_examples=60, deadline=None)
@given(chain_config_goal())
def test_jacobian_equals_numerical_jacobian(case):
    chain, theta, _ = case
    numeric = numerical_jacobian(chain.effector, theta)
    assert np.allclose(chain.jacobian(theta), numeric, atol=1e-6 * chain.reach)


def test_batched_kinematics_equal_the_single_ones():
    rng = np.random.default_rng(3)
    chain = Chain(rng.uniform(10, 100, 5))
    thetas = rng.uniform(-np.pi, np.pi, (4, 3, 5))
    goal = np.array([40.0, -70.0])
    for index in np.ndindex(4, 3):
        theta = thetas[index]
        assert np.allclose(chain.points(thetas)[index], chain.points(theta))
        assert np.allclose(chain.jacobian(thetas)[index], chain.jacobian(theta))
        assert np.allclose(mdc_error(chain, thetas, goal)[index], mdc_error(chain, theta, goal))
        assert np.allclose(
            system_matrix(chain, thetas, goal)[index], system_matrix(chain, theta, goal)
        )


# --- the law ----------------------------------------------------------------------------------


@given(st.floats(-1e3, 1e3))
def test_wrap_angle_lands_in_half_open_interval(angle):
    wrapped = float(wrap_angle(angle))
    assert -np.pi < wrapped <= np.pi
    assert np.isclose(np.cos(wrapped), np.cos(angle), atol=1e-9)
    assert np.isclose(np.sin(wrapped), np.sin(angle), atol=1e-9)


def test_wrap_angle_at_the_boundaries():
    assert wrap_angle(np.pi) == pytest.approx(np.pi)
    assert wrap_angle(-np.pi) == pytest.approx(np.pi)


def test_one_module_error_is_the_goal_bearing_minus_the_link_angle():
    # one link: the effector direction from the base is theta_1 itself
    for theta1, goal in [(0.0, (1.0, 0.0)), (0.5, (-1.0, 1.0)), (3.0, (0.2, -2.0))]:
        expected = wrap_angle(np.arctan2(goal[0], goal[1]) - theta1)
        assert mdc_error(Chain([1.0]), [theta1], goal) == pytest.approx([expected])


def test_two_module_errors_by_hand():
    # arm straight up (effector (0, 2)), goal at (1, 1): module 1 sees the goal 45 deg clockwise
    # of the effector; module 2 (at (0, 1)) sees the goal 90 deg clockwise of the effector
    assert np.allclose(
        mdc_error(Chain([1.0, 1.0]), [0.0, 0.0], [1.0, 1.0]), [np.pi / 4, np.pi / 2]
    )
    # goal counter-clockwise of the effector gives negative errors
    assert np.allclose(
        mdc_error(Chain([1.0, 1.0]), [0.0, 0.0], [-1.0, 1.0]), [-np.pi / 4, -np.pi / 2]
    )


def test_module_seeing_goal_straight_behind_gets_plus_pi():
    # straight arm, goal at the base side of joint 2: module 2 sees it exactly behind
    errors = mdc_error(Chain([100.0, 100.0]), [0.0, 0.0], [0.0, 50.0])
    assert errors == pytest.approx([0.0, np.pi])


def test_a_goal_behind_up_to_rounding_is_plus_pi_in_every_form_of_the_law():
    # module 2 of the straight arm sees the goal 5e-12 mm to either side of straight behind
    # (1e-13 rad, within BEHIND): rounding must not pick the turn, every form says +pi; 5e-9 mm
    # off (1e-10 rad) the side decides again
    chain, spatial, theta = Chain([100.0, 100.0]), sp.SpatialChain([100.0, 100.0]), [0.0, 0.0]
    for offset, expected in ((-5e-12, np.pi), (5e-12, np.pi), (-5e-9, -np.pi + 1e-10),
                             (5e-9, np.pi - 1e-10)):
        goal = (offset, 50.0)
        assert (abs(expected) == np.pi) == (np.pi - abs(expected) <= BEHIND)
        errors = [mdc_error(chain, theta, goal)[1], module_error(chain, theta, goal, 2),
                  relay_errors(chain, theta, goal)[1], ScalarView(chain, 2).error(theta, *goal),
                  law_field(chain, theta, goal, 1.0, 'pi')[0][1],
                  sp.spatial_error(spatial, np.zeros(4), (*goal, 0.0))[2],
                  spatial_relay_errors(spatial, np.zeros(4), (*goal, 0.0))[2],
                  SpatialView(spatial, 2).errors([0.0] * 4, (*goal, 0.0))[0]]
        assert errors == pytest.approx([expected] * len(errors), abs=1e-13), offset


def test_module_without_a_view_holds_its_joint():
    chain = Chain([100.0, 100.0])
    # the goal on joint 2: module 2 cannot see a direction to it
    assert mdc_error(chain, [0.0, 0.3], [0.0, 100.0])[1] == 0.0
    assert np.all(np.isnan(system_matrix(chain, [0.0, 0.3], [0.0, 100.0])[1]))
    assert np.all(np.isfinite(system_matrix(chain, [0.0, 0.3], [0.0, 100.0])[0]))
    # the effector folded back onto the base: module 1 cannot see it
    assert mdc_error(chain, [0.4, np.pi], [50.0, 50.0])[0] == 0.0
    with pytest.raises(ValueError, match='does not exist'):
        modes(chain, [0.4, np.pi], [50.0, 50.0])
    # just off the degenerate set the view is defined again
    near = mdc_error(chain, [0.0, 0.3], [0.0, 100.0 + 1e3 * DEGENERATE_DISTANCE * chain.reach])
    assert near[1] != 0.0


def test_field_and_step_follow_eqs_1_and_6():
    theta, goal = np.array([0.1, -0.2, 0.3]), np.array([50.0, 120.0])
    error = mdc_error(PAPER_ARM, theta, goal)
    assert np.allclose(mdc_field(PAPER_ARM, theta, goal, gain=2.5), 2.5 * error)
    assert np.allclose(mdc_step(PAPER_ARM, theta, goal, gain=2.5, dt=0.02), theta + 0.05 * error)


def test_eq_3_to_5_as_printed():
    """Eq. 3 holds in the paper's frame; eqs. 4-5 only with the goal's x and y exchanged."""
    rng = np.random.default_rng(7)
    lengths = np.array([100.0, 80.0, 60.0])
    chain = Chain(lengths)
    swapped_ok = printed_ok = 0
    for _ in range(50):
        theta, goal = rng.uniform(-np.pi, np.pi, 3), rng.uniform(-150, 150, 2)
        ours = mdc_error(chain, theta, goal)
        printed = wrap_angle(printed_errors(lengths, theta, goal))
        swapped = wrap_angle(printed_errors(lengths, theta, goal[::-1]))
        assert ours[0] == pytest.approx(printed[0], abs=1e-9)
        swapped_ok += np.allclose(ours[1:], swapped[1:], atol=1e-9)
        printed_ok += np.allclose(ours[1:], printed[1:], atol=1e-9)
    assert swapped_ok == 50
    assert printed_ok < 5


# --- the system matrix ------------------------------------------------------------------------


def _smooth_here(chain, theta, goal):
    """Away from the wrap discontinuity and from views that are (nearly) undefined."""
    points = chain.points(theta)
    joints = points[:-1]
    near = 1e-3 * chain.reach
    if np.any(np.linalg.norm(goal - joints, axis=1) < near):
        return False
    if np.any(np.linalg.norm(points[-1] - joints, axis=1) < near):
        return False
    return np.all(np.abs(mdc_error(chain, theta, goal)) < np.pi - 1e-3)


@settings(max_examples=150, deadline=None)
@given(chain_config_goal(), st.floats(0.1, 10.0))
def test_system_matrix_equals_central_difference_of_the_field(case, gain):
    chain, theta, goal = case
    assume(_smooth_here(chain, theta, goal))
    analytic = system_matrix(chain, theta, goal, gain)
    numeric = numerical_jacobian(lambda t: mdc_field(chain, t, goal, gain), theta, step=1e-7)
    assert np.allclose(analytic, numeric, rtol=1e-4, atol=1e-4 * gain)


@settings(max_examples=40, deadline=None)
@given(chain_config_goal(), st.floats(0.1, 10.0))
def test_diagonal_is_minus_gain_as_in_eq_11(case, gain):
    chain, theta, goal = case
    assume(_smooth_here(chain, theta, goal))
    a = system_matrix(chain, theta, goal, gain)
    assert np.allclose(np.diag(a), -gain)
    assert np.allclose(a, gain * system_matrix(chain, theta, goal, 1.0))


def test_two_module_matrix_by_hand():
    # l = (1, 1), straight arm, goal (1, 1): v_2 = g - p_1 = (1, 0), w_1 = (0, 2), w_2 = (0, 1)
    a = system_matrix(Chain([1.0, 1.0]), [0.0, 0.0], [1.0, 1.0])
    a21 = -(1.0 + np.dot([1.0, 0.0], [0.0, 1.0]) / 1.0)  # -(1 + v_2 . (p_1 - p_0) / |v_2|^2)
    a12 = -np.dot([0.0, 2.0], [0.0, 1.0]) / 4.0  # -(w_1 . w_2) / |w_1|^2
    assert np.allclose(a, [[-1.0, a12], [a21, -1.0]])


def test_appendix_coefficients_hold_in_the_mirrored_frame():
    """The Appendix's a12..a32 equal ours exactly once the goal's x and y are exchanged."""
    rng = np.random.default_rng(11)
    lengths = np.array([100.0, 80.0, 60.0])
    chain = Chain(lengths)
    worst_swapped, worst_printed = 0.0, np.inf
    for _ in range(200):
        theta, goal = rng.uniform(-np.pi, np.pi, 3), rng.uniform(-150, 150, 2)
        ours = system_matrix(chain, theta, goal)
        worst_swapped = max(
            worst_swapped, np.abs(ours - appendix_a(lengths, theta, goal[::-1])).max()
        )
        worst_printed = min(worst_printed, np.abs(ours - appendix_a(lengths, theta, goal)).max())
    assert worst_swapped < 1e-9
    # as printed (goal in the paper's own frame of eq. 9) the rows 2-3 disagree
    assert worst_printed > 1e-3


# --- at the goal: the paper's central claim ---------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 24), st.integers(0, 2**31 - 1), st.floats(0.2, 5.0))
def test_at_the_goal_two_stable_modes_move_the_effector_and_n_minus_2_are_self_motion(
    n, seed, gain
):
    rng = np.random.default_rng(seed)
    chain = Chain(rng.uniform(20.0, 100.0, n))
    goal = rng.uniform(-0.6, 0.6, 2) * chain.reach
    assume(np.hypot(*goal) > 0.05 * chain.reach)
    found = goal_configurations(chain, goal, samples=1, seed=seed)
    assume(found.shape[0] == 1)
    theta = found[0]
    assert np.allclose(chain.effector(theta), goal, atol=1e-9 * chain.reach)
    m = modes(chain, theta, goal, gain, tol=1e-8)
    assert m.count('stable') == 2 and m.count('marginal') == n - 2 and m.count('unstable') == 0
    assert not np.any(m.oscillatory)
    assert np.array_equal(m.moves_effector, m.stability == 'stable')
    # the two stable eigenvalues lie in [-gain n, 0) and add up to the trace, -gain n
    stable = m.eigenvalues[m.stability == 'stable'].real
    assert np.all(stable >= -gain * n * (1 + 1e-9))
    assert stable.sum() == pytest.approx(-gain * n, rel=1e-9)
    # the marginal eigenvectors span the null space of J: self-motion
    jac = chain.jacobian(theta)
    null = m.eigenvectors[:, m.stability == 'marginal']
    assert np.allclose(jac @ null, 0.0, atol=1e-7 * chain.reach)


def test_modes_report_sampled_multipliers():
    theta = goal_configurations(PAPER_ARM, [0.0, 100.0], samples=1, seed=1)[0]
    m = modes(PAPER_ARM, theta, [0.0, 100.0], dt=0.01)
    assert np.allclose(m.multipliers, 1 + 0.01 * m.eigenvalues)
    assert m.sampled_stable and m.max_multiplier < 1
    too_long = modes(PAPER_ARM, theta, [0.0, 100.0], dt=1.5)  # |1 - 1.5 * lambda| > 1
    assert not too_long.sampled_stable
    assert too_long.max_multiplier == pytest.approx(np.abs(1 + 1.5 * too_long.eigenvalues).max())


def test_locked_joint_gives_the_reduced_system():
    theta, goal = np.array([0.2, -0.4, 0.9]), np.array([60.0, 110.0])
    a = system_matrix(PAPER_ARM, theta, goal)
    m = modes(PAPER_ARM, theta, goal, locked=[1])
    assert m.live.tolist() == [0, 2]
    assert np.allclose(
        np.sort_complex(m.eigenvalues),
        np.sort_complex(np.linalg.eigvals(a[np.ix_([0, 2], [0, 2])])),
    )
    assert np.all(m.eigenvectors[1] == 0)
    with pytest.raises(ValueError, match='locked joints'):
        modes(PAPER_ARM, theta, goal, locked=[3])


# --- simulate and the sampled loop ------------------------------------------------------------


def test_paper_run_converges_and_is_eq_1_step_by_step():
    run = simulate(PAPER_ARM, np.radians([-1.0, 0.0, 0.0]), [0.0, 100.0], dt=0.01)
    assert run.converged and run.distance[-1] <= 1e-3
    for k in (0, 1, run.steps // 2, run.steps - 1):
        expected = mdc_step(PAPER_ARM, run.theta[k], [0.0, 100.0], 1.0, 0.01)
        assert np.array_equal(run.theta[k + 1], expected)
    final = modes(PAPER_ARM, run.final, [0.0, 100.0], tol=1e-3)
    assert final.count('stable') == 2 and final.count('marginal') == 1


def test_locked_joint_keeps_its_angle_and_the_rest_still_reach():
    start = np.radians([-1.0, 0.0, 0.0])
    # joints 1 and 2 with joint 3 braked straight form links of 100 and 200: (50, 150) is inside
    run = simulate(PAPER_ARM, start, [50.0, 150.0], locked=[2], max_steps=50000)
    assert run.converged
    assert np.all(run.theta[:, 2] == start[2])


def test_a_goal_beyond_the_reach_of_the_arm_is_refused_before_any_step():
    # the law would settle on the line equilibrium, stretched toward it, short of it: no module
    # can close such a goal, so simulate refuses it (core.reach.goal_refusal), as the runtime
    chain = Chain([100.0, 100.0])
    with pytest.raises(ValueError, match=r'goal \(0, 500\) is beyond the reach of the live '
                       r'joints: 500 from \(0, 0\), outside the workspace: annulus around '
                       r'\(0, 0\), radii \[0, 200\]'):
        simulate(chain, [0.3, 0.2], [0.0, 500.0], max_steps=100000)
    assert np.array_equal(mdc_field(chain, [0.0, 0.0], [0.0, 500.0]), [0.0, 0.0])  # the line


def test_a_goal_at_the_base_is_refused_before_any_step_with_the_reason():
    with pytest.raises(ValueError, match=r'^goal \(0, 0\) is at the base: module 1 has no '
                       r'view of it$'):
        simulate(PAPER_ARM, np.radians([-1.0, 0.0, 0.0]), [0.0, 0.0])


def test_default_period_shrinks_with_n():
    assert default_dt(3) == 0.01
    assert default_dt(24, gain=10.0) == pytest.approx(1 / 240)


def _run_quietly(chain, start, goal, **kwargs):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        run = simulate(chain, start, goal, **kwargs)
    return run, [w for w in caught if issubclass(w.category, SampledInstabilityWarning)]


def _long_chain_case(n):
    chain = Chain(np.full(n, 100.0))
    return chain, np.radians(np.r_[-1.0, np.zeros(n - 1)] + 5.0), [0.0, 0.4 * chain.reach]


@pytest.mark.parametrize(('n', 'reaches'), [(3, True), (24, False)])
def test_fixed_gain_dt_diverges_as_sampled_for_long_chains(n, reaches):
    """The continuous analysis says stable at the goal; the Euler loop with gain*dt = 0.25 is not.

    At every goal configuration the stable eigenvalues add to -gain n, so one is <= -gain n / 2:
    with gain * dt = 0.25 its multiplier leaves the unit circle once n > 16.
    """
    chain, start, goal = _long_chain_case(n)
    run, lost = _run_quietly(chain, start, goal, gain=1.0, dt=0.25, max_steps=4000)
    assert run.converged == reaches
    assert bool(lost) != reaches
    if not reaches:
        assert 'gain*dt = 0.25' in str(lost[0].message)


@pytest.mark.parametrize('n', [3, 12, 24])
def test_default_period_keeps_the_sampled_loop_stable(n):
    chain, start, goal = _long_chain_case(n)
    run, lost = _run_quietly(chain, start, goal, gain=1.0, max_steps=200000)
    assert run.converged and not lost
    assert run.dt == default_dt(n) and np.all(run.max_multiplier[-10:] < 1.0)


# --- equilibria -------------------------------------------------------------------------------


@pytest.mark.parametrize('n', [1, 2, 3, 4, 5, 6])
def test_collinear_counts_on_the_torus_and_in_the_box(n):
    chain = Chain(np.linspace(60.0, 100.0, n))
    ahead = [e for e in equilibria(chain, [0.0, 0.7 * chain.reach]) if e.collinear]
    assert len(ahead) == 2**n

    def in_box(goal):
        return sum(e.collinear for e in equilibria(chain, goal, box=True))

    assert in_box([0.0, 0.7 * chain.reach]) == 3**n  # eq. 10
    assert in_box([20.0, 0.7 * chain.reach]) == 2 * 3 ** (n - 1)
    for eq in ahead:
        field = mdc_field(chain, eq.theta, [0.0, 0.7 * chain.reach])
        if eq.is_equilibrium:
            assert np.allclose(field, 0.0, atol=1e-9)
        elif eq.kind == 'wrap':
            assert np.any(np.isclose(np.abs(field), np.pi))


def test_two_module_equilibria_for_the_paper_goals():
    chain = Chain([100.0, 100.0])
    kinds = {tuple(g): sorted(e.kind for e in equilibria(chain, g)) for g in [(0, 50), (0, 150)]}
    assert kinds[(0, 50)] == ['degenerate', 'degenerate', 'goal', 'goal', 'wrap', 'wrap']
    assert kinds[(0, 150)] == ['degenerate', 'degenerate', 'goal', 'goal', 'line', 'wrap']
    straight = [e for e in equilibria(chain, [0, 150]) if e.kind == 'line'][0]
    assert np.allclose(straight.theta, 0.0) and straight.type == 'saddle'
    for goal_solution in [e for e in equilibria(chain, [0, 150]) if e.kind == 'goal']:
        assert goal_solution.type == 'stable'
        assert np.all(goal_solution.eigenvalues.imag == 0)


@pytest.mark.parametrize('n', [3, 4, 6])
def test_no_equilibria_outside_the_goal_set_and_the_collinear_set(n):
    """Root-finding from random starts finds nothing that the enumeration misses."""
    from scipy.optimize import root

    rng = np.random.default_rng(n)
    chain = Chain(rng.uniform(50.0, 100.0, n))
    goal = np.array([0.3, 0.5]) * chain.reach
    collinear = np.array([e.theta for e in equilibria(chain, goal)])
    found = 0
    for _ in range(30):
        start = rng.uniform(-np.pi, np.pi, n)
        solution = root(
            lambda t: mdc_error(chain, t, goal),
            start,
            jac=lambda t: system_matrix(chain, t, goal),
            method='hybr',
        )
        if not solution.success or np.abs(mdc_error(chain, solution.x, goal)).max() > 1e-9:
            continue
        found += 1
        on_goal = np.linalg.norm(chain.effector(solution.x) - goal) < 1e-6 * chain.reach
        distance = np.abs(wrap_angle(collinear - solution.x)).max(axis=1).min()
        assert on_goal or distance < 1e-6
    assert found >= 10


def test_goal_configurations_reach_the_goal():
    for n in (1, 2, 3, 7):
        chain = Chain(np.full(n, 100.0))
        goal = [0.0, 100.0]
        found = goal_configurations(chain, goal, samples=20, seed=0)
        assert found.shape[0] == (1 if n == 1 else 2 if n == 2 else 20)
        assert np.allclose(chain.effector(found), goal, atol=1e-9)
    assert goal_configurations(Chain([100.0, 100.0]), [0.0, 250.0]).shape == (0, 2)


# --- bad input --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ('call', 'message'),
    [
        (lambda: Chain([]), 'n >= 1'),
        (lambda: Chain([100.0, -5.0]), r'> 0, got \[100.0, -5.0\]'),
        (lambda: Chain([100.0, np.nan]), 'finite'),
        (lambda: Chain(['a']), 'numbers'),
        (lambda: mdc_error(PAPER_ARM, [0.0, np.nan, 0.0], [0, 100]), 'theta must be finite'),
        (
            lambda: mdc_error(PAPER_ARM, [0.0, 0.0], [0, 100]),
            r'theta must have shape \(\.\.\., 3\)',
        ),
        (lambda: mdc_error(PAPER_ARM, np.zeros(3), [np.nan, 100]), 'goal must be finite'),
        (lambda: mdc_error(PAPER_ARM, np.zeros(3), [np.inf, 100]), 'goal must be finite'),
        (lambda: mdc_error(PAPER_ARM, np.zeros(3), [1, 2, 3]), 'goal must have shape'),
        (lambda: mdc_error(PAPER_ARM, np.zeros(3), 'far'), 'goal must be numeric'),
        (lambda: mdc_field(PAPER_ARM, np.zeros(3), [0, 100], gain=0.0), 'gain must be'),
        (lambda: mdc_field(PAPER_ARM, np.zeros(3), [0, 100], gain=-1.0), 'got -1.0'),
        (lambda: mdc_step(PAPER_ARM, np.zeros(3), [0, 100], dt=0.0), 'dt must be'),
        (lambda: mdc_step(PAPER_ARM, np.zeros(3), [0, 100], dt=np.nan), 'dt must be'),
        (lambda: simulate(PAPER_ARM, np.zeros(3), [0, 100], dt=-0.1), 'dt must be'),
        (lambda: modes(PAPER_ARM, np.zeros((2, 3)), [0, 100]), 'one configuration'),
        (lambda: equilibria(PAPER_ARM, [0.0, 0.0]), 'at the base'),
    ],
)
def test_bad_input_raises_value_error_naming_it(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def test_bearing_convention():
    assert bearing(np.array([0.0, 1.0])) == 0.0
    assert bearing(np.array([1.0, 0.0])) == pytest.approx(np.pi / 2)  # clockwise positive
