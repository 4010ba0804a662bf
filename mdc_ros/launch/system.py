"""The system as a list of node processes: which executables, with which arguments and
parameters. No ROS here: ``mdc-launch`` (``run.Launcher``) spawns these itself, and
``launch/mdc.launch.py`` turns each into a ``launch_ros.actions.Node`` for ``ros2 launch``.

The launch file's arguments (``ARGUMENTS``) are ``mdc-launch``'s options of the same name and
unit (``modules``, ``goal``, ``tolerance``, ...; ``-`` written ``_``), each value YAML as after
``-p name:=``: ``goal:='[100.0, 150.0]'``. ``resolve_launch`` reads them with the same
``config.resolve`` and ``params.check`` as ``mdc-launch``.

    >>> config = params.check({**params.defaults(), 'mode': 'realtime'})
    >>> [spec.name for spec in nodes(config, {})]
    ['physics', 'monitor', 'module_1', 'module_2', 'module_3']
"""

import math
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from types import SimpleNamespace

import yaml

from ..interface import params
from .config import (
    ISOLATIONS,
    LAUNCH_FLAGS,
    container_count,
    flag_help,
    resolve,
    ros_value,
    table_flags,
)


@dataclass(frozen=True)
class NodeSpec:
    """One process of the system.

    ``name`` is the node's name in ``NAMESPACE`` (a container hosts several nodes and names
    them itself: ``renames`` is False, and ``name`` is only the process's label).
    ``parameters`` are passed after ``params_file``, so they override it.
    """

    name: str
    kind: str  # physics, monitor, module, container, recorder: mdc_ros.nodes.<kind>
    arguments: tuple = ()  # positional, before --ros-args
    parameters: dict = field(default_factory=dict)
    params_file: Path | None = None
    renames: bool = True  # the process has one node, named by `-r __node:=<name>`

    @property
    def executable(self):
        """The console_script: ``ros2 run mdc_ros <executable>``."""
        return f'{self.kind}_node'

    @property
    def module(self):
        """The same as a Python module: ``python -m <module>``."""
        return f'mdc_ros.nodes.{self.kind}'

    @property
    def ros_args(self):
        """The ``--ros-args`` part of the command line (without the renames)."""
        given = [] if self.params_file is None else ['--params-file', str(self.params_file)]
        for name, value in self.parameters.items():
            given += ['-p', f'{name}:={ros_value(value)}']
        return given


def _spec(name, kind, parameters, params_file, **extra):
    return NodeSpec(name, kind, parameters=parameters, params_file=params_file, **extra)


def container_runs(n, containers):
    """The modules (1-based) each of ``containers`` containers hosts: contiguous runs of
    ``n``, their sizes differing by one at most, the longer ones first.

    >>> container_runs(5, 2)
    [(1, 2, 3), (4, 5)]
    """
    size, extra = divmod(n, containers)
    runs, first = [], 1
    for c in range(containers):
        length = size + (c < extra)
        runs.append(tuple(range(first, first + length)))
        first += length
    return runs


def container_names(containers):
    """``(process, node)`` names of each container: ``('modules', 'container')`` for the one
    container (``--isolation threads``), else ``('modules_<c>', 'container_<c>')``."""
    if containers == 1:
        return [('modules', 'container')]
    return [(f'modules_{c}', f'container_{c}') for c in range(1, containers + 1)]


def nodes(config, overrides, *, params_file=None, isolation='process', containers=1, bag=None,
          foxglove=None, wait_for=()):
    """The node processes of one run of ``config`` (a checked ``params.check`` namespace).

    ``overrides`` (``{name: value}``) go to every node, after ``params_file``; ``isolation``
    is ``process`` (a process per module), ``threads`` (one container of every module) or
    ``containers`` (``containers`` containers, each hosting a contiguous run of modules:
    ``container_runs``); ``bag`` a directory for the recorder node (None: none); ``foxglove``
    the port of the Foxglove bridge (None: none; it only reads, so nobody waits for it);
    ``wait_for`` names observers the lockstep physics waits for besides the system's own (the
    monitor, recorder, containers): ``mdc-launch`` adds its ``launcher``, a ``ros2 launch``
    has none.
    """
    params_file = None if params_file is None else Path(params_file).resolve()
    shared = dict(overrides)
    containers = 1 if isolation == 'threads' else containers if isolation == 'containers' else 0
    names = container_names(containers) if containers else []
    # in containers, neighbour: each container reads /joint_states and hands its modules their
    # joints (nodes.container); state 0 waits for it
    container = containers > 0 and config.topology == params.Topology.NEIGHBOUR
    recorder = bag is not None
    # lockstep: state 0 goes out once these nodes read /joint_states (the recorder's bag then
    # holds the run from state 0)
    waited = ['monitor', *(['recorder'] if recorder else []),
              *([node for _, node in names] if container else []), *wait_for]
    physics = {**shared, 'wait_for': ','.join(filter(None, waited))}
    specs = []
    if recorder:
        specs.append(_spec('recorder', 'recorder', {**shared, 'bag': str(Path(bag).resolve())},
                          params_file))
    if foxglove is not None:
        specs.append(_spec('foxglove', 'foxglove', {**shared, 'foxglove_port': int(foxglove)},
                          params_file))
    specs.append(_spec('physics', 'physics', physics, params_file))
    specs.append(_spec('monitor', 'monitor', shared, params_file))
    indices = range(1, config.n_modules + 1)
    if containers:
        for (process, node), run in zip(names, container_runs(config.n_modules, containers),
                                        strict=True):
            name = () if containers == 1 else ('--name', node)
            specs.append(_spec(process, 'container', shared, params_file,
                               arguments=(*name, *map(str, run)), renames=False))
    else:
        specs += [_spec(f'module_{i}', 'module', {**shared, 'index': i}, params_file)
                  for i in indices]
    return specs


# the launch file's arguments ------------------------------------------------------------------
@dataclass(frozen=True)
class Argument:
    """A launch argument: ``name:=<value>``, ``''`` meaning not given."""

    name: str
    default: str
    description: str
    row: str | None = None  # the table row it sets, in the unit of its mdc-launch option


def argument_name(row):
    """The launch argument of table row ``row``: its mdc-launch option, ``_`` for ``-``."""
    return params.TABLE[row].flag.name.replace('-', '_')


ARGUMENTS = (
    *(Argument(argument_name(row), '',
               flag_help(params.TABLE[row]) + '; YAML; empty: from params_file, else that default',
               row) for row in LAUNCH_FLAGS),
    Argument('isolation', 'process', 'process: one process per module; threads: every module '
             'a node of one container process, on one executor; containers: the modules split '
             'over several container processes (containers:=K)'),
    Argument('containers', '', 'with isolation:=containers: how many container processes '
             '(default: the cores of this machine, at most one per module)'),
    Argument('params_file', '', 'ROS parameter file for every node (config/mdc.yaml)'),
    Argument('respawn', 'false', 'restart a node process that ends (a restarted physics '
             'starts over from initial)'),
    Argument('respawn_delay', '1.0', 'wait this long before a restart [s]'),
    Argument('bag', '', 'record the run as a rosbag2 directory (MCAP); empty: no recording'),
    Argument('foxglove', '', 'serve a live view for Foxglove on ws://127.0.0.1:<port> (8765 is '
             "Foxglove's default); empty: none"),
)


def launch_value(argument, text):
    """The value of launch argument ``argument`` given as ``text`` (YAML), shaped as its
    ``mdc-launch`` option takes it; ConfigError naming the argument when it cannot be."""
    param = params.TABLE[argument.row]
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        raise params.ConfigError(f'launch argument {argument.name} must be YAML, got '
                                 f'{text!r}') from None
    if param.is_array != isinstance(value, list):
        shape = 'a list such as [1.0, 2.0]' if param.is_array else 'one value, not a list'
        raise params.ConfigError(f'launch argument {argument.name} must be {shape}, got '
                                 f'{text!r}')
    numbers = value if param.is_array else [value]
    if param.flag.scale != 1.0 and any(isinstance(v, bool) or not isinstance(v, int | float)
                                       for v in numbers):
        raise params.ConfigError(f'launch argument {argument.name} must be numbers, got '
                                 f'{text!r}')
    return value


def resolve_launch(values):
    """``(config, overrides, options)`` of the launch arguments ``values`` (``{name: text}``):
    as ``config.resolve`` for ``mdc-launch``; ``options`` has ``isolation``, ``containers``
    (the count ``nodes`` takes), ``params_file``, ``respawn``, ``respawn_delay``, ``bag`` and
    ``foxglove``.

    Raises
    ------
    params.ConfigError
        Naming the launch argument, its value and what was expected.
    """
    values = {a.name: values.get(a.name, a.default) for a in ARGUMENTS}
    given = {name: text for name, text in values.items() if text != ''}
    flags = dict.fromkeys(map(argument_name, LAUNCH_FLAGS))
    for argument in ARGUMENTS:
        if argument.row is None or argument.name not in given:
            continue
        one = {argument.name: launch_value(argument, given[argument.name])}
        try:  # alone first, so that the error names the argument
            params.check(table_flags(SimpleNamespace(**{**flags, **one}), LAUNCH_FLAGS))
        except params.ConfigError as error:
            raise params.ConfigError(f'launch argument {argument.name}:={given[argument.name]}'
                                     f' refused: {error}') from None
        flags.update(one)
    options = launch_options(values)
    config, set_here = resolve(SimpleNamespace(**flags, params_file=options.params_file))
    options.containers = container_count(options.isolation, options.containers,
                                         config.n_modules, 'launch argument containers')
    # the checked values: typed as the nodes declare them (a YAML 100 is the double 100.0)
    overrides = {name: plain(getattr(config, name)) for name in set_here}
    return config, overrides, options


def plain(value):
    """A checked value as a plain bool, int, float, str or list (a ``Mode`` its string)."""
    return value.value if isinstance(value, Enum) else value


def launch_options(values):
    """The launch arguments that are not table rows, checked."""
    isolation = values['isolation']
    if isolation not in ISOLATIONS:
        raise params.ConfigError(f'launch argument isolation must be one of '
                                 f'{", ".join(ISOLATIONS)}, got {isolation!r}')
    respawn = {'true': True, 'false': False}.get(values['respawn'].lower())
    if respawn is None:
        raise params.ConfigError(f'launch argument respawn must be true or false, got '
                                 f'{values["respawn"]!r}')
    try:
        delay = float(values['respawn_delay'])
    except ValueError:
        delay = math.nan
    if not math.isfinite(delay) or delay < 0.0:
        raise params.ConfigError(f'launch argument respawn_delay must be >= 0 s, got '
                                 f'{values["respawn_delay"]!r}')
    containers = None
    if values['containers']:
        try:
            containers = int(values['containers'])
        except ValueError:
            raise params.ConfigError(f'launch argument containers must be a whole number, got '
                                     f'{values["containers"]!r}') from None
    params_file = Path(values['params_file']).resolve() if values['params_file'] else None
    bag = Path(values['bag']).resolve() if values['bag'] else None
    foxglove = None
    if values['foxglove']:
        try:
            foxglove = int(values['foxglove'])
        except ValueError:
            foxglove = 0
        if not 1 <= foxglove <= 65535:
            raise params.ConfigError(f'launch argument foxglove must be a port in 1..65535, '
                                     f'got {values["foxglove"]!r}')
    if bag is not None:
        from ..nodes.recorder import check_output  # rosbags only for a recording

        check_output(bag)
    return SimpleNamespace(isolation=isolation, containers=containers, params_file=params_file,
                           respawn=respawn, respawn_delay=delay, bag=bag, foxglove=foxglove)
