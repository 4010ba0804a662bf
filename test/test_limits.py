"""Joint limits (``joint_limits``, ``core.limits``): the rule, the checks of the parameter, the
module that saturates its own command, the world that clamps whatever it is sent, and a
lockstep run of the real system that stays within its limits and equals eq. 1 with the same
saturation."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest
from fault_helpers import read_record
from hypothesis import given
from hypothesis import strategies as st
from ros_helpers import Launch, free_domain_id

from mdc_ros.core import Chain, mdc_field
from mdc_ros.core.laws import Law
from mdc_ros.core.limits import limits_of, outside, saturate
from mdc_ros.interface import params
from mdc_ros.protocol import Log
from mdc_ros.protocol.clock import ns
from mdc_ros.protocol.module import module_protocol
from mdc_ros.protocol.physics import Physics
from mdc_ros.protocol.watchdog import Lockstep
from mdc_ros.sim.world import ChainWorld
from mdc_ros.urdf import chain_urdf


@pytest.mark.parametrize('values, message', [
    ([1.0, 2.0, 3.0], r'2 entries \(every joint\) or 2 per joint, 2 \* 3 = 6, got 3'),
    ([1.0, -1.0], 'joint_limits of every joint: lower 1.0 must be below upper -1.0'),
    ([-1.0, 1.0, 0.5, 0.5, -1.0, 1.0], 'joint_limits of joint_2: lower 0.5 must be below'),
    ([-1.0, float('nan')], 'must be finite'),
])
def test_limits_that_cannot_be_are_refused_by_name(values, message):
    with pytest.raises(ValueError, match=message):
        limits_of(values, 3)


def test_no_values_are_no_limits_and_two_are_every_joints():
    assert limits_of([], 3) is None and limits_of(None, 3) is None
    lower, upper = limits_of([-0.5, 2.0], 3)
    assert lower.tolist() == [-0.5] * 3 and upper.tolist() == [2.0] * 3


@given(theta=st.floats(-2.0, 2.0), command=st.floats(-1e3, 1e3), dt=st.floats(1e-4, 1.0))
def test_a_saturated_step_never_leaves_the_limits(theta, command, dt):
    lower, upper = np.array([-2.0]), np.array([2.0])
    limited = saturate([theta], [command], dt, lower, upper)
    after = theta + dt * limited[0]
    assert lower[0] - 1e-12 <= after <= upper[0] + 1e-12
    assert limited[0] == command or after == pytest.approx(lower[0] if command < 0 else upper[0])


@pytest.mark.parametrize('changes, message', [
    ({'joint_limits': [0.5, -0.5]}, 'joint_limits of every joint: lower 0.5 must be below'),
    ({'joint_limits': [-0.5, 0.5]}, r'initial joint 1 = -0.017453292519943295 rad is outside '
                                    r'its joint_limits \[-0.5, 0.5\]'),
])
def test_the_parameter_checks_refuse_bad_limits_and_a_start_outside_them(changes, message):
    values = {**params.defaults(), **changes}
    if 'initial' in message:
        values['initial'] = [-0.017453292519943295, 0.0, 0.7]
        message = message.replace('joint 1 = -0.017453292519943295', 'joint 3 = 0.7')
    with pytest.raises(params.ConfigError, match=message):
        params.check(values)


def test_the_urdf_has_revolute_joints_with_the_limits():
    robot = ET.fromstring(chain_urdf([100.0] * 3, joint_limits=[-1.0, 1.0, -2.0, 2.0, -3.0, 3.0]))
    joints = [j for j in robot.iter('joint') if j.get('name', '').startswith('joint_')]
    assert [j.get('type') for j in joints] == ['revolute'] * 3
    assert [(float(j.find('limit').get('lower')), float(j.find('limit').get('upper')))
            for j in joints] == [(-1.0, 1.0), (-2.0, 2.0), (-3.0, 3.0)]
    free = ET.fromstring(chain_urdf([100.0] * 3))
    assert {j.get('type') for j in free.iter('joint') if j.get('name').startswith('joint_')} \
        == {'continuous'}


@pytest.mark.parametrize('exact', [True, False])
def test_the_world_clamps_a_command_past_a_limit_and_says_which(exact):
    with ChainWorld([100.0] * 3, initial=[0.0, 0.9, 0.0], joint_limits=[-1.0, 1.0]) as world:
        step = world.step_exact if exact else world.step_velocity
        for _ in range(50):  # joint 2 commanded outward at 2 rad/s for 0.5 s
            step([0.1, 2.0, -0.1], 0.01)
            assert outside(world.measured()[0], *world.limits, tol=1e-9).size == 0
        assert world.limited.tolist() == [False, True, False]
        assert world.measured()[0][1] == pytest.approx(1.0, abs=1e-6)
        step([0.0, -1.0, 0.0], 0.01)  # back in: not clamped
        assert not world.limited.any()


def test_a_module_saturates_its_own_command_at_its_limit_and_says_so_once():
    chain = Chain([100.0] * 3)
    limits = limits_of([-1.0, 1.0], 3)
    module = module_protocol(chain, 3, topology='global', law=Law(), realtime=False, dt=0.01,
                             gain=1.0, command_timeout=ns(0.25), join_timeout=ns(10.0),
                             delay_margin=0.0, limits=limits)
    module.on_goal([150.0, 50.0], 0, 0)
    theta = [0.0, 0.0, 0.999]  # joint 3 just short of its upper limit, the goal to its right
    decisions = module.on_chain_state(0, theta, 0, 0)
    [answer] = [d for d in decisions if type(d).__name__ == 'Answer']
    unlimited = mdc_field(chain, np.array(theta), np.array([150.0, 50.0]), 1.0)[2]
    assert unlimited > 0.1 and answer.commands[0] == pytest.approx((1.0 - 0.999) / 0.01)
    assert [d.text for d in decisions if isinstance(d, Log)] == [
        'joint_3 at its limit: command saturated (a period of it keeps the joint within '
        'joint_limits; said once)']
    again = module.on_chain_state(ns(0.01), [0.0, 0.0, 1.0], 0, 0)
    assert not any(isinstance(d, Log) for d in again)  # said once
    assert [d for d in again if type(d).__name__ == 'Answer'][0].commands == (0.0,)


def test_the_physics_says_each_clamped_joint_once_and_counts_every_clamp():
    physics = Physics(Lockstep(3, ns(0.25), ns(10.0), ns(30.0), ns(0.005), 0), 10.0,
                      Chain([100.0] * 3), (0.0, 100.0))
    [said] = physics.on_limited([1])
    assert said.text == ('joint_2 held at its joint limit at state 0: the command of module_2 '
                         'would drive it past; clamped (said once)')
    assert physics.on_limited([1]) == [] and physics.limit_holds == 2
    assert dict(physics.report().values)['limit_holds'] == 2
    assert physics.summary(ns(1.0), 10, 0.0).endswith(', limit holds 2')


def eq1_saturated(chain, theta, goal, dt, lower, upper, steps):
    """Eq. 1 with each module's saturation, ``steps`` steps (the core's rule, by hand)."""
    path = [theta]
    for _ in range(steps):
        theta = theta + dt * saturate(theta, mdc_field(chain, theta, goal, 1.0), dt, lower,
                                      upper)
        path.append(theta)
    return np.array(path)


@pytest.mark.ros
def test_a_lockstep_arm_with_limits_stays_within_them_and_is_eq1_saturated(tmp_path):
    # three modules, +-100 deg: eq. 1 alone ends joint 3 at 134.98 deg; within the limits the
    # arm reaches the goal with joint 3 held at 100 deg (3204 steps of eq. 1 saturated)
    launch = Launch(tmp_path, free_domain_id(), '--joint-limits', -100, 100, '--k-null', 0,
                    '--record', tmp_path / 'run.csv', '--duration', 120)
    try:
        assert launch.wait(150) == 0, launch.stderr()[-3000:]
    finally:
        launch.stop()
    out = launch.stdout()
    assert 'mdc-launch: goal reached (lockstep, 3 modules' in out, out
    t, theta, _ = read_record(tmp_path / 'run.csv', 3)
    limit = np.radians(100.0)
    assert np.abs(theta).max() <= limit + 1e-12
    assert theta[-1, 2] == pytest.approx(limit, abs=1e-12)
    steps = np.rint(t / 0.01).astype(int)
    chain = Chain([100.0] * 3)
    reference = eq1_saturated(chain, np.radians([-1.0, 0.0, 0.0]), np.array([0.0, 100.0]),
                              0.01, np.full(3, -limit), np.full(3, limit), steps.max())
    assert np.abs(theta - reference[steps]).max() <= 1e-9
    physics = launch.log('physics')
    assert 'held at its joint limit' not in physics, physics  # the modules saturate themselves
    assert 'joint_3 at its limit: command saturated' in launch.log('module_3')
