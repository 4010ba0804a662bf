"""A module's fit to the arm's configuration (``protocol.arm_fit.ArmFit``): waiting for the arm
and taking its values, configuring at once, refusing a module that contradicts it, at start and
mid-run, in a process of its own and in a container. No ROS: ``declare`` stands in for the
node's declaration of its parameters."""

import pytest

from mdc_ros.interface import params
from mdc_ros.interface.arm import SHOWN, arm_text, arm_values
from mdc_ros.interface.params import MODULE, TABLE, ConfigError
from mdc_ros.protocol import Log, Severity
from mdc_ros.protocol.arm_fit import (
    WAITING,
    ArmFit,
    Configure,
    Configured,
    Fit,
    Refuse,
    Unconfigure,
    Wait,
)

ARM_LENGTHS = [110.0, 100.0, 90.0, 80.0]
ADVICE = ("this module does not fit the arm (/mdc/arm); start it with the arm's values, or "
          'without n_modules and lengths to take them all')
UNTIL = '; configure fails until the node is started with parameters that pass'


def arm(**changed):
    """The text the physics publishes on /mdc/arm for a 4-module realtime arm."""
    values = {**params.defaults(), 'n_modules': 4, 'lengths': ARM_LENGTHS,
              'initial': [0.1] * 4, 'mode': 'realtime', 'gain': 2.0, **changed}
    return arm_text(params.check(values), SHOWN)


def declare(given, configure):
    """What ``nodes.params.declare`` returns unchecked: what was given wins, then the
    ``Configure``'s defaults, then the table's."""
    defaults = configure.defaults or {}
    values = {}
    for name in MODULE:
        value = given[name] if name in given else defaults.get(name, TABLE[name].default)
        values[name] = [] if TABLE[name].is_array and not value else value
    return values


def configure(fit, given, decisions):
    """Carry out ``[Configure]``: the decisions ``declared`` returns."""
    [configure] = decisions
    assert isinstance(configure, Configure)
    return fit.declared(declare(given, configure))


def refusal(fit_index, reason, exit_code):
    return [Log(Severity.ERROR, f'{reason}{UNTIL}'), Refuse(fit_index, reason, exit_code)]


def test_the_waiting_text_is_the_one_configure_fails_with():
    assert WAITING == ("waiting for the arm's configuration on /mdc/arm (started without "
                       'n_modules or lengths: it takes what it was not given from there)')


def test_a_module_given_its_index_alone_waits_then_takes_the_arms_values():
    given = {'index': 2, 'command_timeout': 0.5}
    fit = ArmFit(given)
    assert fit.start() == [Wait(2, WAITING), Log(Severity.INFO, WAITING)]
    assert fit.state is Fit.WAITING
    # an arm it cannot read: said, and it waits on
    [said] = fit.on_arm('not json')
    assert said.level is Severity.ERROR
    assert said.text.startswith('arm: the arm configuration is not JSON: ')
    assert said.text.endswith('; still waiting for one to use')
    [said] = fit.on_arm('{"n_modules": 4}')
    assert said == Log(Severity.ERROR, 'arm: the arm configuration has no dof_per_module, '
                                       'lengths, mode, topology, dt, law, gain, command_timeout, '
                                       'goal_tolerance, join_timeout, delay_margin, ki, windup, '
                                       'kd, tau, boost_floor, boost_near, joint_limits, k_null, '
                                       "obstacles: '{\"n_modules\": 4}'; still waiting for one "
                                       'to use')
    assert fit.state is Fit.WAITING
    decisions = fit.on_arm(arm())
    assert decisions == [Configure(arm_values(arm(), SHOWN))]
    [configured] = configure(fit, given, decisions)
    assert isinstance(configured, Configured) and fit.state is Fit.CONFIGURED
    c = configured.config
    assert (c.n_modules, c.lengths, c.mode, c.gain) == (4, ARM_LENGTHS, params.Mode.REALTIME, 2.0)
    assert (c.index, c.command_timeout) == (2, 0.5)  # what it was given wins
    # configured: the same arm again, or one it cannot read, changes nothing
    assert fit.on_arm(arm()) == [] and fit.on_arm('not json') == []
    assert fit.on_arm(arm(gain=3.0, command_timeout=1.0)) == []  # may differ per module


def test_a_module_given_n_modules_and_lengths_configures_at_once():
    given = {'index': 1, 'n_modules': 4, 'lengths': ARM_LENGTHS, 'mode': 'realtime'}
    fit = ArmFit(given)
    decisions = fit.start()
    assert decisions == [Configure(None)]  # the table's defaults: no arm to wait for
    [configured] = configure(fit, given, decisions)
    assert configured.config.lengths == ARM_LENGTHS and fit.state is Fit.CONFIGURED
    assert fit.on_arm(arm()) == []  # it fits


@pytest.mark.parametrize('in_container, autostart, exit_code', [
    (False, True, 2),  # a process of its own ends
    (True, True, None),  # a container keeps running, the module refused in it
    (False, False, None),  # stays up, unconfigured
])
def test_an_arm_that_contradicts_a_configured_module_refuses_it_mid_run(in_container, autostart,
                                                                        exit_code):
    given = {'index': 3, 'n_modules': 4, 'lengths': ARM_LENGTHS, 'mode': 'realtime',
             'autostart': autostart}
    fit = ArmFit(given, in_container=in_container)
    configure(fit, given, fit.start())
    decisions = fit.on_arm(arm(n_modules=3, lengths=ARM_LENGTHS[:3], initial=[0.1] * 3))
    reason = (f'configuration refused: n_modules 4 (the arm: 3); lengths {ARM_LENGTHS} (the '
              f'arm: {ARM_LENGTHS[:3]}): {ADVICE}')
    assert decisions == [Unconfigure(), *refusal(3, reason, exit_code)]
    assert fit.state is Fit.REFUSED
    assert fit.on_arm(arm()) == [] and fit.on_arm('not json') == []  # refused for good


def test_a_value_left_at_its_default_is_checked_against_a_later_arm_too():
    given = {'index': 1, 'n_modules': 4, 'lengths': ARM_LENGTHS}  # mode: the table's, lockstep
    fit = ArmFit(given)
    configure(fit, given, fit.start())
    [_, _, refused] = fit.on_arm(arm())
    assert refused.reason == f'configuration refused: mode lockstep (the arm: realtime): {ADVICE}'


@pytest.mark.parametrize('autostart, exit_code', [(True, 2), (False, None)])
def test_a_waiting_module_whose_own_values_contradict_the_arm_is_refused_by_name(autostart,
                                                                                 exit_code):
    given = {'index': 2, 'mode': 'lockstep', 'dt': 0.02, 'gain': 5.0, 'autostart': autostart}
    fit = ArmFit(given)
    fit.start()
    decisions = configure(fit, given, fit.on_arm(arm()))
    reason = (f'configuration refused: mode lockstep (the arm: realtime); dt 0.02 (the arm: '
              f'0.01): {ADVICE}')  # its gain of its own is allowed
    assert decisions == refusal(2, reason, exit_code)
    assert fit.state is Fit.REFUSED and fit.on_arm(arm()) == []


def test_a_module_in_a_container_never_waits_and_is_never_ended():
    # a container hosts modules configured at once (it reads the arm for them): never waiting
    given = {'index': 2}
    fit = ArmFit(given, in_container=True)
    assert fit.start() == [Configure(None)]
    [configured] = configure(fit, given, [Configure(None)])
    assert configured.config.n_modules == TABLE['n_modules'].default
    [_, _, refused] = fit.on_arm(arm())
    assert refused.exit_code is None and refused.index == 2


def test_values_given_that_fail_on_their_own_end_the_start_or_are_refused():
    given = {'index': 2, 'gain': -1.0}
    with pytest.raises(ConfigError, match='gain must be'):
        ArmFit(given).start()  # exit code 2 at start, as any bad parameter
    fit = ArmFit({**given, 'autostart': False})
    [said, refused] = fit.start()
    assert refused.reason.startswith('configuration refused: gain must be') and refused.index == 2
    assert said == Log(Severity.ERROR, f'{refused.reason}{UNTIL}') and refused.exit_code is None
    assert fit.state is Fit.REFUSED and fit.on_arm(arm()) == []


def test_a_module_configured_at_once_with_a_bad_value_ends_the_start_or_is_refused():
    given = {'index': 5, 'n_modules': 3, 'lengths': [100.0] * 3}
    with pytest.raises(ConfigError, match='index must be in 1..n_modules = 3, got 5'):
        configure(ArmFit(given), given, [Configure(None)])
    given['autostart'] = False
    fit = ArmFit(given)
    decisions = configure(fit, given, fit.start())
    reason = 'configuration refused: index must be in 1..n_modules = 3, got 5'
    assert decisions == refusal(5, reason, None)


def test_a_value_that_passes_alone_but_not_with_the_arms_is_refused():
    # index 6 passes on its own; with the arm's four modules it does not
    given = {'index': 6}
    fit = ArmFit(given)
    assert fit.start()[0] == Wait(6, WAITING)
    decisions = configure(fit, given, fit.on_arm(arm()))
    reason = 'configuration refused: index must be in 1..n_modules = 4, got 6'
    assert decisions == refusal(6, reason, 2)
