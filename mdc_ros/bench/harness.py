"""Start a ROS system, watch it with the observer, measure its processes, and reap everything.

Every process runs with a random ``ROS_DOMAIN_ID`` (1..101) on loopback UDP (the runtime's
default transport), so that runs do not see each other or anything else on the machine.
Processes are stopped by pid (SIGINT, then SIGTERM, then SIGKILL: the launcher's
``stop_processes``) and always waited for, whatever happened.
"""

import json
import os
import re
import select
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import psutil

from ..launch.rosenv import free_domain, ros_env
from ..launch.supervisor import stop_processes


def python_module(name, *args):
    """The command line that runs ``python -m name args`` with this interpreter."""
    return [sys.executable, '-m', name, *[str(a) for a in args]]


@dataclass
class Role:
    """Which processes of a run are what: ``modules`` are the measured ones."""

    modules: list = field(default_factory=list)
    others: dict = field(default_factory=dict)


class ProcessGroup:
    """Processes started for one run; ``stop`` reaps every one of them, by pid."""

    def __init__(self, env, log_path):
        self.env = env
        self.log_path = Path(log_path)
        self.log = open(log_path, 'ab')  # closed in stop()
        self.procs = []
        self.log_dirs = []  # where a launcher started here writes its children's logs

    def start(self, cmd, stdout=None, stdin=subprocess.DEVNULL):
        proc = subprocess.Popen(
            cmd, env=self.env, stdin=stdin,
            stdout=self.log if stdout is None else stdout, stderr=self.log,
        )
        self.procs.append(proc)
        return proc

    def first_exit(self, exclude=()):
        """'<command> exited with code c' for the first process that ended, else None."""
        for proc in self.procs:
            if proc not in exclude and proc.poll() is not None:
                command = ' '.join(map(str, proc.args[:6]))
                return f'{command} ... exited with code {proc.returncode}'
        return None

    def descendants(self):
        """Every live process started here and their children, as psutil.Process."""
        found = []
        for proc in self.procs:
            try:
                parent = psutil.Process(proc.pid)
                found.append(parent)
                found.extend(parent.children(recursive=True))
            except psutil.NoSuchProcess:
                pass
        return found

    def stop(self):
        """Stop every process started here and the children they left (a launcher's), by pid,
        with ``launch.supervisor.stop_processes``; their return codes, in start order."""
        orphans = [p.pid for p in self.descendants() if p.pid not in {q.pid for q in self.procs}]
        stop_processes(list(reversed(self.procs)))
        stop_processes(orphans)  # children of a launcher that did not reap them
        self.log.close()
        return [p.returncode for p in self.procs]


PHYSICS_COUNTS = re.compile(r'late holds (\d+), refused answers (\d+)')


def runtime_actions(paths):
    """What the runtime did against its modules in a run, counted in its logs (``paths``: log
    files and folders of them): ``route_arounds`` (a module took a neighbour for dead and routed
    around it) and ``brakes`` (the physics braked a joint), one log line each, and the
    physics' own counts of ``late_holds`` (a joint held because its module's answers were too
    old) and ``refused_answers``, from its shutdown line (None where no physics reported one:
    a killed physics says nothing). A bench run kills no module, so every one of these is a
    false action: taken against a module whose process was alive."""
    counts = {'route_arounds': 0, 'brakes': 0, 'late_holds': None, 'refused_answers': None}
    files = []
    for path in map(Path, paths):
        files += sorted(path.glob('*.log')) if path.is_dir() else [path] if path.exists() else []
    for file in files:
        text = file.read_text(errors='replace')
        counts['route_arounds'] += text.count(': routed around (through')
        counts['brakes'] += len(re.findall(r'\] \[[\w.]*physics\]: \S.* braked at state \d+',
                                           text))
        for match in PHYSICS_COUNTS.finditer(text):
            for key, value in zip(('late_holds', 'refused_answers'), match.groups(), strict=True):
                counts[key] = (counts[key] or 0) + int(value)
    return counts


class CpuClock:
    """CPU time of processes between ``start`` and ``stop``, as % of one core."""

    def __init__(self, processes):
        self.processes = processes
        self.start_cpu, self.start_wall = {}, None

    @staticmethod
    def _cpu(proc):
        try:
            t = proc.cpu_times()
            return t.user + t.system
        except psutil.NoSuchProcess:
            return None

    def start(self):
        self.start_wall = time.monotonic()
        self.start_cpu = {p.pid: self._cpu(p) for p in self.processes}

    def stop(self):
        """{pid: cpu %}, over the interval (None for processes gone meanwhile)."""
        wall = time.monotonic() - self.start_wall
        result = {}
        for proc in self.processes:
            before, after = self.start_cpu.get(proc.pid), self._cpu(proc)
            ok = before is not None and after is not None
            result[proc.pid] = 100.0 * (after - before) / wall if ok else None
        return result


def rss_mb(proc):
    """Resident and unique set size of a process, MB (None if it is gone)."""
    try:
        info = proc.memory_full_info()
        return info.rss / 1e6, info.uss / 1e6
    except psutil.NoSuchProcess:
        return None, None


def others_snapshot(exclude):
    """CPU time of every other process on the machine, {pid: (name, seconds)}."""
    snapshot = {}
    for proc in psutil.process_iter(['name', 'cmdline', 'cpu_times']):
        if proc.pid in exclude or proc.info['cpu_times'] is None:
            continue
        cmdline = ' '.join(proc.info['cmdline'] or [proc.info['name'] or ''])
        t = proc.info['cpu_times']
        snapshot[proc.pid] = (cmdline[:120], t.user + t.system)
    return snapshot


def concurrent_load(before, after, seconds, min_percent=5.0):
    """Processes outside the run that used >= ``min_percent`` of a core during it."""
    busy = []
    for pid, (cmdline, cpu) in after.items():
        if pid in before:
            percent = 100.0 * (cpu - before[pid][1]) / seconds
            if percent >= min_percent:
                busy.append({'pid': pid, 'cpu_percent': round(percent, 1), 'cmdline': cmdline})
    return sorted(busy, key=lambda b: -b['cpu_percent'])


class ObserverError(RuntimeError):
    """The observer did not report in time or failed."""


def _event(line):
    """The JSON object of an observer line, or None for anything else on its stdout.

    Fast DDS logs its own warnings to stdout (e.g. a shared-memory port it cannot lock), so a
    line that is not one of ours is skipped, not an error.
    """
    line = line.strip()
    if not line.startswith(b'{'):
        return None
    try:
        event = json.loads(line)
    except json.JSONDecodeError:
        return None
    return event if isinstance(event, dict) and 'event' in event else None


def read_events(proc, deadline, check=None):
    """Yield the observer's JSON lines until it exits or ``deadline`` (monotonic) passes.

    ``check()`` is called every second; a text it returns (a process of the run died) ends the
    wait with an ObserverError.
    """
    buffer = b''
    while True:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise ObserverError('the observer did not finish in time')
        problem = check() if check is not None else None
        if problem:
            raise ObserverError(problem)
        ready, _, _ = select.select([proc.stdout], [], [], min(remaining, 1.0))
        if not ready:
            if proc.poll() is not None:
                raise ObserverError(f'the observer exited with code {proc.returncode}')
            continue
        chunk = os.read(proc.stdout.fileno(), 65536)
        if not chunk:
            raise ObserverError(f'the observer closed its output (code {proc.poll()})')
        buffer += chunk
        while b'\n' in buffer:
            line, buffer = buffer.split(b'\n', 1)
            event = _event(line)
            if event is not None:
                yield event


def percentiles_ms(samples_ns):
    if not samples_ns:
        return {'p50': None, 'p99': None, 'max': None}
    values = np.asarray(samples_ns, dtype=float) / 1e6
    return {
        'p50': float(np.percentile(values, 50)),
        'p99': float(np.percentile(values, 99)),
        'max': float(values.max()),
    }


IDLE_NODE = (
    'import sys, rclpy\n'
    'rclpy.init()\n'
    "node = rclpy.create_node('idle', namespace='/mdc')\n"
    "print('ready', flush=True)\n"
    'try:\n'
    '    rclpy.spin(node)\n'
    'except BaseException:\n'
    '    pass\n'
)


def memory_floor(settle=2.0):
    """RSS/USS (MB) of a bare Python and of an idle rclpy node: what no module can go below."""
    floors = {}
    programs = {'python': 'import time; print("ready", flush=True); time.sleep(60)',
                'idle_rclpy_node': IDLE_NODE}
    for name, code in programs.items():
        proc = subprocess.Popen([sys.executable, '-c', code], env=ros_env(free_domain()),
                                stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                stderr=subprocess.DEVNULL)
        try:
            proc.stdout.readline()
            time.sleep(settle)
            rss, uss = rss_mb(psutil.Process(proc.pid))
            floors[name] = {'rss_mb': rss, 'uss_mb': uss}
        finally:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            proc.stdout.close()
    return floors
