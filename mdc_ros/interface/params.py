"""The parameter table of every node: name, default, help, unit and accepted range, and the
checks every side runs on a configuration.

Nodes declare their rows (``mdc_ros.nodes.params.declare``: so ``ros2 param describe`` explains
them and rclpy refuses a scalar out of range); ``check`` then applies what a descriptor cannot
say (array lengths, element ranges, choices, agreement between parameters, a start goal no
module can close: ``core.reach.goal_refusal``). The launcher runs the same ``check`` before
starting anything, and builds its options from the rows' ``flag``.
A bad value raises ``ConfigError`` naming the parameter, the value and what was expected.

Units: lengths and positions in the chain unit (mm for the paper's arm; the PyBullet world scales
them by ``length_scale`` to metres), angles in rad, rates in Hz, times in s.

``python -m mdc_ros.interface.params > config/mdc.yaml`` writes the shipped parameter file
(``yaml_text``).
"""

import enum
import math
import sys
import textwrap
from dataclasses import dataclass
from types import SimpleNamespace

from ..core import Chain, SpatialChain
from ..core.laws import LAWS, Law
from ..core.limits import limits_of, outside
from ..core.obstacles import obstacle_refusal, obstacles_of
from ..core.reach import goal_refusal
from .topics import DOF_PER_MODULE, NAMESPACE

MAX_MODULES = 128


class Mode(enum.StrEnum):
    LOCKSTEP = 'lockstep'
    """Eq. 1 exactly: the physics steps when every module answered the state."""
    REALTIME = 'realtime'
    """Free running: the physics steps at ``state_rate``, the modules answer what they can."""


class Topology(enum.StrEnum):
    NEIGHBOUR = 'neighbour'
    """A module reads its own joint and its neighbours' relays."""
    GLOBAL = 'global'
    """Every module reads /joint_states."""


MODES = tuple(Mode)
TOPOLOGIES = tuple(Topology)


class ConfigError(ValueError):
    """A parameter value the runtime refuses; the message names it and says what was expected."""


@dataclass(frozen=True)
class Flag:
    """The ``mdc-launch`` option that sets a parameter: ``--<name>``, given in ``unit`` (default
    the parameter's) and multiplied by ``scale`` into the parameter's unit."""

    name: str
    metavar: str | None = None
    unit: str = ''
    scale: float = 1.0
    choices: tuple = ()


@dataclass(frozen=True)
class Param:
    """One row of the table: ``low``/``high`` bound a scalar or every element of an array."""

    name: str
    default: object
    help: str
    unit: str = ''
    low: float | None = None
    high: float | None = None
    choices: tuple = ()
    flag: Flag | None = None
    element: type | None = None  # an array's element type when its default is empty (none)

    @property
    def is_array(self):
        return isinstance(self.default, list)

    @property
    def is_float(self):
        if self.is_array and not self.default:
            return self.element is float
        element = self.default[0] if self.is_array else self.default
        return isinstance(element, float)

    @property
    def description(self):
        """The help with the unit, as ``ros2 param describe`` and config/mdc.yaml show it."""
        return f'{self.help} [{self.unit}]' if self.unit else self.help

    @property
    def type_name(self):
        """The ROS parameter type: bool, integer, double, string, or an array of them."""
        if isinstance(self.default, bool):
            kind = 'bool'
        elif isinstance(self.default, str):
            kind = 'string'
        else:
            kind = 'double' if self.is_float else 'int'
        return f'{kind} array' if self.is_array else kind

    def range_text(self):
        if self.choices:
            return 'one of ' + ', '.join(self.choices)
        if self.low is None:
            return ''
        each = 'entries ' if self.is_array else ''
        return f'{each}in [{self.low:g}, {self.high:g}]'


_PAPER_START = [math.radians(-1.0), 0.0, 0.0]
_LAW = Law()  # the laws' tuned defaults
MM = 'chain unit (mm)'

TABLE = {
    p.name: p
    for p in (
        # shared by every node (the /** section of config/mdc.yaml)
        Param('n_modules', 3, 'number of modules n, one module node each', '', 1, MAX_MODULES,
              flag=Flag('modules')),
        Param('lengths', [100.0, 100.0, 100.0], 'link lengths, n entries', MM, 1e-9, 1e9,
              flag=Flag('lengths')),
        Param('gain', 1.0, "the paper's gain r: command = gain * view error", '1/s', 1e-6, 1e3,
              flag=Flag('gain')),
        Param('dt', 0.01, 'control period (the lockstep step of eq. 1)', 's', 1e-4, 1.0,
              flag=Flag('dt')),
        Param('mode', Mode.LOCKSTEP.value, 'lockstep (eq. 1 exactly) or realtime (free running)',
              choices=MODES, flag=Flag('mode')),
        Param('command_timeout', 0.25, 'a joint whose command is older than this is braked', 's',
              1e-3, 60.0, flag=Flag('command-timeout')),
        Param('goal_tolerance', 1e-3, 'goal reached when the effector is this close', MM,
              0.0, 1e9, flag=Flag('tolerance')),
        Param('dof_per_module', 1, 'joints per module: 1 (the planar arm, joint_<i>) or 2 (a '
              'yaw and a pitch, joint_<i>_yaw and joint_<i>_pitch: the spatial arm, '
              'docs/spatial.md; gravity off)', '', 1, 2,
              flag=Flag('dof-per-module', choices=DOF_PER_MODULE)),
        Param('topology', Topology.NEIGHBOUR.value, "neighbour: a module reads its own joint "
              "and its neighbours' relays; global: every module reads /joint_states",
              choices=TOPOLOGIES, flag=Flag('topology')),
        # the module law (modules and monitor; docs/laws.md)
        Param('law', 'p', "the module's law: p (the paper's proportional law), pi, pid, or "
              'boost (p with the alignment boost near the goal; in the neighbour topology its '
              'alignment sum S travels on two more relays)', choices=LAWS,
              flag=Flag('law')),
        Param('ki', _LAW.ki, 'pi, pid: integral gain (relative to gain)', '1/s', 0.0, 1e3),
        Param('windup', _LAW.windup, 'pi, pid: the integral term ki z is kept within +- this '
              '(anti-windup)', 'rad/s', 1e-9, 1e9),
        Param('kd', _LAW.kd, 'pid: derivative gain', 's', 0.0, 1e3),
        Param('tau', _LAW.tau, "pid: time constant of the derivative's filter", 's', 1e-4, 1e3),
        Param('boost_floor', _LAW.floor, 'boost: the smallest eigenvalue of the alignment '
              'matrix S the loop is let to see', '', 1e-6, 0.5),
        Param('boost_near', _LAW.near, 'boost: the gate, distance to the goal as a share of the '
              'reach (full boost within it, none beyond twice it)', '', 1e-6, 1e3),
        # module
        Param('index', 1, 'which module this node is, 1-based from the base', '', 1,
              MAX_MODULES),
        Param('autostart', True, 'take the lifecycle transitions configure and activate at '
              'start (false: the module waits, unconfigured, for `ros2 lifecycle set`)'),
        # physics
        Param('initial', list(_PAPER_START), 'initial joint angles, n * dof_per_module entries '
              '(spatial: yaw_1, pitch_1, yaw_2, ...)', 'rad', -1e3, 1e3,
              flag=Flag('initial', metavar='DEG', unit='deg', scale=math.pi / 180.0)),
        Param('goal', [0.0, 100.0], 'initial goal (x, y) in base_link; the spatial arm also '
              'takes (x, y, z)', MM, -1e9, 1e9, flag=Flag('goal', metavar='X Y [Z]')),
        Param('state_rate', 100.0, 'realtime: physics step and /joint_states rate', 'Hz',
              1.0, 2000.0, flag=Flag('state-rate')),
        Param('min_state_rate', 10.0, 'realtime backpressure: when the modules cannot answer '
              'every state, the physics slows its state rate down to what they answer, never '
              'below this (at or above state_rate: no backpressure)', 'Hz', 1.0, 2000.0),
        Param('delay_margin', 0.5, 'realtime: each module bounds its gain so that the loop is '
              'stable at the age of its view, with this share of the closed-form limit '
              "(core.delay.delay_safe_gain; 0: off, the paper's law at any age)", '', 0.0, 1.0),
        Param('relay_hold', 0.0, 'fault injection (neighbour topology): hold each relay value '
              'this long before sending it, as a slow bus or a module that holds its relays '
              'would (0: off)', 's', 0.0, 10.0),
        Param('joint_limits', [], 'joint limits, lower and upper: 2 entries (every joint '
              'alike) or 2 per joint (lower_1, upper_1, lower_2, ...); empty: none. No command '
              'drives a joint past them: each module saturates its own, the physics clamps '
              'what it is sent (and says so once), the URDF has them (core.limits)', 'rad',
              -1e3, 1e3, element=float,
              flag=Flag('joint-limits', metavar='DEG', unit='deg', scale=math.pi / 180.0)),
        Param('obstacles', [], 'obstacles, circles in the plane: 3 entries each (x, y, r: '
              'centre and radius in base_link); empty: none. The physics puts them in its world '
              'and counts every contact; the modules keep clear of them through the self-motion '
              '(k_null); the physics publishes the set on /mdc/obstacles, and takes a new one at '
              'run time (core.obstacles)', MM, -1e9, 1e9, element=float,
              flag=Flag('obstacles', metavar='X Y R')),
        Param('k_null', 2.0, "the secondary term's gain: each module adds k_null times its share "
              'of the joint-limit and clearance descent, projected into the self-motion '
              '(core.secondary; it acts only near a limit or an obstacle; 0: off, saturation '
              'only)', '1/s', 0.0, 1e3, flag=Flag('k-null')),
        Param('substeps', 1, 'engine steps per physics step (docs/benchmarks.md, "engine")', '',
              1, 100),
        Param('max_joint_speed', 10.0, 'commands are clamped to +- this', 'rad/s', 1e-3, 1e3),
        Param('max_joint_acceleration', 1000.0, "the joint servos' torque limit (also when "
              'braking): each motor can accelerate the inertia its joint carries, and its own '
              'rotor, at this (sim.servo)', 'rad/s^2', 1e-3, 1e7),
        Param('servo_time_constant', 0.001, "the joint servos' velocity-loop time constant "
              '(sim.servo)', 's', 1e-5, 1.0),
        Param('link_mass', 0.1, 'mass of every link', 'kg', 1e-6, 1e3, flag=Flag('link-mass')),
        Param('length_scale', 0.001, 'metres per chain unit in the PyBullet world', 'm',
              1e-9, 1e3, flag=Flag('length-scale')),
        Param('gravity', 9.81, 'gravity along -z (the joint axes); the spatial arm '
              '(dof_per_module 2) runs with gravity off, without reading it', 'm/s^2',
              0.0, 100.0),
        Param('gui', False, 'open the PyBullet GUI instead of the headless engine',
              flag=Flag('gui')),
        Param('startup_timeout', 30.0, 'lockstep: wait this long for every module', 's',
              0.0, 3600.0),
        Param('join_timeout', 10.0, 'lockstep: a module not heard from since the physics '
              'started may take this long to answer its first state before its joint is '
              'braked', 's', 1e-3, 3600.0),
        Param('wait_for', '', 'lockstep: comma-separated names of nodes (besides the modules) '
              'whose /joint_states subscription must be matched before state 0 (neighbour: a '
              'container named here reads it for the modules it hosts)'),
        Param('marker_rate', 10.0, 'rate of /mdc/markers', 'Hz of (sim) time', 0.1, 1000.0),
        # monitor
        Param('classify_tol', 1e-3, 'a mode is marginal when |re| <= this * gain, and '
              'oscillatory when |im| > this * gain', '', 0.0, 1.0),
        Param('motion_tol', 1e-3, 'a mode moves the effector when |J v| / ||J|| > this', '',
              0.0, 1.0),
        Param('analysis_rate', 20.0, 'realtime: analyse the newest state at most this often '
              '(0: every state; lockstep analyses every state)', 'Hz', 0.0, 1000.0),
        # recorder
        Param('bag', '', 'output directory of the rosbag2 recording (MCAP storage); it must '
              'not exist or be empty'),
        # foxglove bridge
        Param('foxglove_host', '127.0.0.1', 'address the Foxglove WebSocket server listens on '
              '(127.0.0.1: this machine only)'),
        Param('foxglove_port', 8765, 'TCP port of the Foxglove WebSocket server', '', 1, 65535),
        Param('foxglove_rate', 30.0, 'the live view sends the newest joint state, scene, '
              'effector and eigenvalues at most this often', 'Hz', 0.1, 1000.0),
    )
}

SHARED = ('n_modules', 'dof_per_module', 'lengths', 'gain', 'dt', 'mode', 'command_timeout',
          'goal_tolerance')
LAW = ('law', 'ki', 'windup', 'kd', 'tau', 'boost_floor', 'boost_near')
MODULE = SHARED + LAW + ('index', 'autostart', 'topology', 'join_timeout', 'delay_margin',
                         'relay_hold', 'joint_limits', 'obstacles', 'k_null')
PHYSICS = SHARED + LAW + ('topology', 'delay_margin', 'k_null',  # law ... k_null: for /mdc/arm
    'joint_limits', 'obstacles', 'initial', 'goal', 'state_rate', 'min_state_rate', 'substeps',
    'max_joint_speed', 'max_joint_acceleration', 'servo_time_constant', 'link_mass',
    'length_scale', 'gravity', 'gui', 'startup_timeout', 'join_timeout', 'marker_rate', 'wait_for',
)
MONITOR = SHARED + LAW + ('classify_tol', 'motion_tol', 'analysis_rate')
RECORDER = SHARED + ('bag',)
FOXGLOVE = ('n_modules', 'dof_per_module', 'lengths', 'length_scale', 'foxglove_host',
            'foxglove_port', 'foxglove_rate')
MODULE_DYNAMIC = ('gain', 'command_timeout', 'delay_margin', 'relay_hold', 'k_null')
PHYSICS_DYNAMIC = ('command_timeout', 'join_timeout', 'max_joint_speed', 'state_rate',
                   'min_state_rate', 'marker_rate', 'obstacles')
MONITOR_DYNAMIC = ('gain', 'goal_tolerance', 'classify_tol', 'motion_tol', 'analysis_rate')


def defaults():
    """Every parameter's default, ``{name: value}``."""
    return {name: p.default for name, p in TABLE.items()}


def _check_one(param, value):
    if param.choices:
        if value not in param.choices:
            raise ConfigError(f'{param.name} must be {param.range_text()}, got {value!r}')
        return param.choices[param.choices.index(value)]  # a Mode, a Topology: the member
    if isinstance(param.default, bool | str):
        if type(value) is not type(param.default):
            raise ConfigError(f'{param.name} must be a {param.type_name}, got {value!r}')
        return value
    values = list(value) if param.is_array else [value]
    if param.is_array and not isinstance(value, list | tuple):
        raise ConfigError(f'{param.name} must be a {param.type_name}, got {value!r}')
    for v in values:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ConfigError(f'{param.name} must be a {param.type_name}, got {value!r}')
        if not math.isfinite(v) or (param.low is not None and not param.low <= v <= param.high):
            verb = 'must have' if param.is_array else 'must be'
            raise ConfigError(f'{param.name} {verb} {param.range_text()}, got {value!r}')
    if not param.is_float and any(int(v) != v for v in values):
        raise ConfigError(f'{param.name} must be an integer, got {value!r}')
    cast = float if param.is_float else int
    return [cast(v) for v in values] if param.is_array else cast(values[0])


def check(values):
    """Check ``{name: value}`` against the table and against each other; return a namespace
    (``mode`` a ``Mode``, ``topology`` a ``Topology``).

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
        if checked.get('joint_limits'):
            limit_refusals(checked, n * dof)
        if 'index' in checked and checked['index'] > n:
            raise ConfigError(f'index must be in 1..n_modules = {n}, got {checked["index"]}')
    if 'goal' in checked and len(checked['goal']) not in ((2,) if dof == 1 else (2, 3)):
        raise ConfigError(f'goal must be (x, y), 2 entries, got {checked["goal"]}' if dof == 1
                          else f'goal must be (x, y) or (x, y, z), got {checked["goal"]}')
    if 'goal' in checked and 'lengths' in checked:
        goal_refusals(checked)
    if checked.get('obstacles'):
        obstacle_refusals(checked)
    if (checked.get('law') == 'boost' and dof == 2
            and checked.get('topology') == Topology.NEIGHBOUR):
        raise ConfigError('law boost on the spatial arm (dof_per_module 2) needs its 3 x 3 '
                          'alignment matrix, which the neighbour relay carries only for the '
                          'planar arm: run it with topology global (docs/spatial.md)')
    return SimpleNamespace(**checked)


def limit_refusals(checked, joints):
    """Joint limits that cannot be (``core.limits.limits_of``), and a start outside them,
    refused by name."""
    try:
        lower, upper = limits_of(checked['joint_limits'], joints)
    except ValueError as error:
        raise ConfigError(str(error)) from None
    if 'initial' in checked:
        out = outside(checked['initial'], lower, upper)
        if out.size:
            k = int(out[0])
            raise ConfigError(f'initial joint {k + 1} = {checked["initial"][k]!r} rad is outside '
                              f'its joint_limits [{float(lower[k])!r}, {float(upper[k])!r}]')


def obstacle_refusals(checked):
    """Obstacles that cannot be, or that leave the arm no run (``core.obstacles.refusal``: over
    the base, around the goal, touching the start arm), refused by name."""
    if checked.get('dof_per_module', 1) != 1:
        raise ConfigError('obstacles are circles in the plane: the planar arm (dof_per_module 1) '
                          'only')
    try:
        circles = obstacles_of(checked['obstacles'])
    except ValueError as error:
        raise ConfigError(str(error)) from None
    if 'lengths' not in checked:
        return
    config = SimpleNamespace(**checked)
    reason = obstacle_refusal(chain_of(config), circles,
                              goal=checked.get('goal'), theta=checked.get('initial'),
                              tol=checked.get('goal_tolerance', 0.0))
    if reason is not None:
        raise ConfigError(f'obstacles refused: {reason}')


def limits(config):
    """``(lower, upper)`` per joint (rad) of a checked config, or None (no limits)."""
    joints = config.n_modules * getattr(config, 'dof_per_module', 1)
    return limits_of(getattr(config, 'joint_limits', None), joints)


def goal_refusals(checked):
    """A start goal no module can close (``core.reach.goal_refusal``, the rule the physics
    applies to a goal sent later), refused by name."""
    config = SimpleNamespace(**checked)
    chain = chain_of(config)
    reason = goal_refusal(chain, goal_vector(config), tol=checked.get('goal_tolerance', 0.0))
    if reason is not None:
        raise ConfigError(f'goal refused: {reason}')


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


# config/mdc.yaml ------------------------------------------------------------------------------
YAML_HEADER = """\
# mdc_ros runtime parameters: a standard ROS 2 parameter file.
#   ros2 run mdc_ros physics_node --ros-args -r __ns:=/mdc --params-file config/mdc.yaml
#   mdc-launch --params-file config/mdc.yaml
# Units: lengths and positions in the chain unit, mm for the paper's arm (every ROS topic uses
# it too; only the PyBullet world is in metres, via length_scale); angles rad; times s;
# rates Hz. Every value here is the built-in default, and this file is generated from the
# parameter table: python -m mdc_ros.interface.params > config/mdc.yaml. Doubles must be
# written with a decimal point (100.0, not 100).
"""
YAML_MODULES_NOTE = """\
# /mdc/module_<i>: index (1..n) is set per module by the launcher (-p index:=<i>); a section
# such as /mdc/module_2: ros__parameters: {gain: 0.5} would give that module its own values.
"""
COMMENT_COLUMN = 37
WIDTH = 99


def yaml_sections():
    """``{section: names}`` of config/mdc.yaml: ``/**`` holds what every module reads (no
    section name matches the n module nodes alone; ``index`` is set per module), the physics'
    and the monitor's sections the rest of theirs. The recorder's ``bag`` is one per run."""
    shared = tuple(name for name in MODULE if name != 'index')
    return {
        '/**': shared,
        f'{NAMESPACE}/physics': tuple(n for n in PHYSICS if n not in shared),
        f'{NAMESPACE}/monitor': tuple(n for n in MONITOR if n not in shared),
    }


def _yaml_value(value):
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, list):
        return '[' + ', '.join(_yaml_value(v) for v in value) + ']'
    if isinstance(value, str):
        return value if value.isidentifier() else "'" + value.replace("'", "''") + "'"
    if isinstance(value, float) and 'e' in repr(value):  # YAML 1.1 wants 1.0e-05, not 1e-05
        mantissa, exponent = repr(value).split('e')
        return f'{float(mantissa)!r}e{exponent}'
    return repr(value)


def _wrap(text, width):
    return textwrap.wrap(text, width, break_long_words=False, break_on_hyphens=False)


def _yaml_row(param):
    # an empty default (none) is left out: rcl reads `[]` as no type, which no array takes
    entry = (f'    # {param.name}: (none)' if param.is_array and not param.default
             else f'    {param.name}: {_yaml_value(param.default)}')
    entry += ' ' * max(COMMENT_COLUMN - len(entry), 3)
    [first, *rest] = _wrap(param.description, WIDTH - len(entry) - 2)
    lines = [f'{entry}# {first}']
    lines += [' ' * COMMENT_COLUMN + f'# {line}'
              for line in _wrap(' '.join(rest), WIDTH - COMMENT_COLUMN - 2)]
    return '\n'.join(lines) + '\n'


def yaml_text():
    """The text of config/mdc.yaml: every default of ``yaml_sections``, units in comments."""
    parts = [YAML_HEADER]
    for section, names in yaml_sections().items():
        if section.endswith('/monitor'):
            parts.append('\n' + YAML_MODULES_NOTE)
        parts.append(f'\n{section}:\n  ros__parameters:\n')
        parts.extend(_yaml_row(TABLE[name]) for name in names)
    return ''.join(parts)


if __name__ == '__main__':
    sys.stdout.write(yaml_text())
