"""The launcher's configuration: command line, parameter file, and the checks of both.

The options that set a parameter are built from the parameter table (``mdc_ros.interface.params``,
each row's ``flag``); the launcher's own options are written here. The values a run uses come
from the table defaults, then
``--params-file`` (its ``/**`` section and the ``/mdc/physics``, ``/mdc/monitor`` sections), then
the command line. The file is passed to every child, and only the values given on the command
line are passed as ``-p`` overrides, so per-node sections of the file keep their effect.
"""

import argparse
import math
import os
import re
import socket
from pathlib import Path

import yaml

from ..interface import params
from .supervisor import TRANSPORTS

ISOLATIONS = ('process', 'threads', 'containers')
FOXGLOVE_HOST = params.TABLE['foxglove_host'].default
FOXGLOVE_PORT = params.TABLE['foxglove_port'].default
LAUNCH_FLAGS = ('n_modules', 'lengths', 'goal', 'initial', 'dof_per_module', 'gain', 'dt', 'mode',
                'topology', 'law', 'goal_tolerance', 'state_rate', 'command_timeout', 'gui',
                'joint_limits', 'obstacles', 'k_null')
"""The table rows ``mdc-launch`` has an option for."""


def add_table_flags(parser, names):
    """Add to ``parser`` the option (``Param.flag``) of each table row in ``names``: its type,
    choices, and help with unit and default, from the table."""
    for name in names:
        param = params.TABLE[name]
        flag = param.flag
        option = f'--{flag.name}'
        if isinstance(param.default, bool):
            parser.add_argument(option, action='store_true', help=argparse_help(param))
            continue
        kind = str if isinstance(param.default, str) else float if param.is_float else int
        parser.add_argument(
            option, type=None if kind is str else kind, nargs='+' if param.is_array else None,
            choices=flag.choices or param.choices or None, metavar=flag.metavar,
            help=argparse_help(param),
        )


def argparse_help(param):
    return flag_help(param).replace('%', '%%')


def flag_help(param):
    """The help of a table row's option: its help, unit (the option's) and default."""
    flag = param.flag
    unit = flag.unit or param.unit
    text = f'{param.help} [{unit}]' if unit else param.help
    if param.is_array and not param.default:
        text += ' (default none)'
    elif not isinstance(param.default, bool):
        shown = param.default if param.is_array else [param.default]
        text += ' (default ' + ' '.join(f'{v / flag.scale:g}' if isinstance(v, float) else
                                        str(v) for v in shown) + ')'
    return text


def table_flags(args, names):
    """``{name: value}`` of the table rows in ``names`` whose option the command line gave,
    in the parameter's unit."""
    given = {}
    for name in names:
        param = params.TABLE[name]
        value = getattr(args, param.flag.name.replace('-', '_'))
        if value is None or value is False:
            continue
        if param.flag.scale != 1.0:
            value = [v * param.flag.scale for v in value] if param.is_array \
                else value * param.flag.scale
        given[name] = value
    return given


def fit_lengths(values, given):
    """With ``--modules`` given but not ``--lengths``: as many lengths as modules, each the
    first of ``values``' lengths (into ``given``)."""
    n = given.get('n_modules')
    if n is not None and 'lengths' not in given and len(values['lengths']) != n:
        given['lengths'] = [float(values['lengths'][0])] * max(n, 0)


def parse_args(argv=None):
    return build_parser().parse_args(argv)


def build_parser():
    parser = argparse.ArgumentParser(
        prog='mdc-launch',
        description='Run the MDC chain as a distributed ROS 2 system (one process per module).',
        epilog='exit codes: 0 goal reached, 1 not reached, 2 bad configuration, '
        '3 every joint braked, 130 Ctrl-C, 143 SIGTERM',
    )
    add_table_flags(parser, LAUNCH_FLAGS)
    parser.add_argument('--isolation', choices=ISOLATIONS, default='process',
                        help='process: one process per module (default); threads: every module '
                        'a node of one container process, on one executor; containers: the '
                        'modules split into --containers runs, a container process each')
    parser.add_argument('--containers', type=int, metavar='K',
                        help='with --isolation containers: how many container processes, each '
                        'hosting a contiguous run of modules (default: the cores this process '
                        'may use, at most one per module)')
    parser.add_argument('--domain-id', type=int, help='ROS_DOMAIN_ID for every process')
    parser.add_argument('--network', action='store_true',
                        help='discover beyond this host (default: localhost only)')
    parser.add_argument('--duration', type=float, default=60.0,
                        help='give up after this many wall seconds (default 60)')
    parser.add_argument('--keep-running', action='store_true',
                        help='do not stop at the goal (end on --duration or Ctrl-C)')
    parser.add_argument('--params-file', type=Path, help='ROS parameter file (config/mdc.yaml)')
    parser.add_argument('--record', type=Path, help='write t, theta, effector, eigs to a CSV')
    parser.add_argument('--plot', type=Path, help='write a PNG of the run')
    parser.add_argument('--bag', type=Path, metavar='DIR',
                        help='record the run as a rosbag2 directory (MCAP storage); DIR must '
                        'not exist or be empty (docs/recording.md)')
    parser.add_argument('--foxglove', type=int, nargs='?', const=FOXGLOVE_PORT, metavar='PORT',
                        help='serve a live view for Foxglove on ws://127.0.0.1:PORT (default '
                        f'{FOXGLOVE_PORT}; docs/ros.md, "A live view in Foxglove")')
    parser.add_argument('--log-dir', type=Path, help="children's logs (default a temp dir)")
    parser.add_argument('--quiet', action='store_true', help='no status line')
    parser.add_argument('--kill-module', type=int, action='append', default=[], metavar='K',
                        help='scripted fault: SIGKILL module K at the matching --at time '
                        '(repeatable)')
    parser.add_argument('--at', type=float, action='append', default=[], metavar='T',
                        help='run time of the matching --kill-module, s (sim time in lockstep)')
    parser.add_argument('--respawn', action='store_true',
                        help='restart a child that dies (not one that refuses its configuration)')
    parser.add_argument('--respawn-delay', type=float, default=1.0, metavar='S',
                        help='wait this long before restarting a dead child, s (default 1)')
    parser.add_argument('--transport', choices=TRANSPORTS, default='udp',
                        help='DDS transport between the processes: udp (loopback UDP only, '
                        'the default: survives kill -9) or shm (Fast DDS shared memory)')
    parser.add_argument('--wait-for', default='', metavar='NAMES',
                        help='lockstep: comma-separated extra nodes whose /joint_states reader '
                        'physics waits for before state 0 (monitor and launcher always)')
    return parser


# configuration ------------------------------------------------------------------------------
NODES_READ = ('/mdc/physics', '/mdc/monitor')
"""Whose sections of a params file the launcher's own configuration takes (the modules get the
file too, and rcl gives each its sections)."""


def section_matches(key, node):
    """Whether params-file section ``key`` applies to the node ``node`` (a fully qualified
    name), as rcl matches them: ``**`` stands for any number of name tokens, ``*`` for one."""
    tokens = key.strip('/').split('/')
    pattern = ''.join('(/[^/]+)*' if t == '**' else '/[^/]+' if t == '*' else '/' + re.escape(t)
                      for t in tokens)
    return re.fullmatch(pattern, node) is not None


def read_params_file(path):
    """The values of a ROS parameter file that apply to the physics and the monitor (its
    ``/**`` section and theirs, as rcl matches sections), ``{name: value}``; read with rclpy's
    own ``parameter_dict_from_yaml_file``. Every section that applies to one of the system's
    nodes must give each table row the ROS type the nodes declare (``check_written_types``)."""
    from rclpy.parameter import parameter_dict_from_yaml_file, parameter_value_to_python

    try:
        keys = list(yaml.safe_load(Path(path).read_text()) or {})
    except (OSError, yaml.YAMLError, TypeError) as error:
        raise params.ConfigError(f'cannot read params file {path}: {error}') from None

    def read(sections):
        try:
            return parameter_dict_from_yaml_file(str(path), target_nodes=sections)
        except (RuntimeError, AttributeError, TypeError) as error:  # not a ROS params file
            raise params.ConfigError(f'params file {path}: {error}') from None

    sections = [k for k in keys if isinstance(k, str)]
    for section in sections:
        if any(section_matches(section, node) for node in SYSTEM_NODES):
            check_written_types(read([section]), f'params file {path}, section {section}')
    values = {}
    for node in NODES_READ:
        applying = [k for k in sections if section_matches(k, node)]
        if applying:
            values.update({name: parameter_value_to_python(msg.value)
                           for name, msg in read(applying).items() if name in params.TABLE})
    return values


SYSTEM_NODES = (*NODES_READ, '/mdc/modules', '/mdc/recorder', '/mdc/foxglove',
                *(f'/mdc/module_{k}' for k in range(1, params.MAX_MODULES + 1)))
"""The nodes a params file's sections may give table rows to (it is passed to every child)."""


def ros_type(param):
    """The ``rcl_interfaces/ParameterType`` a node declares table row ``param`` with."""
    from rcl_interfaces.msg import ParameterType

    name = param.type_name.upper().replace('INT', 'INTEGER').replace(' ', '_')
    return getattr(ParameterType, f'PARAMETER_{name}')  # 'double array': PARAMETER_DOUBLE_ARRAY


def check_written_types(found, where):
    """Raise ``params.ConfigError`` naming the first table row in ``found`` (rclpy's
    ``{name: Parameter msg}`` of one section, ``where``) written as another type than the one
    its nodes declare: rclpy would refuse it at the node's start (an integer for a double)."""
    from rclpy.parameter import parameter_value_to_python

    for name, msg in found.items():
        param = params.TABLE.get(name)
        if param is None or msg.value.type == ros_type(param):
            continue
        value = parameter_value_to_python(msg.value)
        hint = ''
        if param.is_float and all(isinstance(v, int) and not isinstance(v, bool) for v in
                                  (value if isinstance(value, list) else [value])):
            hint = ' (write 1.0, not 1, for a double)'
        article = 'an' if param.type_name[0] in 'aeiou' else 'a'
        raise params.ConfigError(f'{where}: {name} must be {article} {param.type_name}{hint}, '
                                 f'got {value!r}')


def resolve(args):
    """``(config, overrides)``: every value the run uses, and those the command line set."""
    values = params.defaults()
    from_file = {} if args.params_file is None else read_params_file(args.params_file)
    values.update(from_file)
    cli = table_flags(args, LAUNCH_FLAGS)
    fit_lengths(values, cli)
    n = cli.get('n_modules', values['n_modules'])
    joints = n * cli.get('dof_per_module', values['dof_per_module'])
    if 'initial' not in cli and len(values['initial']) != joints:
        start = params.TABLE['initial'].default[0]
        cli['initial'] = [start] + [0.0] * max(joints - 1, 0)
    values.update(cli)
    return params.check(values), cli


def ros_value(value):
    """A parameter value as ``-p name:=value`` text (floats exact, via repr; strings single
    quoted, as YAML, so that a path with ``: `` or ``#`` in it, or one like ``true``, stays a
    string)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, list):
        return '[' + ','.join(ros_value(v) for v in value) + ']'
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'"
    return repr(value) if isinstance(value, float) else str(value)


def cores():
    """The CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def container_count(isolation, containers, n, option='--containers'):
    """How many container processes ``isolation`` runs for ``n`` modules, with ``containers``
    asked for (None: not given; ``containers`` isolation then takes ``cores()``, at most
    ``n``): 0 for ``process``, 1 for ``threads``. ``params.ConfigError`` naming ``option`` for
    a count below 1, more containers than modules, or a count with another isolation."""
    if containers is not None and isolation != 'containers':
        raise params.ConfigError(f'{option} goes with isolation containers, not {isolation} '
                                 '(threads is one container)')
    if isolation != 'containers':
        return 1 if isolation == 'threads' else 0
    if containers is None:
        return min(cores(), n)
    if containers < 1:
        raise params.ConfigError(f'{option} must be >= 1, got {containers}')
    if containers > n:
        raise params.ConfigError(f'{option} {containers} is more containers than modules ({n}):'
                                 ' each container hosts one module at least')
    return containers


def check_args(args, config):
    """Raise ``params.ConfigError`` for launcher options that make no sense with ``config``."""
    container_count(args.isolation, args.containers, config.n_modules)
    if args.duration <= 0:
        raise params.ConfigError(f'--duration must be > 0 s, got {args.duration}')
    if len(args.kill_module) != len(args.at):
        raise params.ConfigError(f'every --kill-module needs its --at time, got '
                                 f'{len(args.kill_module)} --kill-module and {len(args.at)} '
                                 '--at')
    bad = [k for k in args.kill_module if not 1 <= k <= config.n_modules]
    if bad:
        raise params.ConfigError(f'--kill-module must be in 1..{config.n_modules}, got {bad}')
    if any(not math.isfinite(t) or t < 0.0 for t in args.at):
        raise params.ConfigError(f'--at times must be >= 0 s, got {args.at}')
    if not math.isfinite(args.respawn_delay) or args.respawn_delay < 0.0:
        raise params.ConfigError(f'--respawn-delay must be >= 0 s, got {args.respawn_delay}')
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise params.ConfigError(f'--domain-id must be in 0..232, got {args.domain_id}')
    if args.foxglove is not None:
        check_port_free(FOXGLOVE_HOST, args.foxglove, '--foxglove')
    if args.bag is not None:
        from ..nodes.recorder import check_output  # rosbags is loaded only for a recording

        check_output(args.bag)


def check_port_free(host, port, option):
    """Raise ``params.ConfigError`` unless ``port`` is a TCP port a server can listen on at
    ``host`` now (bound with SO_REUSEADDR, as the server binds: a port in TIME_WAIT is free)."""
    if not 1 <= port <= 65535:
        raise params.ConfigError(f'{option} must be a TCP port in 1..65535, got {port}')
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
            probe.listen()
        except OSError as error:
            raise params.ConfigError(f'{option}: cannot listen on {host}:{port}: '
                                     f'{error.strerror}') from None
