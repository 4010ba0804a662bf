"""The measured systems: the bare-rclpy baseline and the MDC runtime, each at one n.

A scenario starts its processes with ``start(group, n)``, the observer watches the commands
of up to ``nodes.common.WATCHED`` modules, and ``measure`` turns what it saw into one flat
record (rates in Hz, latencies in ms, CPU in % of one core, memory in MB). Which started
process is what is told by its command line (``ROLES``), so a launcher's children are found and
measured too.

- ``baseline``: ``bench.source`` (joint states at 100 Hz) and n ``bench.echo`` processes;
- ``baseline-threads``: the same source and one ``bench.echo`` process hosting n echo nodes;
- ``baseline-lockstep``: the source in lockstep with n echo processes;
- ``baseline-containers``: the same source and K ``bench.echo`` processes, each hosting a
  contiguous run of the n echo nodes (K = ``CONTAINERS``, the cores here): the ceiling of
  ``containers``;
- ``baseline-relay`` / ``baseline-relay-lockstep``: the source (at 100 Hz, or in lockstep) and n
  ``bench.echo --relay`` processes, bare rclpy nodes that send and read what a
  neighbour-topology module does (its joint, two relays in, two relays and the command out, by
  the runtime's stamp rule) with no maths: the ceiling of ``process`` and ``lockstep``, what
  bare rclpy does with the same number of messages and processes;
- ``process`` / ``threads`` / ``lockstep``: ``mdc-launch`` (physics, monitor, modules) in realtime
  with one process per module, in realtime with every module in one container, and in lockstep,
  on its default transport (loopback UDP, no shared memory); ``containers`` the runtime with
  ``--isolation containers`` (K = ``CONTAINERS`` containers); ``process-shm`` and ``lockstep-shm``
  the same with ``--transport shm`` (Fast DDS shared memory), the cost of the transport choice;
  all of them in the neighbour topology (the default); ``process-global`` and
  ``lockstep-global`` are ``process`` and ``lockstep`` with ``--topology global`` (every module
  reads ``/joint_states``), the cost of the topology choice; ``lockstep-containers`` lockstep
  with ``--isolation containers``;
- ``modules-process`` / ``modules-threads``: the MDC module nodes alone (one process each, or one
  container) fed by the bare source instead of the physics node, which tells the modules' limit
  from the physics node's (global topology: the source publishes ``/joint_states`` only);
- ``modules-physics``: one process per module fed by the runtime's physics node, with no monitor
  and no launcher: the modules and the physics together, without the observers;
  ``modules-physics-lockstep`` the same in lockstep (the control loop alone);
- ``hosts-2``: physics, monitor and the bench observer on one host, the n modules (one process
  each, realtime, neighbour topology) on another: two network namespaces and a veth pair
  (``bench.netns``, the fault tests' setup; needs root); ``hosts-1`` the same processes all on
  the first host, with the same DDS setup, next to it;
- ``process-spatial`` / ``lockstep-spatial``: ``process-global`` and ``lockstep-global`` with the
  spatial arm (``--dof-per-module 2``, docs/spatial.md); not in the full plan (run them with
  ``--systems``), its body holds 60 modules.
"""

import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..interface import params
from ..launch.config import cores
from ..launch.rosenv import free_domain, ros_env
from ..launch.system import container_runs
from ..nodes.common import watched_modules
from ..sim.world import MAX_LINKS
from .harness import (
    CpuClock,
    ObserverError,
    ProcessGroup,
    concurrent_load,
    others_snapshot,
    percentiles_ms,
    python_module,
    read_events,
    rss_mb,
    runtime_actions,
)
from .netns import Netns, NetnsUnavailable

STATE_RATE = 100.0
"""Target rate of ``/joint_states`` and so of every module's commands, Hz."""
CONTAINERS = cores()
"""K, the container processes of ``containers`` and ``baseline-containers``: the launcher's
default, one per core."""

ROLES = (
    ('observer', 'mdc_ros.bench.observer'),
    ('modules', 'mdc_ros.bench.echo'),
    ('modules', 'mdc_ros.nodes.module'),
    ('modules', 'mdc_ros.nodes.container'),
    ('state', 'mdc_ros.bench.source'),
    ('state', 'mdc_ros.nodes.physics'),
    ('monitor', 'mdc_ros.nodes.monitor'),
    ('launcher', 'mdc_ros.launch'),
)


@dataclass(frozen=True)
class Settings:
    """How long to measure, s, and where the processes' logs go."""

    warmup: float = 3.0
    window: float = 8.0
    ready_timeout: float = 90.0
    executor: str = 'events'
    log_dir: Path = Path('/tmp')


def role_of(proc):
    try:
        cmdline = ' '.join(proc.cmdline())
    except Exception:  # gone, or a zombie
        return None
    for role, marker in ROLES:
        if marker in cmdline:
            return role
    return 'launcher' if 'mdc-launch' in cmdline else None


# the systems -------------------------------------------------------------------------------------
def start_baseline(group, n, settings, threads=False, lockstep=False, containers=0,
                   relay=False):
    source = ['--lockstep'] if lockstep else ['--rate', STATE_RATE]
    group.start(python_module('mdc_ros.bench.source', n, *source))
    if relay:  # one process each, on the runtime modules' executor
        for i in range(1, n + 1):
            group.start(python_module('mdc_ros.bench.echo', i, '--relay', n,
                                      '--executor', settings.executor))
    elif threads or containers:
        for run in container_runs(n, min(containers, n)) if containers else [range(1, n + 1)]:
            group.start(python_module('mdc_ros.bench.echo', *run,
                                      '--executor', settings.executor))
    else:
        for i in range(1, n + 1):
            group.start(python_module('mdc_ros.bench.echo', i, '--executor', settings.executor))


def module_params(n, mode='realtime', topology='neighbour'):
    """The shared parameters of n module nodes, as ``--ros-args`` (what the launcher passes)."""
    lengths = ','.join(['100.0'] * n)
    return ['-r', '__ns:=/mdc', '-p', f'n_modules:={n}', '-p', f'lengths:=[{lengths}]',
            '-p', f'mode:={mode}', '-p', f'topology:={topology}']


def start_modules(group, n, settings, threads=False, physics=None, mode='realtime'):
    """The MDC module nodes fed by the bare source (which publishes ``/joint_states`` only: the
    modules then run in the global topology), or by ``physics`` (a program name) in ``mode``."""
    topology = 'global' if physics is None else 'neighbour'
    if physics is None:
        group.start(python_module('mdc_ros.bench.source', n, '--rate', STATE_RATE))
    else:
        initial = ','.join(['0.1'] * n)  # a bent arm, away from the goal and from singularities
        group.start(python_module(physics, '--ros-args', '-r', '__node:=physics',
                                  *module_params(n, mode, topology), '-p',
                                  f'initial:=[{initial}]',
                                  '-p', f'state_rate:={STATE_RATE}'))
    if threads:
        group.start(python_module('mdc_ros.nodes.container', *range(1, n + 1), '--executor',
                                  settings.executor, '--ros-args',
                                  *module_params(n, mode, topology)))
    else:
        for i in range(1, n + 1):
            group.start(python_module('mdc_ros.nodes.module', '--ros-args', '-r',
                                      f'__node:=module_{i}', '-p', f'index:={i}',
                                      *module_params(n, mode, topology)))


def start_runtime(group, n, settings, mode='realtime', isolation='process', domain_id=0,
                  transport='udp', topology='neighbour', dof=1):
    isolation_args = [] if isolation == 'process' else ['--isolation', isolation]
    if isolation == 'containers':
        isolation_args += ['--containers', min(CONTAINERS, n)]
    arm = f'-dof{dof}' if dof != 1 else ''
    log_dir = settings.log_dir / f'launch-{mode}-{isolation}-{transport}-{topology}{arm}-{n}'
    group.log_dirs.append(log_dir)
    group.start(python_module(
        'mdc_ros.launch', '--modules', n, '--mode', mode, *isolation_args,
        '--state-rate', STATE_RATE, '--domain-id', domain_id, '--keep-running', '--quiet',
        '--duration', 3600, '--transport', transport, '--topology', topology,
        '--dof-per-module', dof, '--log-dir', log_dir,
    ))


class NetnsGroup(ProcessGroup):
    """A ``ProcessGroup`` on two hosts (``bench.netns``): ``start(..., side=)`` runs a
    command inside host ``a`` (the default) or ``b``; ``stop`` also deletes the namespaces."""

    def __init__(self, domain_id, log_dir, log_path):
        self.netns = Netns(log_dir)
        try:
            self.netns.wait_ready()
        except BaseException:
            self.netns.close()
            raise
        self.domain_id = domain_id
        super().__init__(None, log_path)

    def start(self, cmd, stdout=None, stdin=subprocess.DEVNULL, side='a'):
        self.env = self.netns.env(side, self.domain_id)
        return super().start([*self.netns.exec_prefix(side), *cmd], stdout, stdin)

    def stop(self):
        try:
            return super().stop()
        finally:
            self.netns.close()


def start_hosts(group, n, settings, modules_side):
    """Physics and monitor on host a, the n module processes on ``modules_side``."""
    initial = ','.join(['0.1'] * n)
    shared = module_params(n, 'realtime', 'neighbour')
    group.start(python_module('mdc_ros.nodes.physics', '--ros-args', '-r', '__node:=physics',
                              *shared, '-p', f'initial:=[{initial}]',
                              '-p', f'state_rate:={STATE_RATE}'))
    group.start(python_module('mdc_ros.nodes.monitor', '--ros-args', '-r', '__node:=monitor',
                              *shared))
    for i in range(1, n + 1):
        group.start(python_module('mdc_ros.nodes.module', '--ros-args', '-r',
                                  f'__node:=module_{i}', '-p', f'index:={i}', *shared),
                    side=modules_side)


SYSTEMS = {
    'baseline': lambda g, n, s, d: start_baseline(g, n, s),
    'baseline-threads': lambda g, n, s, d: start_baseline(g, n, s, threads=True),
    'baseline-lockstep': lambda g, n, s, d: start_baseline(g, n, s, lockstep=True),
    'baseline-containers': lambda g, n, s, d: start_baseline(g, n, s, containers=CONTAINERS),
    'baseline-relay': lambda g, n, s, d: start_baseline(g, n, s, relay=True),
    'baseline-relay-lockstep': lambda g, n, s, d: start_baseline(g, n, s, lockstep=True,
                                                                 relay=True),
    'modules-process': lambda g, n, s, d: start_modules(g, n, s),
    'modules-threads': lambda g, n, s, d: start_modules(g, n, s, threads=True),
    'modules-physics': lambda g, n, s, d: start_modules(g, n, s, physics='mdc_ros.nodes.physics'),
    'modules-physics-lockstep': lambda g, n, s, d: start_modules(
        g, n, s, physics='mdc_ros.nodes.physics', mode='lockstep'),
    'process': lambda g, n, s, d: start_runtime(g, n, s, domain_id=d),
    'threads': lambda g, n, s, d: start_runtime(g, n, s, isolation='threads', domain_id=d),
    'containers': lambda g, n, s, d: start_runtime(g, n, s, isolation='containers',
                                                   domain_id=d),
    'lockstep': lambda g, n, s, d: start_runtime(g, n, s, mode='lockstep', domain_id=d),
    'lockstep-containers': lambda g, n, s, d: start_runtime(g, n, s, mode='lockstep',
                                                            isolation='containers', domain_id=d),
    'process-shm': lambda g, n, s, d: start_runtime(g, n, s, domain_id=d, transport='shm'),
    'lockstep-shm': lambda g, n, s, d: start_runtime(g, n, s, mode='lockstep', domain_id=d,
                                                     transport='shm'),
    'process-global': lambda g, n, s, d: start_runtime(g, n, s, domain_id=d, topology='global'),
    'lockstep-global': lambda g, n, s, d: start_runtime(g, n, s, mode='lockstep', domain_id=d,
                                                        topology='global'),
    'process-spatial': lambda g, n, s, d: start_runtime(g, n, s, domain_id=d,
                                                        topology='global', dof=2),
    'lockstep-spatial': lambda g, n, s, d: start_runtime(g, n, s, mode='lockstep', domain_id=d,
                                                         topology='global', dof=2),
    'hosts-1': lambda g, n, s, d: start_hosts(g, n, s, 'a'),
    'hosts-2': lambda g, n, s, d: start_hosts(g, n, s, 'b'),
}
HOSTS_SYSTEMS = ('hosts-1', 'hosts-2')


PHYSICS_SYSTEMS = ('modules-physics', 'modules-physics-lockstep', 'process', 'threads',
                   'containers', 'lockstep-containers',
                   'lockstep', 'process-shm', 'lockstep-shm', 'process-global', 'lockstep-global',
                   *HOSTS_SYSTEMS, 'process-spatial', 'lockstep-spatial')
"""The systems that run the PyBullet physics node (and so its size limit)."""
SIM_TIME_SYSTEMS = ('modules-physics-lockstep', 'lockstep', 'lockstep-shm', 'lockstep-global',
                    'lockstep-containers',
                    'lockstep-spatial')
"""The systems whose states are stamped with sim time: no wall-clock latency from the stamps."""


# one measurement ---------------------------------------------------------------------------------
def _mean(values):
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else None


def _max(values):
    values = [v for v in values if v is not None]
    return float(np.max(values)) if values else None


def measure(system, n, settings, progress=print):
    """Run ``system`` with ``n`` modules, measure one window, stop it; return one record."""
    domain_id = free_domain()
    settings.log_dir.mkdir(parents=True, exist_ok=True)
    watched = watched_modules(n)
    record = {'system': system, 'n': n, 'domain_id': domain_id, 'observed': watched}
    if system.endswith('containers'):
        record['containers'] = min(CONTAINERS, n)
    started = time.monotonic()
    log_path = settings.log_dir / f'{system}-{n}.log'
    if system in HOSTS_SYSTEMS:
        try:
            group = NetnsGroup(domain_id, settings.log_dir, log_path)
        except (NetnsUnavailable, RuntimeError, subprocess.SubprocessError) as error:
            record.update(error=f'needs two network namespaces: {error}', exit_codes=[],
                          wall_s=0.0)
            return record
    else:
        group = ProcessGroup(ros_env(domain_id, settings.log_dir), log_path)
    refusal = None
    if not system.startswith('baseline') and n > params.MAX_MODULES:
        refusal = (f'refused by the runtime: n_modules must be in [1, {params.MAX_MODULES}] '
                   '(interface.params.MAX_MODULES)')
    elif system in PHYSICS_SYSTEMS and n * (2 if 'spatial' in system else 1) > MAX_LINKS:
        refusal = (f'refused by the physics stand-in: pybullet 3.2.7 moves at most {MAX_LINKS} '
                   'links in one body (sim.world.MAX_LINKS; a spatial module has 2)')
    if refusal:
        record.update(error=refusal, exit_codes=[], wall_s=0.0)
        group.log.close()
        return record
    try:
        SYSTEMS[system](group, n, settings, domain_id)
        observer = group.start(
            python_module('mdc_ros.bench.observer', *watched, '--warmup', settings.warmup,
                          '--window', settings.window, '--ready-timeout', settings.ready_timeout,
                          '--executor', 'single'),
            stdout=subprocess.PIPE,
        )
        deadline = time.monotonic() + settings.ready_timeout + settings.warmup
        deadline += settings.window + 30.0
        def died():
            return group.first_exit(exclude=(observer,))

        for event in read_events(observer, deadline, died):
            if event['event'] == 'ready':
                record['ready_after_s'] = round(time.monotonic() - started, 2)
                record['heard'] = event['heard']
                processes = {}
                for proc in group.descendants():
                    processes.setdefault(role_of(proc), []).append(proc)
                everyone = [p for ps in processes.values() for p in ps]
                clock = CpuClock(everyone)
            elif event['event'] == 'start':
                clock.start()
                before = others_snapshot({p.pid for p in everyone})
            elif event['event'] == 'result':
                cpu = clock.stop()
                after = others_snapshot({p.pid for p in everyone})
                record.update(summarize(event, processes, cpu, n))
                if system in SIM_TIME_SYSTEMS:  # only the turnaround counts
                    record['latency_ms']['publish'] = percentiles_ms([])
                    record['latency_ms']['receive'] = percentiles_ms([])
                record['concurrent'] = concurrent_load(before, after, event['window_s'])
                break
    except ObserverError as error:
        record['error'] = str(error)
    finally:
        record['exit_codes'] = group.stop()
        record['wall_s'] = round(time.monotonic() - started, 2)
    if system in PHYSICS_SYSTEMS:  # the runtime's own actions: a bench kills no module
        record['false_actions'] = runtime_actions([group.log_path, *group.log_dirs])
    return record


def summarize(event, processes, cpu, n):
    """The record's figures from the observer's result and the processes' CPU and memory."""
    modules = event['modules']
    unheard = sorted(int(i) for i, m in modules.items() if m['rate_hz'] is None)
    rates = {int(i): m['rate_hz'] for i, m in modules.items() if m['rate_hz'] is not None}
    publish = [v for m in modules.values() for v in m['publish_ns']]
    receive = [v for m in modules.values() for v in m['receive_ns']]
    turnaround = [v for m in modules.values() for v in m['turnaround_ns']]
    module_procs = processes.get('modules', [])
    module_cpu = [cpu.get(p.pid) for p in module_procs]
    modules_total = float(sum(c or 0.0 for c in module_cpu))
    memory = [rss_mb(p) for p in module_procs]
    share = max(n, 1) / max(len(module_procs), 1)  # modules per process
    rss = [m[0] for m in memory]
    uss = [m[1] for m in memory]
    role_cpu = {
        role: round(sum(cpu.get(p.pid) or 0.0 for p in procs), 1)
        for role, procs in processes.items() if role != 'modules'
    }
    states = event['states']['rate_hz']
    # ms of CPU per state and module: what one module costs for one state it answers
    per_state = (10.0 * modules_total / n / states) if module_cpu and states else None
    return {
        'window_s': event['window_s'],
        'ages_ms': event.get('ages_ms', {}),
        'module_processes': len(module_procs),
        'rate_hz': {
            'mean': _mean(rates.values()),
            # the slowest is unknown while a watched module was never heard
            'min': min(rates.values()) if rates and not unheard else None,
            'per_module': rates,
        },
        'unheard': unheard,
        'state_rate_hz': event['states']['rate_hz'],
        'latency_ms': {
            'publish': percentiles_ms(publish),
            'receive': percentiles_ms(receive),
            'turnaround': percentiles_ms(turnaround),
            'samples': len(publish),
        },
        'cpu_percent': {
            'per_module': modules_total / n if module_cpu else None,
            'per_process': _mean(module_cpu),
            'modules_total': modules_total,
            **role_cpu,
        },
        'cpu_ms_per_state_per_module': per_state,
        'rss_mb': {
            'per_process': _mean(rss),
            'max_process': _max(rss),
            'per_module': _mean(rss) / share if rss else None,
            'uss_per_process': _mean(uss),
        },
    }
