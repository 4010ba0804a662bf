"""``mdc-launch``: start the distributed MDC system, watch it, stop it, report.

It starts one physics, one monitor and n module processes (each ``python -m mdc_ros.nodes.<x>
--ros-args -r __node:=<name> -r __ns:=/mdc ...``, so ``ps`` shows who is who) or, with
``--isolation threads``, one container process hosting the n module nodes on one executor
(``mdc_ros.nodes.container``; a module is killed there by ``/mdc/container/kill_module``). It
joins the graph itself as the observer node ``/mdc/launcher`` (it only subscribes: joint states,
goal, stability, and the heartbeats of up to four modules spread over the chain). It shows a status
line, ends on goal reached, ``--duration`` (wall seconds) or Ctrl-C, shuts every child down
(SIGINT, then SIGTERM, then SIGKILL, by pid) and prints a summary. Children die with the launcher
even when it is SIGKILLed (``PR_SET_PDEATHSIG``).

Configuration: the table defaults of ``mdc_ros.nodes.params``, then ``--params-file`` (its
``/**`` section and the ``/mdc/physics``, ``/mdc/monitor`` sections), then the command line.
The file is passed to every child, and only the values given on the command line are passed as
``-p`` overrides, so per-node sections of the file keep their effect.

Faults. A child that dies does not end the run: the launcher reports it (name, pid, exit code or
signal, run time) and the others carry on, the physics braking a dead module's joint. With
``--respawn`` it restarts the child after ``--respawn-delay`` s: a module rejoins from the current
state, a physics node starts from the last angles the launcher saw (its sim clock continues).
``--kill-module K --at T`` (repeatable) SIGKILLs module K at run time T (sim time in lockstep, so a
run replays exactly; time since the first state in realtime); the goal then counts as reached only
once every scripted fault is done and every restarted module has rejoined (the physics released
its joint; at most ``REJOIN_WAIT`` s after its restart); so does an unreachable goal's "settled
short". The summary lists every child's exit and counts the faults the system survived (the goal
was reached after them). Only a child refusing its configuration (exit code 2) ends the run at
once.

Exit codes: 0 goal reached (with ``--keep-running``: at the goal when the duration is over),
1 not reached (duration over, or settled short of a goal the monitor calls unreachable),
2 bad configuration, 130 interrupted (SIGINT), 143 terminated (SIGTERM).
"""

import argparse
import csv
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import yaml

from .core import Chain
from .nodes import params

EXIT_REACHED, EXIT_NOT_REACHED, EXIT_BAD_CONFIG = 0, 1, 2
ISOLATIONS = ('process', 'threads')
EXIT_SIGNAL = {signal.SIGINT: 130, signal.SIGTERM: 143}
STARTUP_WAIT = 20.0
"""s the observer waits for the monitor's and modules' publishers before reading states."""
ANALYSIS_WAIT = 3.0
"""s the launcher waits, at the goal, for the monitor's analysis of the state that reached it
(or of a later state)."""
SETTLED_FOR = 2.0
"""s (wall): an unreachable goal ends the run once the arm has stayed settled this long."""
REJOIN_WAIT = 15.0
"""s (wall) a restarted module may take to rejoin (the physics releases its joint) before the run
may end without it; a new Python/rclpy process took 1-4 s on a loaded 2-core machine."""
STOP_GRACE = (('SIGINT', signal.SIGINT, 5.0), ('SIGTERM', signal.SIGTERM, 3.0))


def parse_args(argv=None):
    parser = argparse.ArgumentParser(
        prog='mdc-launch',
        description='Run the MDC chain as a distributed ROS 2 system (one process per module).',
        epilog='exit codes: 0 goal reached, 1 not reached, 2 bad configuration, '
        '130 Ctrl-C, 143 SIGTERM',
    )
    parser.add_argument('--modules', type=int, help='number of modules n (default 3)')
    parser.add_argument('--lengths', type=float, nargs='+', help='link lengths, mm (chain unit)')
    parser.add_argument('--goal', type=float, nargs=2, metavar=('X', 'Y'), help='goal, mm')
    parser.add_argument('--initial', type=float, nargs='+', metavar='DEG',
                        help='initial angles, degrees (default -1 0 ... 0)')
    parser.add_argument('--gain', type=float, help="the paper's gain r, 1/s (default 1.0)")
    parser.add_argument('--dt', type=float, help='control period, s (default 0.01)')
    parser.add_argument('--mode', choices=params.MODES, help='time (default lockstep)')
    parser.add_argument('--isolation', choices=ISOLATIONS, default='process',
                        help='process: one process per module (default); threads: every module '
                        'a node of one container process, on one executor')
    parser.add_argument('--tolerance', type=float, help='goal reached within this, mm')
    parser.add_argument('--state-rate', type=float, help='realtime state rate, Hz')
    parser.add_argument('--command-timeout', type=float, help='watchdog timeout, s')
    parser.add_argument('--gui', action='store_true', help='open the PyBullet GUI')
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
    parser.add_argument('--wait-for', default='', metavar='NAMES',
                        help='lockstep: comma-separated extra nodes whose /joint_states reader '
                        'physics waits for before state 0 (monitor and launcher always)')
    return parser.parse_args(argv)


# configuration ------------------------------------------------------------------------------
def read_params_file(path):
    """Shared (``/**``) and physics/monitor values of a ROS parameter file, ``{name: value}``."""
    try:
        document = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as error:
        raise params.ConfigError(f'cannot read params file {path}: {error}') from None
    if not isinstance(document, dict):
        raise params.ConfigError(f'params file {path} is not a mapping of node sections')
    values = {}
    for section in ('/**', '**', '/mdc/physics', '/**/physics', '/mdc/monitor', '/**/monitor'):
        entry = document.get(section) or {}
        found = entry.get('ros__parameters') if isinstance(entry, dict) else None
        if entry and not isinstance(found, dict):
            raise params.ConfigError(f"params file {path}: section '{section}' has no "
                                     'ros__parameters mapping')
        values.update({k: v for k, v in (found or {}).items() if k in params.TABLE})
    return values


def resolve(args):
    """``(config, overrides)``: every value the run uses, and those the command line set."""
    values = params.defaults()
    if args.params_file is not None:
        values.update(read_params_file(args.params_file))
    cli = {}
    if args.modules is not None:
        cli['n_modules'] = args.modules
        if args.lengths is None and len(values['lengths']) != args.modules:
            cli['lengths'] = [float(values['lengths'][0])] * max(args.modules, 0)
        if args.initial is None and len(values['initial']) != args.modules:
            cli['initial'] = [math.radians(-1.0)] + [0.0] * max(args.modules - 1, 0)
    if args.lengths is not None:
        cli['lengths'] = args.lengths
    if args.initial is not None:
        cli['initial'] = [math.radians(v) for v in args.initial]
    for name, value in (('goal', args.goal), ('gain', args.gain), ('dt', args.dt),
                        ('mode', args.mode), ('goal_tolerance', args.tolerance),
                        ('state_rate', args.state_rate),
                        ('command_timeout', args.command_timeout)):
        if value is not None:
            cli[name] = list(value) if isinstance(value, list) else value
    if args.gui:
        cli['gui'] = True
    values.update(cli)
    return params.check(values), cli


def ros_value(value):
    """A parameter value as ``-p name:=value`` text (floats exact, via repr)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, list):
        return '[' + ','.join(ros_value(v) for v in value) + ']'
    return repr(value) if isinstance(value, float) else str(value)


# children ------------------------------------------------------------------------------------
class Child:
    """One node process the launcher started (it stops only these, by pid)."""

    def __init__(self, name, module, ros_args, log_dir, env, args=(), node_name=True,
                 append=False):
        self.name = name
        self.module, self.ros_args = module, list(ros_args)
        self.args, self.node_name = list(args), node_name
        self.log_path = log_dir / f'{name}.log'
        rename = ['-r', f'__node:={name}'] if node_name else []  # a container names its nodes
        self.command = [sys.executable, '-m', f'mdc_ros.nodes.{module}', *args, '--ros-args',
                        *rename, '-r', '__ns:=/mdc', *ros_args]
        self.scripted_kill = False
        with open(self.log_path, 'ab' if append else 'wb') as log:  # a restart appends
            self.process = subprocess.Popen(
                self.command, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                env=env, process_group=0,  # a terminal's Ctrl-C reaches the launcher only
            )

    @property
    def pid(self):
        return self.process.pid

    @property
    def index(self):
        """The module index K of a ``module_K`` process, else None."""
        return int(self.name.split('_')[1]) if self.module == 'module' else None

    def cause(self, code):
        """Why it ended: 'killed by SIGKILL' or 'exited with code 1'."""
        if code < 0:
            return f'killed by {signal.Signals(-code).name}'
        return f'exited with code {code}'

    def log_tail(self, lines=8):
        try:
            text = self.log_path.read_text(errors='replace').strip().splitlines()
        except OSError:
            return ''
        return '\n'.join(text[-lines:])


def stop_children(children):
    """SIGINT every child, then SIGTERM, then SIGKILL the ones still running; reap them all."""
    for _, sig, grace in STOP_GRACE:
        running = [c for c in children if c.process.poll() is None]
        for child in running:
            try:
                os.kill(child.pid, sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + grace
        for child in running:
            try:
                child.process.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
    for child in children:
        if child.process.poll() is None:
            child.process.kill()
        child.process.wait()


# the observer ---------------------------------------------------------------------------------
class Observer:
    """The launcher's node ``/mdc/launcher``: subscribes and keeps what it needs, nothing else."""

    def __init__(self, config):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PointStamped
        from rclpy.experimental import EventsExecutor
        from rclpy.signals import SignalHandlerOptions
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Header

        from .nodes import qos
        from .nodes.common import (
            goal_of,
            stamp_key,
            stamp_seconds,
            theta_by_name,
            watched_modules,
        )

        self._rclpy, self._stamp_key, self._seconds = rclpy, stamp_key, stamp_seconds
        self._theta_by_name, self._goal_of = theta_by_name, goal_of
        self.config = config
        self.names = qos.joint_names(config.n_modules)
        self.lock = threading.Lock()
        self.states = {}  # stamp key -> (t, theta)
        self.eigs = {}  # stamp key -> (eigenvalues, classes)
        self.summary = {}
        self.goal = np.array(config.goal, dtype=float)
        # a few modules' heartbeats tell the answer rates; all n would cost 35-50 % of a core
        self.watched = watched_modules(config.n_modules)
        self.heartbeats = {i: [] for i in self.watched}  # index -> [(arrival, latency)]
        self.state_arrivals = []
        self.reached = None  # (key, t, theta) of the first state within goal_tolerance
        self.braked = set()  # joint names the physics holds braked (/mdc/braked)
        self.released = {}  # joint name -> monotonic time the physics last released it
        self.offset = 0  # ns added to lockstep stamps: a respawned physics restarts at 0
        self.chain = Chain(config.lengths)
        self.context = rclpy.Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('launcher', namespace='/mdc', context=self.context)
        deep = qos.BACKLOG
        self.inputs = [
            self.node.create_subscription(DiagnosticArray, qos.STABILITY_TOPIC,
                                          self.on_stability, deep),
            self.node.create_subscription(PointStamped, qos.GOAL_TOPIC, self.on_goal, qos.GOAL),
        ] + [
            self.node.create_subscription(
                Header, qos.heartbeat_topic(i), lambda m, i=i: self.on_heartbeat(i, m), deep
            )
            for i in self.watched
        ]
        # The physics waits (lockstep) for our /joint_states reader before state 0; create it
        # only once the monitor's and the modules' publishers are matched, so that the record
        # holds the analysis from state 0 too (or after STARTUP_WAIT, whatever is matched).
        self.state_sub = None
        self.braked_sub = self.node.create_subscription(JointState, qos.BRAKED_TOPIC,
                                                        self.on_braked, qos.BRAKED)
        self.created = time.monotonic()
        self.state_args = (JointState, qos.JOINT_STATES, self.on_state, deep)
        self.ready_timer = self.node.create_timer(0.02, self.subscribe_states)
        # the EventsExecutor: a third of the SingleThreadedExecutor's CPU per message
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def subscribe_states(self):
        matched = all(sub.get_publisher_count() > 0 for sub in self.inputs)
        if matched or time.monotonic() - self.created > STARTUP_WAIT:
            self.node.destroy_timer(self.ready_timer)
            self.state_sub = self.node.create_subscription(*self.state_args)

    def _spin(self):
        from .nodes.executors import spin

        try:
            spin(self.executor)
        except Exception:  # the context was shut down under the executor: the end
            pass

    def on_state(self, msg):
        theta, _ = self._theta_by_name(msg, self.names)
        if theta is None:
            return
        key = self.key(msg.header.stamp)
        t = 1e-9 * key[0] if self.config.mode == 'lockstep' else self._seconds(msg.header.stamp)
        with self.lock:
            self.states[key] = (t, theta)
            self.state_arrivals.append(time.monotonic())
            if self.reached is None:  # the effector only until the goal is reached
                distance = np.linalg.norm(self.chain.effector(theta) - self.goal)
                if distance <= self.config.goal_tolerance:
                    self.reached = (key, t, theta)

    def key(self, stamp):
        """The record's key of a stamp (lockstep: shifted past a physics restart)."""
        if self.config.mode != 'lockstep':
            return self._stamp_key(stamp)
        return (stamp.sec * 1_000_000_000 + stamp.nanosec + self.offset, 0)

    def on_goal(self, msg):
        goal, _ = self._goal_of(msg, self.chain)
        if goal is not None:
            with self.lock:
                if not np.array_equal(goal, self.goal):
                    self.reached = None
                self.goal = goal

    def on_heartbeat(self, i, msg):
        latency = self._seconds(self.node.get_clock().now().to_msg()) - self._seconds(msg.stamp)
        with self.lock:
            self.heartbeats[i].append((time.monotonic(), latency))

    def on_braked(self, msg):
        held = set(msg.name) & set(self.names)
        with self.lock:
            now = time.monotonic()
            for name in self.braked - held:
                self.released[name] = now
            self.braked = held

    def released_since(self, k, since):
        """Whether the physics released module k's joint (1-based) after monotonic ``since``."""
        with self.lock:
            return self.released.get(self.names[k - 1], -math.inf) > since

    def on_stability(self, msg):
        values, classes, summary = [], [], {}
        for status in msg.status:
            pairs = {kv.key: kv.value for kv in status.values}
            if status.name == 'mdc: stability':
                summary = dict(pairs, message=status.message)
            elif 're' in pairs:
                values.append(complex(float(pairs['re']), float(pairs['im'])))
                classes.append(pairs.get('class', ''))
        with self.lock:
            self.summary = summary
            if values:
                self.eigs[self.key(msg.header.stamp)] = (np.array(values), classes)

    def latest(self):
        with self.lock:
            if not self.states:
                return None
            key = max(self.states)
            eigs = self.eigs[max(self.eigs)] if self.eigs else None  # the monitor's latest
            return key, self.states[key], eigs, dict(self.summary), self.goal

    def analysis_from(self, key):
        """The monitor's analysis of the state ``key``, or of the first analysed one after it."""
        with self.lock:
            later = [k for k in self.eigs if k >= key]
            return self.eigs[min(later)] if later else None

    def t0(self):
        """Origin of the recorded time: 0 in lockstep (sim time), the first stamp in realtime."""
        if self.config.mode == 'lockstep' or not self.states:
            return 0.0
        return self.states[min(self.states)][0]

    def close(self):
        # the context first: that ends the spin thread's slices; then executor and node
        self._rclpy.try_shutdown(context=self.context)
        self.thread.join(timeout=2.0)
        self.executor.shutdown()
        self.node.destroy_node()


# reporting ------------------------------------------------------------------------------------
def rate(arrivals):
    """Achieved rate of arrival times (s), Hz: (count - 1) / span over the whole run."""
    if len(arrivals) < 2 or arrivals[-1] <= arrivals[0]:
        return 0.0
    return (len(arrivals) - 1) / (arrivals[-1] - arrivals[0])


def format_eigs(values, classes):
    return ', '.join(f'{v.real:+.4f}{v.imag:+.4f}j ({c})' for v, c in zip(values, classes,
                                                                          strict=True))


def write_csv(path, observer, chain):
    path.parent.mkdir(parents=True, exist_ok=True)
    keys = sorted(observer.states)
    m = max((len(observer.eigs[k][0]) for k in keys if k in observer.eigs), default=0)
    n = chain.n
    with open(path, 'w', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(['t', *(f'theta_{i}' for i in range(1, n + 1)), 'x', 'y',
                         *(f'eig_{part}_{k}' for k in range(1, m + 1) for part in ('re', 'im'))])
        for key in keys:
            t, theta = observer.states[key]
            t -= observer.t0()
            x, y = chain.effector(theta)
            eigs = observer.eigs.get(key, (np.array([]), []))[0]
            cells = [repr(float(v)) for e in eigs for v in (e.real, e.imag)]
            cells += [''] * (2 * m - len(cells))
            writer.writerow([repr(t), *(repr(float(v)) for v in theta), repr(float(x)),
                             repr(float(y)), *cells])


def write_plot(path, observer, chain, title):
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    keys = sorted(observer.states)
    t = np.array([observer.states[k][0] for k in keys]) - observer.t0()
    theta = np.array([observer.states[k][1] for k in keys])
    effector = chain.effector(theta)
    goal = observer.goal
    fig, (ax_path, ax_angle, ax_eig) = plt.subplots(1, 3, figsize=(16, 5.2))
    for row, style, label in ((0, ':', 'arm at start'), (-1, '-', 'arm at end')):
        pts = chain.points(theta[row])
        ax_path.plot(pts[:, 0], pts[:, 1], style, color='grey', marker='o', ms=4, label=label)
    ax_path.plot(effector[:, 0], effector[:, 1], color='tab:blue', lw=2, label='effector path')
    ax_path.plot(*goal, marker='*', ms=16, color='tab:green', ls='none', label='goal')
    ax_path.set(xlabel='x (mm)', ylabel='y (mm)', title='End-effector path')
    ax_path.set_aspect('equal', adjustable='datalim')
    ax_path.grid(alpha=0.3)
    ax_path.legend(loc='best', fontsize=8)
    for i in range(chain.n):
        ax_angle.plot(t, np.degrees(theta[:, i]), label=rf'$\theta_{{{i + 1}}}$')
    ax_angle.set(xlabel='t (s)', ylabel='joint angle (deg)', title='Joint angles')
    ax_angle.grid(alpha=0.3)
    ax_angle.legend(loc='best', fontsize=8)
    eig_keys = [k for k in keys if k in observer.eigs]
    if eig_keys:
        m = max(len(observer.eigs[k][0]) for k in eig_keys)
        te = np.array([observer.states[k][0] for k in eig_keys]) - observer.t0()
        values = np.full((len(eig_keys), m), np.nan + 0j)
        for row, key in enumerate(eig_keys):
            eigs = observer.eigs[key][0]
            values[row, :len(eigs)] = eigs
        for k in range(m):
            line, = ax_eig.plot(te, values[:, k].real, label=rf'Re $\lambda_{{{k + 1}}}$')
            if np.nanmax(np.abs(values[:, k].imag)) > 1e-9:
                ax_eig.plot(te, values[:, k].imag, ls=':', color=line.get_color(),
                            label=rf'Im $\lambda_{{{k + 1}}}$')
    ax_eig.axhline(0.0, color='black', lw=0.8)
    ax_eig.set(xlabel='t (s)', ylabel='eigenvalue of A (1/s)',
               title='Eigenvalues of A (rows sorted by Re, descending)')
    ax_eig.grid(alpha=0.3)
    ax_eig.legend(loc='best', fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


# the run ----------------------------------------------------------------------------------------
class Launcher:
    def __init__(self, args, config, overrides):
        self.args, self.config, self.overrides = args, config, overrides
        self.chain = Chain(config.lengths)
        self.children = []
        self.exits = []  # every child that ended during the run, see note_exit
        self.faults = sorted(zip(args.at, args.kill_module, strict=True))  # pending (T, K)
        self.respawns = []  # pending (monotonic due time, dead Child)
        self.rejoining = {}  # restarted module index -> monotonic restart time, until released
        self.settled_since = None  # since when the monitor says: unreachable, and settled
        self.fault_time = -math.inf  # monotonic time of the last fault (kill or exit)
        self.signal = None
        self.log_dir = args.log_dir or Path(tempfile.mkdtemp(prefix='mdc-launch-'))
        self.log_dir.mkdir(parents=True, exist_ok=True)

    def environment(self):
        env = dict(os.environ)
        env['PYTHONUNBUFFERED'] = '1'
        env[params.PARENT_ENV] = str(os.getpid())  # children die with the launcher
        return env

    def set_environment(self):
        if self.args.domain_id is not None:
            os.environ['ROS_DOMAIN_ID'] = str(self.args.domain_id)
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = (
            'SUBNET' if self.args.network else 'LOCALHOST'
        )

    def start(self):
        env = self.environment()
        ros_args = []
        if self.args.params_file is not None:
            ros_args += ['--params-file', str(self.args.params_file.resolve())]
        for name, value in self.overrides.items():
            ros_args += ['-p', f'{name}:={ros_value(value)}']
        wait_for = ','.join(filter(None, ['monitor', 'launcher', self.args.wait_for]))
        physics_args = [*ros_args, '-p', f'wait_for:={wait_for}']
        self.children.append(Child('physics', 'physics', physics_args, self.log_dir, env))
        self.children.append(Child('monitor', 'monitor', ros_args, self.log_dir, env))
        indices = range(1, self.config.n_modules + 1)
        if self.args.isolation == 'threads':
            self.children.append(Child('modules', 'container', ros_args, self.log_dir, env,
                                       args=[str(i) for i in indices], node_name=False))
            return
        for i in indices:
            self.children.append(Child(f'module_{i}', 'module',
                                       [*ros_args, '-p', f'index:={i}'], self.log_dir, env))

    # faults ---------------------------------------------------------------------------------
    def run_time(self, observer):
        """Run time of the latest state, s (sim time in lockstep), or None before state 0."""
        latest = observer.latest()
        return None if latest is None else latest[1][0] - observer.t0()

    def note_exit(self, child, code, observer):
        """Record and report a child that ended during the run; queue its restart."""
        t = self.run_time(observer)
        cause = child.cause(code) + (' (scripted)' if child.scripted_kill else '')
        child.exit = dict(name=child.name, pid=child.pid, code=code, cause=cause, t=t,
                          epoch=time.time(), respawned=None)
        self.exits.append(child.exit)
        when = '' if t is None else f' at t={t:.3f} s'
        then = (f'restart in {self.args.respawn_delay:g} s' if self.args.respawn
                else 'the others carry on')
        print(f'mdc-launch: {child.name} (pid {child.pid}) {cause}{when}; {then} '
              f'(epoch {child.exit["epoch"]:.6f})', file=sys.stderr, flush=True)
        observer.reached = None  # the goal counts once reached after the fault
        self.fault_time = time.monotonic()
        self.rejoining.pop(child.index, None)
        if self.args.respawn:
            self.respawns.append((time.monotonic() + self.args.respawn_delay, child))

    def respawn(self, child, observer):
        ros_args = child.ros_args
        if child.module == 'physics':  # start from where the arm is, and continue the clock
            latest = observer.latest()
            if latest is not None:
                key, (_, theta), _, _, goal = latest
                ros_args = [*ros_args, '-p', f'initial:={ros_value(theta.tolist())}',
                            '-p', f'goal:={ros_value([float(v) for v in goal])}']
                if self.config.mode == 'lockstep':
                    observer.offset = key[0] + round(self.config.dt * 1e9)
        new = Child(child.name, child.module, ros_args, self.log_dir, self.environment(),
                    args=child.args, node_name=child.node_name, append=True)
        new.ros_args = child.ros_args
        self.children.append(new)
        child.exit['respawned'] = (new.pid, self.run_time(observer))
        if child.index is not None:
            self.rejoining[child.index] = time.monotonic()
        print(f'mdc-launch: {child.name} restarted (pid {new.pid}) (epoch {time.time():.6f})',
              file=sys.stderr, flush=True)

    def check_rejoins(self, observer, now):
        """Forget the restarted modules whose joint the physics released, or that took too long."""
        for k, since in list(self.rejoining.items()):
            if observer.released_since(k, since):
                del self.rejoining[k]
            elif now - since > REJOIN_WAIT:
                del self.rejoining[k]
                print(f'mdc-launch: module_{k} restarted {REJOIN_WAIT:g} s ago and has not '
                      'rejoined; the run no longer waits for it', file=sys.stderr, flush=True)

    def inject(self, observer):
        """SIGKILL the modules whose scripted time has come."""
        t = self.run_time(observer)
        while self.faults and t is not None and self.faults[0][0] <= t:
            at, k = self.faults.pop(0)
            target = next((c for c in self.children if c.name == f'module_{k}'), None)
            if target is None or target.process.poll() is not None:
                print(f'mdc-launch: fault at t={at:g} s skipped: module_{k} is not running',
                      file=sys.stderr, flush=True)
                continue
            target.scripted_kill = True
            os.kill(target.pid, signal.SIGKILL)
            print(f'mdc-launch: fault: SIGKILL module_{k} (pid {target.pid}) at t={t:.3f} s '
                  f'(epoch {time.time():.6f})', file=sys.stderr, flush=True)
            observer.reached = None
            self.fault_time = time.monotonic()

    def on_signal(self, signum, _frame):
        self.signal = signum

    def run(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self.on_signal)
        observer = None
        try:
            self.set_environment()
            observer = Observer(self.config)  # first, so that it sees the run from state 0
            self.start()
            code, result = self.watch(observer)
        except BaseException:
            stop_children(self.children)
            raise
        stop_children(self.children)
        if observer is not None:
            self.report(observer, code, result)
            observer.close()
        return code

    def watch(self, observer):
        started = time.monotonic()
        status_every = 0.2 if sys.stderr.isatty() else 2.0
        last_status = 0.0
        while True:
            time.sleep(0.05)
            now = time.monotonic()
            if self.signal is not None:
                return EXIT_SIGNAL[self.signal], f'stopped by {signal.Signals(self.signal).name}'
            for child in list(self.children):
                rc = child.process.poll()
                if rc is None:
                    continue
                if rc == params.EXIT_BAD_CONFIG:  # it refused its configuration: fail fast
                    print(f'\nmdc-launch: {child.name} exited with code {rc}:\n'
                          f'{child.log_tail()}', file=sys.stderr)
                    return EXIT_BAD_CONFIG, f'{child.name} exited with code {rc}'
                self.children.remove(child)
                self.note_exit(child, rc, observer)
            for due, child in list(self.respawns):
                if now >= due:
                    self.respawns.remove((due, child))
                    self.respawn(child, observer)
            self.inject(observer)
            self.check_rejoins(observer, now)
            # after a fault, give the watchdog time to act before the goal counts as reached,
            # and a restarted module time to rejoin before the run ends (at the goal or not)
            pending = (self.faults or self.respawns or self.rejoining
                       or now - self.fault_time < 2.0 * self.config.command_timeout)
            summary = observer.latest()[3] if observer.latest() is not None else {}
            # settled for SETTLED_FOR s with nothing pending: a rejoined module may move the arm
            if (summary.get('reachable') == 'False' and summary.get('settled') == 'True'
                    and not pending):
                self.settled_since = self.settled_since or now
            else:
                self.settled_since = None
            if (self.settled_since and now - self.settled_since > SETTLED_FOR
                    and not self.args.keep_running):
                return EXIT_NOT_REACHED, 'settled short of an unreachable goal'
            if observer.reached is not None and not self.args.keep_running and not pending:
                # give the monitor a moment to analyse the state that reached the goal (or a
                # later one: in realtime it analyses at analysis_rate, not every state)
                deadline = now + ANALYSIS_WAIT
                while (observer.analysis_from(observer.reached[0]) is None
                       and time.monotonic() < deadline):
                    time.sleep(0.02)
                return EXIT_REACHED, 'goal reached'
            latest = observer.latest()
            distance = None
            if latest is not None:
                _, (_, theta), _, _, goal = latest
                distance = float(np.linalg.norm(self.chain.effector(theta) - goal))
            if now - started > self.args.duration:
                at_goal = distance is not None and distance <= self.config.goal_tolerance
                code = EXIT_REACHED if at_goal else EXIT_NOT_REACHED  # --keep-running at goal
                return code, f'duration {self.args.duration:g} s over'
            if not self.args.quiet and now - last_status >= status_every:
                last_status = now
                self.status(observer, latest, distance, now - started)

    def status(self, observer, latest, distance, elapsed):
        if latest is None:
            text = f'[{elapsed:5.1f} s] waiting for /joint_states ...'
        else:
            _, (t, _), eigs, summary, _ = latest
            classes = ' '.join(eigs[1]) if eigs else '-'
            text = (f'[{elapsed:5.1f} s] t={t:7.2f} s  distance {distance:9.4f} mm  '
                    f'live {summary.get("live", "?")}/{self.config.n_modules}  '
                    f'locked {summary.get("locked", "?")}  modes: {classes}')
            if summary.get('reachable') == 'False':
                settled = ', settled' if summary.get('settled') == 'True' else ''
                text += f'  UNREACHABLE{settled}'
            down = sorted({e['name'] for e in self.exits} - {c.name for c in self.children})
            if down:
                text += '  down: ' + ','.join(down)
        if sys.stderr.isatty():
            print('\r' + text + '\x1b[K', end='', file=sys.stderr, flush=True)
        else:
            print(text, file=sys.stderr, flush=True)

    def report(self, observer, code, result):
        if sys.stderr.isatty() and not self.args.quiet:
            print(file=sys.stderr)
        c = self.config
        latest = observer.latest()
        lines = [f'mdc-launch: {result} ({c.mode}, {c.n_modules} modules, exit code {code})']
        headline = result
        if latest is not None:
            key, (t, theta), eigs, summary, goal = latest
            if observer.reached is not None:  # report the state that reached the goal
                key, t, theta = observer.reached
                eigs = observer.analysis_from(key) or eigs
            distance = float(np.linalg.norm(self.chain.effector(theta) - goal))
            lockstep = c.mode == 'lockstep'
            steps = round(t / c.dt) if lockstep else sum(k <= key for k in observer.states) - 1
            t -= observer.t0()
            clock = 'sim time' if lockstep else 'wall time since the first state'
            headline = f'{result} at t = {t:.2f} s ({steps} steps)'
            lines += [
                f'  goal ({goal[0]:g}, {goal[1]:g}) mm, distance {distance:.6g} mm '
                f'(tolerance {c.goal_tolerance:g})',
                f'  steps {steps}, t = {t:.3f} s ({clock}); {len(observer.states)} states '
                'recorded',
                '  final angles (deg): ' + ', '.join(f'{v:.4f}' for v in np.degrees(theta)),
            ]
            if eigs is not None:
                lines.append(f'  final eigenvalues (1/s): {format_eigs(*eigs)}')
            if summary:
                lines.append(f'  locked joints: {summary.get("locked")}; max |1 + gain dt '
                             f'lambda| = {summary.get("max_multiplier", "-")}')
                if summary.get('reachable') == 'False':
                    lines.append(f'  goal unreachable: {summary.get("message")}; settled: '
                                 f'{summary.get("settled")}')
        lines += self.fault_lines(observer)
        state_rate = rate(observer.state_arrivals)
        beats = {i: rate([a for a, _ in h]) for i, h in observer.heartbeats.items()}
        lines.append(f'  rates: /joint_states {state_rate:.1f} Hz; module answers '
                     + ', '.join(f'{b:.1f}' for b in beats.values()) + ' Hz ('
                     + ', '.join(f'module_{i}' for i in beats) + ')')
        if c.mode == 'realtime':
            latencies = [lat for h in observer.heartbeats.values() for _, lat in h]
            if latencies:
                lines.append('  state -> heartbeat latency: median '
                             f'{1e3 * np.median(latencies):.2f} ms, '
                             f'p95 {1e3 * np.percentile(latencies, 95):.2f} ms')
        if self.args.record is not None:
            write_csv(self.args.record, observer, self.chain)
            lines.append(f'  recorded {len(observer.states)} samples to {self.args.record}')
        if self.args.plot is not None:
            title = (f'MDC, {c.n_modules} modules ({c.mode}), gain {c.gain:g}, dt {c.dt:g} s, '
                     f'goal ({observer.goal[0]:g}, {observer.goal[1]:g}) mm: {headline}')
            write_plot(self.args.plot, observer, self.chain, title)
            lines.append(f'  plot: {self.args.plot}')
        lines.append(f'  logs: {self.log_dir}')
        print('\n'.join(lines), flush=True)

    def fault_lines(self, observer):
        """The summary's account of every child that ended, during the run and at shutdown."""
        lines = []
        if self.exits or self.args.kill_module:
            reached = None if observer.reached is None else observer.reached[1] - observer.t0()
            survived = sum(reached is not None and (e['t'] or 0.0) <= reached
                           for e in self.exits)
            scripted = sum('(scripted)' in e['cause'] for e in self.exits)
            lines.append(f'  faults: {len(self.exits)} ({scripted} scripted kills, '
                         f'{len(self.exits) - scripted} other exits), {survived} survived '
                         '(the goal was reached after them)')
            for e in self.exits:
                when = '' if e['t'] is None else f' at t={e["t"]:.3f} s'
                again = 'not restarted'
                if e['respawned'] is not None:
                    pid, t = e['respawned']
                    again = f'restarted as pid {pid}' + ('' if t is None else f' at t={t:.3f} s')
                lines.append(f'    {e["name"]} (pid {e["pid"]}) {e["cause"]}{when}; {again}')
        lines.append('  children at shutdown: ' + ', '.join(
            f'{c.name} {c.cause(c.process.returncode)}' for c in self.children))
        return lines


def main(argv=None):
    args = parse_args(argv)
    try:
        config, overrides = resolve(args)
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
    except params.ConfigError as error:
        print(f'mdc-launch: bad configuration: {error}', file=sys.stderr)
        return EXIT_BAD_CONFIG
    return Launcher(args, config, overrides).run()


if __name__ == '__main__':
    sys.exit(main())
