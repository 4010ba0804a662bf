"""The parameter table (``mdc_ros.interface.params``) on a node: declared with descriptors,
checked at startup, and followed at run time.

A node declares its rows with ``declare`` (so ``ros2 param describe`` explains them and rclpy
refuses a scalar out of range), which then runs the table's ``check``; a bad value raises
``ConfigError``, which ``executors.run_nodes`` turns into a message on stderr and exit code 2.
At run time the parameters in the node's ``*_DYNAMIC`` set take effect at once (``follow``:
validated by the same ``check``, applied by the node, logged); every other one is declared
read-only, so ``ros2 param set`` refuses it ("Trying to set a read-only parameter").
"""

import array

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.parameter import Parameter

from ..interface.params import TABLE, ConfigError, check


def descriptor(param, dynamic=False):
    """The ``ParameterDescriptor`` of table row ``param``; read-only unless ``dynamic``."""
    when = 'changes take effect at once' if dynamic else 'read-only: fixed at start-up'
    described = ParameterDescriptor(
        name=param.name, description=f'{param.description} ({when})',
        additional_constraints=param.range_text(), read_only=not dynamic,
    )
    if param.low is not None and not param.is_array:
        if param.is_float:
            described.floating_point_range = [
                FloatingPointRange(from_value=float(param.low), to_value=float(param.high))
            ]
        else:
            described.integer_range = [
                IntegerRange(from_value=int(param.low), to_value=int(param.high), step=1)
            ]
    return described


def declare(node, names, dynamic=(), checked=True, defaults=None):
    """Declare ``names`` on ``node`` from the table and return their checked values (or, not
    ``checked``, the values as declared, a dict, for the caller to ``check``); those not in
    ``dynamic`` are read-only (see ``follow`` for the others). ``defaults`` (``{name:
    value}``) replace the table's defaults (a module takes the arm's: ``interface.arm``); a value
    the node was given still wins."""
    values, defaults = {}, defaults or {}
    for name in names:
        param = TABLE[name]
        default = defaults.get(name, param.default)
        if param.is_array and not default:  # none: typed, so that a value given must fit it
            default = Parameter.Type.DOUBLE_ARRAY if param.is_float else (
                Parameter.Type.INTEGER_ARRAY)
        try:
            parameter = node.declare_parameter(name, default, descriptor(param, name in dynamic))
        except InvalidParameterTypeException as error:
            raise ConfigError(
                f'{name} must be a {param.type_name} (write 1.0, not 1, for a double): {error}'
            ) from None
        except InvalidParameterValueException:
            raise ConfigError(
                f'{name} must be {param.range_text()}, got {_override(node, name)!r}'
            ) from None
        except ParameterException as error:
            raise ConfigError(f'{name}: {error}') from None
        values[name] = [] if parameter.value is None and param.is_array else parameter.value
    return check(values) if checked else values


def follow(node, config, apply=None, refuse=None, context=None):
    """Keep ``config`` (from ``declare``) in step with the node's writable parameters.

    A change is checked as at start-up (``check``, with every other value as it is, or as
    ``context()`` says it is now: ``{name: value}``, the physics' goal and angles), then
    ``refuse(name, value)`` may still refuse it with a reason (a change this node cannot make in
    its mode, say); a refused change leaves everything as it was and the caller gets the reason.
    An accepted one is written into ``config``, logged, and ``apply(names)`` is called with the
    names changed, for what the node derived from them (a period, a timeout in a protocol).
    """
    def validate(parameters):
        values = {p.name: _plain(p.value) for p in parameters}
        now = context() if context is not None else {}
        try:
            check({**vars(config), **now, **values})
        except ConfigError as error:
            return SetParametersResult(successful=False, reason=str(error))
        for name, value in values.items():
            reason = refuse(name, value) if refuse is not None else None
            if reason:
                return SetParametersResult(successful=False, reason=f'{name}: {reason}')
        return SetParametersResult(successful=True)

    def update(parameters):
        checked = check({p.name: _plain(p.value) for p in parameters if p.name in TABLE})
        changed = []
        for name, value in vars(checked).items():
            old = getattr(config, name)
            if value != old:
                setattr(config, name, value)
                changed.append(name)
                node.get_logger().info(f'parameter {name}: {old!r} -> {value!r}, in effect now')
        if changed and apply is not None:
            apply(changed)

    node.add_on_set_parameters_callback(validate)
    node.add_post_set_parameters_callback(update)


def _plain(value):
    """A parameter's value as the table's checks read it: a list for an array (rclpy hands a
    double array set at run time over as an ``array.array``)."""
    return value.tolist() if isinstance(value, array.array) else value


def _override(node, name):
    override = node._parameter_overrides.get(name)  # the refused value, for the message
    return None if override is None else override.value
