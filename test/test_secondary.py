"""The secondary objective in the self-motion (core.secondary): the projection from the relayed
sums, the cost's shares, saturation at the limits and the run (no ROS)."""

import doctest

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from mdc_ros.core import Chain, secondary
from mdc_ros.core.limits import saturate
from mdc_ros.core.secondary import (
    SINGULAR_SHARE,
    Secondary,
    check_limits,
    check_obstacles,
    clearance_share,
    columns,
    command_matrix,
    damped_inverse,
    descent,
    limit_share,
    link_clearance,
    module_projection,
    neighbour_null,
    null_space_command,
    projection_sums,
    simulate_secondary,
)

LIMITS = np.radians([-150.0, 150.0])


def test_doctests():
    assert doctest.testmod(secondary).failed == 0


arms = st.integers(3, 12).flatmap(lambda n: st.tuples(
    st.lists(st.floats(20.0, 200.0), min_size=n, max_size=n),
    st.lists(st.floats(-np.pi, np.pi), min_size=n, max_size=n),
    st.lists(st.floats(-2.0, 2.0), min_size=n, max_size=n)))


@settings(max_examples=60, deadline=None)
@given(arms)
def test_secondary_command_does_not_move_the_effector(arm):
    lengths, theta, share = (np.array(v) for v in arm)
    chain = Chain(lengths)
    jjt = chain.jacobian(theta) @ chain.jacobian(theta).T
    smallest, largest = np.linalg.eigvalsh(jjt)
    assume(smallest > 10.0 * SINGULAR_SHARE * np.trace(jjt))   # well conditioned: no damping
    q = null_space_command(chain, theta, share)
    scale = np.linalg.norm(chain.jacobian(theta)) * np.linalg.norm(share)
    assert np.linalg.norm(chain.jacobian(theta) @ q) <= 1e-10 * scale
    # ... and it is the classical (I - J^+ J) s, computed centrally.
    jac = chain.jacobian(theta)
    central = (np.eye(chain.n) - np.linalg.pinv(jac) @ jac) @ share
    assert np.allclose(q, central, atol=1e-9 * np.linalg.norm(share))


@settings(max_examples=60, deadline=None)
@given(arms, st.integers(0, 3), st.booleans(), st.integers(0, 10**6))
def test_the_neighbour_relay_gives_every_module_its_projection(arm, k, relayed, seed):
    # Poses down, partial sums (M, b, and the clearance's F, T) up from the tip, w = M^-1 b
    # down from module 1: every q_i is the centralised projection of descent to rounding,
    # damped or not, near a limit or an obstacle or not.
    lengths, theta, _ = (np.array(v) for v in arm)
    chain = Chain(lengths)
    rng = np.random.default_rng(seed)
    points = chain.points(theta)
    near = points[rng.integers(1, chain.n + 1, k)] + rng.normal(0.0, 20.0, (k, 2))
    obstacles = np.column_stack([near, rng.uniform(5.0, 40.0, k)])
    rule = Secondary(limits=[-2.5, 2.5] if seed % 2 else None, obstacles=obstacles,
                     relayed=relayed, influence=60.0)
    share = descent(chain, theta, rule)
    central = null_space_command(chain, theta, share)
    scale = np.abs(share).max() + 1e-300
    assert np.allclose(neighbour_null(chain, theta, rule), central, rtol=1e-9,
                       atol=1e-9 * scale)


def test_each_module_alone_computes_its_own_entry():
    chain = Chain([100.0, 80.0, 120.0, 60.0])
    theta = np.array([0.4, -0.9, 1.2, 0.3])
    share = np.array([0.5, -1.0, 0.2, 0.7])
    column = columns(chain, theta)
    jjt, js = projection_sums(column, share)
    whole = null_space_command(chain, theta, share)
    for i in range(chain.n):
        assert module_projection(column[i], share[i], jjt, js) == pytest.approx(whole[i])
    assert np.allclose(column, chain.jacobian(theta).T)


def test_straight_arm_is_damped_and_bounded():
    chain = Chain([100.0] * 6)
    straight = np.zeros(6)
    jjt = chain.jacobian(straight) @ chain.jacobian(straight).T
    assert np.linalg.eigvalsh(jjt)[0] == pytest.approx(0.0, abs=1e-9)
    inverse = damped_inverse(jjt)
    assert np.all(np.isfinite(inverse))
    assert np.linalg.eigvalsh(np.linalg.inv(inverse))[0] == pytest.approx(
        SINGULAR_SHARE * np.trace(jjt))
    share = np.ones(6)
    q = null_space_command(chain, straight, share)
    assert np.all(np.isfinite(q))
    assert np.max(np.abs(q)) <= np.max(np.abs(share)) / np.sqrt(SINGULAR_SHARE)


def test_limit_share_is_zero_in_the_middle_and_one_at_the_limits():
    lower, upper = check_limits(Chain([1.0] * 5), LIMITS)
    theta = np.radians([0.0, 119.9, 150.0, -150.0, -135.0])
    share = limit_share(theta, lower, upper)
    assert share[:2] == pytest.approx([0.0, 0.0])
    assert share[2] == pytest.approx(-1.0) and share[3] == pytest.approx(1.0)
    assert share[4] == pytest.approx(0.5)


def test_own_clearance_share_is_the_own_joint_gradient_and_relayed_is_the_whole():
    chain = Chain([100.0] * 5)
    theta = np.array([0.3, -0.5, 0.8, 0.4, -0.6])
    obstacles = np.array([[120.0, 250.0, 40.0], [-60.0, 120.0, 25.0]])
    influence = 80.0

    def cost(t, link=None):
        distance, _, _ = link_clearance(chain, t, obstacles)
        rho = np.maximum(0.0, 1.0 - distance / influence)
        terms = influence / (2.0 * chain.lengths) * rho**2
        return terms.sum() if link is None else terms[link]

    eye = 1e-6 * np.eye(chain.n)
    whole = -np.array([(cost(theta + e) - cost(theta - e)) / 2e-6 for e in eye])
    own = -np.array([(cost(theta + eye[i], i) - cost(theta - eye[i], i)) / 2e-6
                     for i in range(chain.n)])
    assert np.any(np.abs(whole) > 1e-3)
    assert np.allclose(clearance_share(chain, theta, obstacles, influence, relayed=True), whole,
                       atol=1e-6)
    assert np.allclose(clearance_share(chain, theta, obstacles, influence), own, atol=1e-6)


def test_link_clearance_of_a_known_case():
    chain = Chain([100.0, 100.0])
    distance, closest, normal = link_clearance(chain, np.zeros(2), [[50.0, 150.0, 20.0]])
    assert distance == pytest.approx([np.hypot(50, 50) - 20.0, 30.0])
    assert closest[1] == pytest.approx([0.0, 150.0])
    assert normal[1] == pytest.approx([-1.0, 0.0])


def test_saturation_never_passes_a_limit():
    rng = np.random.default_rng(4)
    lower, upper = np.full(50, -1.0), np.full(50, 1.0)
    theta = rng.uniform(-1.0, 1.0, 50)
    velocity = saturate(theta, rng.normal(0.0, 1e3, 50), 0.01, lower, upper)
    after = theta + 0.01 * velocity
    assert np.all(after >= lower - 1e-15) and np.all(after <= upper + 1e-15)


@pytest.mark.parametrize('bad, word', [
    ([[1.0, 1.0]] * 3, 'joint_limits of joint_1: lower 1.0 must be below upper 1.0'),
    ([0.5, -0.5], 'joint_limits of every joint: lower 0.5 must be below upper -0.5'),
    ([0.0, np.inf], 'finite'),
    ([0.0, 1.0, 2.0], '2 entries'),
])
def test_bad_limits_are_refused_by_name(bad, word):
    with pytest.raises(ValueError, match=word):
        check_limits(Chain([1.0] * 3), bad)


@pytest.mark.parametrize('bad', [[[0.0, 1.0, 0.0]], [[0.0, 1.0, -2.0]], [[np.nan, 1.0, 1.0]],
                                 [0.0, 1.0, 1.0]])
def test_bad_obstacles_are_refused(bad):
    with pytest.raises(ValueError, match='obstacles'):
        check_obstacles(bad)


def test_start_outside_the_limits_is_refused():
    with pytest.raises(ValueError, match='outside the joint limits'):
        simulate_secondary(Chain([100.0] * 3), np.radians([0.0, 160.0, 0.0]), [0.0, 150.0],
                           secondary=Secondary(limits=LIMITS))


def test_runs_with_limits_never_violate_them_and_the_plain_law_does():
    rng = np.random.default_rng(7)
    chain = Chain([100.0] * 6)
    starts = rng.uniform(*LIMITS, (12, 6))
    goals = 0.3 * chain.reach * np.stack([np.sin(b := rng.uniform(-np.pi, np.pi, 12)),
                                          np.cos(b)], axis=-1)
    plain = simulate_secondary(chain, starts, goals, secondary=Secondary(k_null=0.0),
                               reference_limits=LIMITS, max_steps=1500)
    assert plain.violations.sum() > 0   # without limits the law turns past +-150 deg here
    for k_null in (0.0, 1.0):
        run = simulate_secondary(chain, starts, goals, max_steps=1500,
                                 secondary=Secondary(limits=LIMITS, k_null=k_null))
        assert run.violations.sum() == 0
        assert np.all(np.abs(run.theta) <= LIMITS[1])


def test_the_secondary_term_moves_along_the_self_motion_at_the_goal():
    """At a goal configuration near a limit the term turns the joints away from it while the
    effector stays (to the run's tolerance)."""
    chain = Chain([100.0] * 5)
    theta = np.radians([10.0, 140.0, -30.0, 20.0, 10.0])
    goal = chain.effector(theta)
    run = simulate_secondary(chain, theta, goal, stop_at_goal=False, max_steps=800, dt=0.05,
                             secondary=Secondary(limits=LIMITS, k_null=1.0))
    assert np.degrees(run.theta[0, 1]) < 120.0 + 0.1   # out of the barrier's band
    assert run.distance[0] < 1.0


def test_centring_makes_the_marginal_modes_stable_at_its_rate():
    """At the equilibrium the run settles on, the n - 2 marginal modes of the plain law become
    stable with the centring term, near k_null * c / h (h the half range); with the barrier
    alone, settled in its flat middle band, they stay marginal."""
    chain = Chain([100.0] * 5)
    theta = np.radians([10.0, 100.0, -30.0, 20.0, 10.0])
    goal = chain.effector(theta)
    found = {}
    for centring in (0.0, 1.0):
        rule = Secondary(limits=LIMITS, k_null=1.0, centring=centring)
        run = simulate_secondary(chain, theta, goal, stop_at_goal=False, max_steps=20000,
                                 dt=0.05, settle_speed=1e-10, secondary=rule)
        assert run.reason[0] == 'converged' and run.distance[0] < 1e-6
        found[centring] = np.sort(np.linalg.eigvals(
            command_matrix(chain, run.theta[0], goal, 1.0, rule)).real)
    assert np.sum(np.abs(found[0.0]) < 1e-6) == chain.n - 2
    slow = found[1.0][-(chain.n - 2):]
    assert np.all(slow < -0.1)
    assert np.allclose(slow, -1.0 / LIMITS[1], rtol=0.25)
