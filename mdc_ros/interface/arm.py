"""The arm's configuration: what the physics (the hardware) says the arm is, and the check of a
module's own parameters against it.

The physics publishes the values of ``SHOWN`` on ``/mdc/arm`` (``ARM_TOPIC``, a std_msgs/String
holding a JSON object, latched), beside the URDF on ``/robot_description``. A module started
without ``n_modules`` or ``lengths`` (``NEEDED``) waits for it and takes every value of
``SHOWN`` it was not given, so that ``ros2 run mdc_ros module_node --ros-args -r
__node:=module_3 -r __ns:=/mdc -p index:=3`` is all a restart needs. A module whose own value of
one of ``MUST_AGREE`` differs from the arm's is refused by name (``contradictions``); it says
those values in its status too (``protocol.lifecycle.ARM_KEY``), and the physics applies no
answer of a module whose values differ (``protocol.physics.Physics.on_lifecycle``). Values not
in ``MUST_AGREE`` (a gain, a timeout) may differ per module, as config/mdc.yaml allows.
"""

import json

from .params import TABLE, ConfigError, check

ARM_TOPIC = 'arm'
MUST_AGREE = ('n_modules', 'dof_per_module', 'lengths', 'mode', 'topology', 'dt', 'law')
"""What every module must share with the arm: its kinematics, its loop and the law the monitor
analyses."""
SHOWN = MUST_AGREE + ('gain', 'command_timeout', 'goal_tolerance', 'join_timeout',
                      'delay_margin', 'ki', 'windup', 'kd', 'tau', 'boost_floor', 'boost_near',
                      'joint_limits', 'k_null', 'obstacles')
"""What the physics publishes: ``MUST_AGREE`` and the values a module takes from it when it was
not given them."""
NEEDED = ('n_modules', 'lengths')
"""A module given both configures at once (and checks the arm when it comes); given fewer, it
waits for the arm."""


def arm_text(config, names=SHOWN):
    """The JSON object of the values ``names`` of the checked ``config``, as ``/mdc/arm`` and a
    module's status carry it (floats exact: JSON writes their repr)."""
    return json.dumps({name: getattr(config, name) for name in names}, separators=(', ', ': '))


def arm_values(text, names=MUST_AGREE):
    """The values of ``text`` (``arm_text``), checked by the parameter table's rules; every name
    of ``names`` must be there. Raises ``ConfigError`` naming what is wrong."""
    try:
        values = json.loads(text)
    except ValueError as error:
        raise ConfigError(f'the arm configuration is not JSON: {error}') from None
    if not isinstance(values, dict):
        raise ConfigError(f'the arm configuration must be a JSON object, got {text!r}')
    missing = [name for name in names if name not in values]
    if missing:
        raise ConfigError(f'the arm configuration has no {", ".join(missing)}: {text!r}')
    return vars(check({name: value for name, value in values.items() if name in TABLE}))


def contradictions(own, arm, names=MUST_AGREE):
    """``'name own (the arm: its)'`` for each of ``names`` that ``own`` and ``arm`` (``{name:
    checked value}``) both have with different values."""
    return [f'{name} {_shown(own[name])} (the arm: {_shown(arm[name])})' for name in names
            if name in own and name in arm and own[name] != arm[name]]


def _shown(value):
    return str(value) if isinstance(value, str) else repr(value)
