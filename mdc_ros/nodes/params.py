"""The parameter table of every node, declared with descriptors and checked at startup.

One row per parameter: name, default, unit and description, and the accepted range. Nodes
declare their rows with ``declare`` (so ``ros2 param describe`` explains them and rclpy refuses
a scalar out of range); ``check`` then applies what a descriptor cannot say (array lengths,
element ranges, choices, agreement between parameters). The launcher runs the same ``check``
before starting anything. A bad value raises ``ConfigError`` naming the parameter, the value and
what was expected; ``run`` turns it into a message on stderr and exit code 2.

At run time a node's parameters tell the truth: those in its ``*_DYNAMIC`` set take effect at
once (``follow``: validated by the same ``check``, applied by the node, logged), every other one
is declared read-only, so ``ros2 param set`` refuses it ("Trying to set a read-only parameter").

Units: lengths and positions in the chain unit (mm for the paper's arm; the PyBullet world scales
them by ``length_scale`` to metres), angles in rad, rates in Hz, times in s.
"""

import ctypes
import math
import os
import signal
import sys
from dataclasses import dataclass
from types import SimpleNamespace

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

from ..core import Chain, SpatialChain
from ..core.laws import LAWS, Law

EXIT_BAD_CONFIG = 2
PARENT_ENV = 'MDC_LAUNCHER_PID'
"""Set by the launcher: the child dies with that process (``PR_SET_PDEATHSIG``)."""
PR_SET_PDEATHSIG = 1
MODES = ('lockstep', 'realtime')
TOPOLOGIES = ('neighbour', 'global')
MAX_MODULES = 128


class ConfigError(ValueError):
    """A parameter value the runtime refuses; the message names it and says what was expected."""


@dataclass(frozen=True)
class Param:
    """One row of the table: ``low``/``high`` bound a scalar or every element of an array."""

    name: str
    default: object
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple = ()

    @property
    def is_array(self):
        return isinstance(self.default, list)

    @property
    def is_float(self):
        element = self.default[0] if self.is_array else self.default
        return isinstance(element, float)

    def range_text(self):
        if self.choices:
            return 'one of ' + ', '.join(self.choices)
        if self.low is None:
            return ''
        each = 'entries ' if self.is_array else ''
        return f'{each}in [{self.low:g}, {self.high:g}]'

    def descriptor(self, dynamic=False):
        when = 'changes take effect at once' if dynamic else 'read-only: fixed at start-up'
        descriptor = ParameterDescriptor(
            name=self.name, description=f'{self.description} ({when})',
            additional_constraints=self.range_text(), read_only=not dynamic,
        )
        if self.low is not None and not self.is_array:
            if self.is_float:
                descriptor.floating_point_range = [
                    FloatingPointRange(from_value=float(self.low), to_value=float(self.high))
                ]
            else:
                descriptor.integer_range = [
                    IntegerRange(from_value=int(self.low), to_value=int(self.high), step=1)
                ]
        return descriptor


_PAPER_START = [math.radians(-1.0), 0.0, 0.0]
_LAW = Law()  # the laws' tuned defaults

TABLE = {
    p.name: p
    for p in (
        # shared by every node (the /** section of config/mdc.yaml)
        Param('n_modules', 3, 'number of modules n, one module node each', 1, MAX_MODULES),
        Param('lengths', [100.0, 100.0, 100.0], 'link lengths, chain unit (mm), n entries',
              1e-9, 1e9),
        Param('gain', 1.0, "the paper's gain r, 1/s: command = gain * view error", 1e-6, 1e3),
        Param('dt', 0.01, 'control period, s (the lockstep step of eq. 1)', 1e-4, 1.0),
        Param('mode', 'lockstep', 'lockstep (eq. 1 exactly) or realtime (free running)',
              choices=MODES),
        Param('command_timeout', 0.25, 'a joint whose command is older than this is braked, s',
              1e-3, 60.0),
        Param('goal_tolerance', 1e-3, 'goal reached when the effector is this close, chain unit',
              0.0, 1e9),
        Param('dof_per_module', 1, 'joints per module: 1 (the planar arm, joint_<i>) or 2 (a '
              'yaw and a pitch, joint_<i>_yaw and joint_<i>_pitch: the spatial arm, '
              'docs/spatial.md; law p, gravity off)', 1, 2),
        Param('topology', 'neighbour', 'neighbour: a module reads its own joint and its '
              "neighbours' relays; global: every module reads /joint_states",
              choices=TOPOLOGIES),
        # the module law (modules and monitor; docs/laws.md)
        Param('law', 'p', "the module's law: p (the paper's proportional law), pi, pid, or "
              'boost (p with the alignment boost near the goal)', choices=LAWS),
        Param('ki', _LAW.ki, 'pi, pid: integral gain, 1/s (relative to gain)', 0.0, 1e3),
        Param('windup', _LAW.windup, 'pi, pid: the integral term ki z is kept within +- this, '
              'rad/s (anti-windup)', 1e-9, 1e9),
        Param('kd', _LAW.kd, 'pid: derivative gain, s', 0.0, 1e3),
        Param('tau', _LAW.tau, "pid: time constant of the derivative's filter, s", 1e-4, 1e3),
        Param('boost_floor', _LAW.floor, 'boost: the smallest eigenvalue of the alignment '
              'matrix S the loop is let to see', 1e-6, 0.5),
        Param('boost_near', _LAW.near, 'boost: the gate, distance to the goal as a share of the '
              'reach (full boost within it, none beyond twice it)', 1e-6, 1e3),
        # module
        Param('index', 1, 'which module this node is, 1-based from the base', 1, MAX_MODULES),
        # physics
        Param('initial', list(_PAPER_START), 'initial joint angles, rad, n * dof_per_module '
              'entries (spatial: yaw_1, pitch_1, yaw_2, ...)',
              -1e3, 1e3),
        Param('goal', [0.0, 100.0], 'initial goal (x, y) in base_link, chain unit; the spatial '
              'arm also takes (x, y, z)', -1e9, 1e9),
        Param('state_rate', 100.0, 'realtime: physics step and /joint_states rate, Hz',
              1.0, 2000.0),
        Param('min_state_rate', 10.0, 'realtime backpressure: when the modules cannot answer '
              'every state, the physics slows its state rate down to what they answer, never '
              'below this, Hz (at or above state_rate: no backpressure)', 1.0, 2000.0),
        Param('delay_margin', 0.5, 'realtime: each module bounds its gain so that the loop is '
              'stable at the age of its view, with this share of the closed-form limit '
              "(core.delay.delay_safe_gain; 0: off, the paper's law at any age)", 0.0, 1.0),
        Param('relay_hold', 0.0, 'fault injection (neighbour topology): hold each relay value '
              'this long before sending it, as a slow bus or a module that holds its relays '
              'would, s (0: off)', 0.0, 10.0),
        Param('substeps', 1, 'engine steps per physics step (docs/benchmarks.md, "engine")',
              1, 100),
        Param('max_joint_speed', 10.0, 'commands are clamped to +- this, rad/s', 1e-3, 1e3),
        Param('max_joint_force', 10.0, 'motor and brake torque limit, N m', 1e-6, 1e6),
        Param('link_mass', 0.1, 'mass of every link, kg', 1e-6, 1e3),
        Param('length_scale', 0.001, 'metres per chain unit in the PyBullet world, m',
              1e-9, 1e3),
        Param('gravity', 9.81, 'gravity along -z (the joint axes), m/s^2; the spatial arm '
              '(dof_per_module 2) runs with gravity off, without reading it', 0.0, 100.0),
        Param('gui', False, 'open the PyBullet GUI instead of the headless engine'),
        Param('startup_timeout', 30.0, 'lockstep: wait this long for every module, s',
              0.0, 3600.0),
        Param('join_timeout', 10.0, 'lockstep: a module not heard from since the physics '
              'started may take this long to answer its first state before its joint is '
              'braked, s', 1e-3, 3600.0),
        Param('wait_for', '', 'lockstep: comma-separated names of nodes (besides the modules) '
              'whose /joint_states subscription must be matched before state 0'),
        Param('marker_rate', 10.0, 'rate of /mdc/markers, Hz of (sim) time', 0.1, 1000.0),
        Param('joint_state_topics', True, "neighbour: publish each joint's state on "
              'module_<i>/joint_state (false when one container hands every module its joint '
              'from /joint_states; the container node must then be in wait_for)'),
        # monitor
        Param('classify_tol', 1e-3, 'a mode is marginal when |re| <= this * gain, and '
              'oscillatory when |im| > this * gain', 0.0, 1.0),
        Param('motion_tol', 1e-3, 'a mode moves the effector when |J v| / ||J|| > this',
              0.0, 1.0),
        Param('analysis_rate', 20.0, 'realtime: analyse the newest state at most this often, Hz '
              '(0: every state; lockstep analyses every state)', 0.0, 1000.0),
        # recorder
        Param('bag', '', 'output directory of the rosbag2 recording (MCAP storage); it must '
              'not exist or be empty'),
    )
}

SHARED = ('n_modules', 'dof_per_module', 'lengths', 'gain', 'dt', 'mode', 'command_timeout',
          'goal_tolerance')
LAW = ('law', 'ki', 'windup', 'kd', 'tau', 'boost_floor', 'boost_near')
MODULE = SHARED + LAW + ('index', 'topology', 'join_timeout', 'delay_margin', 'relay_hold')
PHYSICS = SHARED + ('topology',
    'initial', 'goal', 'state_rate', 'min_state_rate', 'substeps', 'max_joint_speed',
    'max_joint_force', 'link_mass', 'length_scale', 'gravity', 'gui', 'startup_timeout',
    'join_timeout', 'marker_rate', 'wait_for', 'joint_state_topics',
)
MONITOR = SHARED + LAW + ('classify_tol', 'motion_tol', 'analysis_rate')
RECORDER = SHARED + ('bag',)
MODULE_DYNAMIC = ('gain', 'command_timeout', 'delay_margin', 'relay_hold')
PHYSICS_DYNAMIC = ('command_timeout', 'join_timeout', 'max_joint_speed', 'state_rate',
                   'min_state_rate', 'marker_rate')
MONITOR_DYNAMIC = ('gain', 'goal_tolerance', 'classify_tol', 'motion_tol', 'analysis_rate')


def defaults():
    """Every parameter's default, ``{name: value}``."""
    return {name: p.default for name, p in TABLE.items()}


def _type_name(param):
    kind = 'double' if param.is_float else type(param.default).__name__
    if isinstance(param.default, bool):
        kind = 'bool'
    elif isinstance(param.default, str):
        kind = 'string'
    return f'{kind} array' if param.is_array else kind


def _check_one(param, value):
    if param.choices:
        if value not in param.choices:
            raise ConfigError(f'{param.name} must be {param.range_text()}, got {value!r}')
        return value
    if isinstance(param.default, bool | str):
        if type(value) is not type(param.default):
            raise ConfigError(f'{param.name} must be a {_type_name(param)}, got {value!r}')
        return value
    values = list(value) if param.is_array else [value]
    if param.is_array and not isinstance(value, list | tuple):
        raise ConfigError(f'{param.name} must be a {_type_name(param)}, got {value!r}')
    for v in values:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ConfigError(f'{param.name} must be a {_type_name(param)}, got {value!r}')
        if not math.isfinite(v) or (param.low is not None and not param.low <= v <= param.high):
            verb = 'must have' if param.is_array else 'must be'
            raise ConfigError(f'{param.name} {verb} {param.range_text()}, got {value!r}')
    if not param.is_float and any(int(v) != v for v in values):
        raise ConfigError(f'{param.name} must be an integer, got {value!r}')
    cast = float if param.is_float else int
    return [cast(v) for v in values] if param.is_array else cast(values[0])


def check(values):
    """Check ``{name: value}`` against the table and against each other; return a namespace.

    Raises
    ------
    ConfigError
        With a message naming the bad parameter, its value and what was expected.
    """
    checked = {name: _check_one(TABLE[name], value) for name, value in values.items()}
    n = checked.get('n_modules')
    dof = checked.get('dof_per_module', 1)
    if n is not None:
        if 'lengths' in checked and len(checked['lengths']) != n:
            raise ConfigError(f'lengths must have n_modules = {n} entries, got '
                              f'{len(checked["lengths"])}: {checked["lengths"]}')
        if 'initial' in checked and len(checked['initial']) != n * dof:
            joints = f'n_modules = {n}' if dof == 1 else f'2 n_modules = {2 * n} (yaw, pitch)'
            raise ConfigError(f'initial must have {joints} entries, got '
                              f'{len(checked["initial"])}: {checked["initial"]}')
        if 'index' in checked and checked['index'] > n:
            raise ConfigError(f'index must be in 1..n_modules = {n}, got {checked["index"]}')
    if 'goal' in checked and len(checked['goal']) not in ((2,) if dof == 1 else (2, 3)):
        raise ConfigError(f'goal must be (x, y), 2 entries, got {checked["goal"]}' if dof == 1
                          else f'goal must be (x, y) or (x, y, z), got {checked["goal"]}')
    if dof == 2:
        spatial_refusals(checked)
    if checked.get('law') == 'boost' and checked.get('topology') == 'neighbour':
        raise ConfigError("law boost needs the chain's alignment matrix, which the neighbour "
                          'relay does not carry yet (core.relay.alignment_relay is its design): '
                          'run it with topology global (docs/laws.md)')
    return SimpleNamespace(**checked)


def spatial_refusals(checked):
    """What the spatial arm (dof_per_module 2) does not run yet, refused by name."""
    if checked.get('law', 'p') != 'p':
        raise ConfigError(f'dof_per_module 2 (the spatial arm) runs law p, got law '
                          f'{checked["law"]} (the laws of docs/laws.md are planar)')


def chain_of(config):
    """The core chain a checked config describes: ``core.Chain`` (planar) or
    ``core.SpatialChain`` (dof_per_module 2)."""
    return (Chain if getattr(config, 'dof_per_module', 1) == 1 else SpatialChain)(config.lengths)


def goal_vector(config, goal=None):
    """``goal`` (default the config's) as the chain's point: (x, y) planar, (x, y, z) spatial
    (a 2-entry goal at z = 0)."""
    goal = list(config.goal if goal is None else goal)
    if getattr(config, 'dof_per_module', 1) == 2 and len(goal) == 2:
        goal.append(0.0)
    return goal


def law_of(config):
    """The ``core.laws.Law`` a checked config names, with its parameters."""
    return Law(config.law, ki=config.ki, windup=config.windup, kd=config.kd, tau=config.tau,
               floor=config.boost_floor, near=config.boost_near)


def declare(node, names, dynamic=()):
    """Declare ``names`` on ``node`` from the table and return their checked values; those not
    in ``dynamic`` are read-only (see ``follow`` for the others)."""
    values = {}
    for name in names:
        param = TABLE[name]
        try:
            parameter = node.declare_parameter(name, param.default,
                                               param.descriptor(name in dynamic))
        except InvalidParameterTypeException as error:
            raise ConfigError(
                f'{name} must be a {_type_name(param)} (write 1.0, not 1, for a double): {error}'
            ) from None
        except InvalidParameterValueException:
            raise ConfigError(
                f'{name} must be {param.range_text()}, got {_override(node, name)!r}'
            ) from None
        except ParameterException as error:
            raise ConfigError(f'{name}: {error}') from None
        values[name] = parameter.value
    return check(values)


def follow(node, config, apply=None, refuse=None):
    """Keep ``config`` (from ``declare``) in step with the node's writable parameters.

    A change is checked as at start-up (``check``, with every other value as it is), then
    ``refuse(name, value)`` may still refuse it with a reason (a change this node cannot make in
    its mode, say); a refused change leaves everything as it was and the caller gets the reason.
    An accepted one is written into ``config``, logged, and ``apply(names)`` is called with the
    names changed, for what the node derived from them (a period, a timeout in a protocol).
    """
    def validate(parameters):
        values = {p.name: p.value for p in parameters}
        try:
            check({**vars(config), **values})
        except ConfigError as error:
            return SetParametersResult(successful=False, reason=str(error))
        for name, value in values.items():
            reason = refuse(name, value) if refuse is not None else None
            if reason:
                return SetParametersResult(successful=False, reason=f'{name}: {reason}')
        return SetParametersResult(successful=True)

    def update(parameters):
        checked = check({p.name: p.value for p in parameters if p.name in TABLE})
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


def _override(node, name):
    override = node._parameter_overrides.get(name)  # the refused value, for the message
    return None if override is None else override.value


def die_with_launcher():
    """When started by ``mdc-launch``, get SIGTERM if it dies, even by SIGKILL (Linux)."""
    parent = os.environ.get(PARENT_ENV)
    if not parent or not sys.platform.startswith('linux'):
        return
    libc = ctypes.CDLL('libc.so.6', use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    if os.getppid() != int(parent):  # the launcher died before prctl took effect
        sys.exit(1)
