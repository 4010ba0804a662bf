"""The run: start the children, watch them and the arm, inject faults, restart, end, report.

The verdict is the protocol's (``protocol.RunVerdict``, fed by the observer): this loop adds
what only the supervisor knows (which process ended, which restart is queued or not rejoined
yet) and carries out the decision.
"""

import math
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

from ..interface import params
from ..interface.process import EXIT_BAD_CONFIG, PARENT_ENV
from ..protocol import ALL_BRAKED, REACHED, UNREACHABLE
from . import report
from .config import ros_value
from .observer import Observer
from .supervisor import (
    Child,
    ShmSegments,
    check_no_shared_memory,
    module_index,
    stop_processes,
    transport_env,
)

EXIT_REACHED, EXIT_NOT_REACHED, EXIT_ALL_BRAKED = 0, 1, 3
EXIT_SIGNAL = {signal.SIGINT: 130, signal.SIGTERM: 143}
EXIT_OF = {REACHED: EXIT_REACHED, UNREACHABLE: EXIT_NOT_REACHED, ALL_BRAKED: EXIT_ALL_BRAKED}
ANALYSIS_WAIT = 3.0
"""s the launcher waits, at the goal, for the monitor's analysis of the state that reached it
(or of a later state)."""
REJOIN_WAIT = 15.0
"""s (wall) a restarted process may take to rejoin before the run may end without it; a new
Python/rclpy process took 1-4 s on a loaded 2-core machine."""
SHM_NOTE_PERIOD = 2.0
"""s between two looks at the shared-memory segments the children map."""


class Launcher:
    def __init__(self, args, config, overrides):
        self.args, self.config, self.overrides = args, config, overrides
        self.chain = params.chain_of(config)
        self.children = []
        self.exits = []  # every child that ended during the run, see note_exit
        self.faults = sorted(zip(args.at, args.kill_module, strict=True))  # pending (T, K)
        self.respawns = []  # pending (monotonic due time, dead Child)
        self.rejoining = {}  # restarted name -> monotonic restart time, until it rejoined
        self.physics_first_key = None  # key of the restarted physics' first state
        self.signal = None
        self.log_dir = args.log_dir or Path(tempfile.mkdtemp(prefix='mdc-launch-'))
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.shm = ShmSegments()
        self.env = None

    def environment(self):
        if self.env is None:
            env = transport_env(os.environ, self.args.transport, self.log_dir, self.args.network)
            if self.args.domain_id is not None:
                env['ROS_DOMAIN_ID'] = str(self.args.domain_id)
            env['PYTHONUNBUFFERED'] = '1'
            # one BLAS thread per process: the nodes' matrices are small, and OpenBLAS' threads
            # made a 48 x 48 SVD take 48 ms here instead of 0.3 ms, against the control loop
            for name in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS'):
                env.setdefault(name, '1')
            env[PARENT_ENV] = str(os.getpid())  # children die with the launcher
            self.env = env
        return self.env

    def start(self):
        env = self.environment()
        ros_args = []
        if self.args.params_file is not None:
            ros_args += ['--params-file', str(self.args.params_file.resolve())]
        for name, value in self.overrides.items():
            ros_args += ['-p', f'{name}:={ros_value(value)}']
        # lockstep: state 0 goes out once these nodes read /joint_states (the recorder's bag
        # then holds the run from state 0)
        recorder = 'recorder' if self.args.bag is not None else ''
        # threads, neighbour: the container reads /joint_states and hands each module its own
        # joint (nodes.container), so the physics sends one message per state, not n + 1
        container = self.args.isolation == 'threads' and self.config.topology == 'neighbour'
        wait_for = ','.join(filter(None, ['monitor', 'launcher', recorder,
                                          'container' if container else '',
                                          self.args.wait_for]))
        physics_args = [*ros_args, '-p', f'wait_for:={wait_for}']
        if container:
            physics_args += ['-p', 'joint_state_topics:=false']
        if recorder:
            bag = ros_value(str(self.args.bag.resolve()))
            self.children.append(Child(recorder, recorder, [*ros_args, '-p', f'bag:={bag}'],
                                       self.log_dir, env))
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

    def running_modules(self):
        """Names of the modules whose process runs (every one while the container runs)."""
        if self.args.isolation == 'threads':
            if any(c.name == 'modules' for c in self.children):
                return [f'module_{i}' for i in range(1, self.config.n_modules + 1)]
            return []
        return [c.name for c in self.children if c.index is not None]

    def hold_joining(self, observer, since, why):
        """Hold the verdict until every running module has joined (the physics drives its
        joint), at most ``REJOIN_WAIT`` s after ``since``."""
        for name in self.running_modules():
            if name not in self.rejoining:
                self.rejoining[name] = since
                observer.watch_rejoin(module_index(name))
                observer.tell('hold', name, why)

    # faults ---------------------------------------------------------------------------------
    def run_time(self, observer):
        """Run time of the latest state, s (sim time in lockstep), or None before state 0."""
        state = observer.latest().state
        return None if state is None else state.t - observer.t0()

    def note_exit(self, child, code, observer):
        """Record and report a child that ended during the run; queue its restart."""
        if child.module == 'recorder':  # outside the loop: no fault, and its directory is taken
            print(f'mdc-launch: recorder (pid {child.pid}) {child.cause(code)}; the run goes on '
                  f'unrecorded (see {child.log_path})', file=sys.stderr, flush=True)
            return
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
        now = time.monotonic()
        observer.tell('on_fault', now)  # the goal counts once reached after the fault
        self.rejoining.pop(child.name, None)
        observer.tell('resolve', child.name, now)
        if self.args.respawn:
            self.respawns.append((now + self.args.respawn_delay, child))
            observer.tell('hold', child.name, 'restart queued')

    def respawn(self, child, observer):
        ros_args = child.ros_args
        now = time.monotonic()
        if child.module == 'physics':  # start from where the arm is, and continue the clock
            snapshot = observer.latest()
            if snapshot.state is not None:
                ros_args = [*ros_args, '-p',
                            f'initial:={ros_value(snapshot.state.theta.tolist())}',
                            '-p', f'goal:={ros_value([float(v) for v in snapshot.goal])}']
            self.physics_first_key = observer.physics_restarted(self.config.dt)
        new = Child(child.name, child.module, ros_args, self.log_dir, self.environment(),
                    args=child.args, node_name=child.node_name, append=True)
        new.ros_args = child.ros_args
        self.children.append(new)
        child.exit['respawned'] = (new.pid, self.run_time(observer))
        self.rejoining[child.name] = now
        if child.index is not None:
            observer.watch_rejoin(child.index)
        observer.tell('hold', child.name, 'restarted, not rejoined')
        print(f'mdc-launch: {child.name} restarted (pid {new.pid}) (epoch {time.time():.6f})',
              file=sys.stderr, flush=True)

    def rejoined(self, name, since, observer):
        """A restarted module rejoined when the physics says its joint is driven again; a
        restarted physics when it has stepped past its first state (lockstep: every module
        answered it, or was braked), and then its modules rejoin it as restarted ones do
        (``check_rejoins``)."""
        if name == 'physics':
            state = observer.latest().state
            return state is not None and state.key > self.physics_first_key
        if module_index(name) is not None:
            return observer.rejoined(module_index(name), since)
        # the monitor (the verdict checks its summaries' age) or the modules' container (its
        # modules then join one by one)
        return True

    @staticmethod
    def forget_rejoin(name, observer):
        if module_index(name) is not None:
            observer.forget_rejoin(module_index(name))

    def check_rejoins(self, observer, now):
        for name, since in list(self.rejoining.items()):
            if self.rejoined(name, since, observer):
                del self.rejoining[name]
                self.forget_rejoin(name, observer)
                observer.tell('resolve', name, now)
                if name in ('physics', 'modules'):  # now each module (re)joins
                    self.hold_joining(observer, since, f'joining the restarted {name}')
            elif now - since > REJOIN_WAIT:
                del self.rejoining[name]
                self.forget_rejoin(name, observer)
                observer.tell('resolve', name, now)
                print(f'mdc-launch: {name} has not (re)joined {REJOIN_WAIT:g} s after its '
                      '(re)start; the run no longer waits for it', file=sys.stderr, flush=True)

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
            observer.tell('on_fault', time.monotonic())

    def on_signal(self, signum, _frame):
        self.signal = signum

    # the loop -------------------------------------------------------------------------------
    def run(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self.on_signal)
        observer = None
        try:
            # the observer is a participant too, on the same transport
            own = {k: v for k, v in self.environment().items() if k != PARENT_ENV}
            os.environ.clear()
            os.environ.update(own)
            record = self.args.record is not None or self.args.plot is not None
            observer = Observer(self.config, record=record)  # first: it sees state 0
            if self.args.transport == 'udp':
                try:
                    check_no_shared_memory()
                except RuntimeError as error:
                    observer.close()
                    print(f'mdc-launch: {error}', file=sys.stderr)
                    return EXIT_BAD_CONFIG
            self.start()
            # a module is joining until the physics drives its joint (realtime holds it until
            # its first answer): no verdict before, however slowly the processes start
            self.hold_joining(observer, time.monotonic(), 'joining')
            code, result = self.watch(observer)
        except BaseException:
            self.stop()
            raise
        self.stop()
        if observer is not None:
            observer.close()  # no callback changes what the report reads from here on
            if sys.stderr.isatty() and not self.args.quiet:
                print(file=sys.stderr)
            lines = report.summary_lines(self, observer, code, result)
            removed = self.shm.clean()
            if removed:
                lines.append(f'  removed {removed} stale shared-memory file(s) of our processes')
            if self.args.bag is not None:
                from ..nodes.recorder import describe  # rosbags only for a recording

                lines.append(f'  recorded bag {self.args.bag} ({describe(self.args.bag)})')
            lines.append(f'  logs: {self.log_dir}')
            print('\n'.join(lines), flush=True)
        return code

    def stop(self):
        self.shm.note(c.pid for c in self.children if c.process.poll() is None)
        # the recorder last: the bag then holds everything the others published
        last = [c.process for c in self.children if c.module == 'recorder']
        stop_processes([c.process for c in self.children if c.module != 'recorder'])
        stop_processes(last)

    def watch(self, observer):
        started = time.monotonic()
        status_every = 0.2 if sys.stderr.isatty() else 2.0
        last_status = last_shm = -math.inf
        while True:
            time.sleep(0.05)
            now = time.monotonic()
            if self.signal is not None:
                return EXIT_SIGNAL[self.signal], f'stopped by {signal.Signals(self.signal).name}'
            if now - last_shm > SHM_NOTE_PERIOD and self.args.transport == 'shm':
                last_shm = now
                self.shm.note(c.pid for c in self.children)
            for child in list(self.children):
                rc = child.process.poll()
                if rc is None:
                    continue
                if rc == EXIT_BAD_CONFIG:  # it refused its configuration: fail fast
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
            with observer.lock:
                decision = observer.verdict.decide(now, faults_to_come=len(self.faults))
            if decision.verdict != 'running' and not self.args.keep_running:
                if decision.verdict == REACHED:
                    # give the monitor a moment to analyse the state that reached the goal (or
                    # a later one: in realtime it analyses at analysis_rate, not every state)
                    deadline = now + ANALYSIS_WAIT
                    while observer.reached_analysis is None and time.monotonic() < deadline:
                        time.sleep(0.02)
                return EXIT_OF[decision.verdict], decision.reason
            if now - started > self.args.duration:
                if self.args.keep_running and decision.verdict != 'running':
                    return EXIT_OF[decision.verdict], (f'duration {self.args.duration:g} s '
                                                       f'over; {decision.reason}')
                load = observer.latest().physics or {}
                if load.get('message', '').startswith('overloaded'):  # alive, but behind
                    return EXIT_NOT_REACHED, (f'duration {self.args.duration:g} s over, '
                                              f'{load["message"]}')
                return EXIT_NOT_REACHED, f'duration {self.args.duration:g} s over'
            if not self.args.quiet and now - last_status >= status_every:
                last_status = now
                down = sorted({e['name'] for e in self.exits} - {c.name for c in self.children})
                report.show(report.status_line(observer.latest(), self.chain,
                                               self.config.n_modules, now - started, down,
                                               decision, observer.t0()))

    def fault_lines(self, observer):
        """The summary's account of every child that ended, during the run and at shutdown."""
        lines = []
        if self.exits or self.args.kill_module:
            reached = None if observer.reached is None else observer.reached[0].t - observer.t0()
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
