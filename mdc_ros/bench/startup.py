"""Start and restart times: the MDC runtime against n bare rclpy processes started the same way.

For each system and n, ``measure`` starts the start-up probe (``bench.probe``) and waits until
it is up, then starts the system and takes, from the instant it started it:

- ``first_state_s``: the first ``/joint_states`` the probe hears;
- ``answered_s``: the first answer of the last watched module (every module up and discovered);

and, a few seconds later, kills module k = n // 2 + 1 and takes ``restart_s``, from the kill
to the first answer of its successor:

- ``baseline``: ``bench.source`` at 100 Hz and n ``bench.echo`` processes, all started at once;
  the bench SIGKILLs echo k and starts a new echo k process at once (the supervisor's part);
- ``process``: ``mdc-launch --mode realtime --respawn --respawn-delay 0``; the bench SIGKILLs
  module k's process (a child of the launcher, by pid) and the launcher restarts it;
- ``threads``: ``mdc-launch --mode realtime --isolation threads``; module k's node is destroyed
  (``container/kill_module``) and created again in-process (``container/start_module``), timed
  from the start request.

Fast DDS discovery: every new participant is announced to every other, so a start grows with
the number of processes (eProsima/Fast-DDS#3286); the baseline shows what of that is DDS's.
"""

import os
import select
import signal
import subprocess
import time

import psutil

from ..launch.rosenv import free_domain, ros_env
from .harness import ProcessGroup, _event, python_module
from .scenarios import STATE_RATE

SYSTEMS = ('baseline', 'process', 'threads')
SETTLE = 2.0
"""s between the last first answer and the kill."""


class ProbeLines:
    """The probe's JSON lines, read as they come."""

    def __init__(self, proc):
        self.proc, self.buffer, self.events = proc, b'', []

    def read(self, timeout):
        ready, _, _ = select.select([self.proc.stdout], [], [], timeout)
        if ready:
            chunk = os.read(self.proc.stdout.fileno(), 65536)
            if not chunk:
                raise RuntimeError(f'the probe exited with code {self.proc.poll()}')
            self.buffer += chunk
            while b'\n' in self.buffer:
                line, self.buffer = self.buffer.split(b'\n', 1)
                event = _event(line)  # a Fast DDS warning on stdout is no event
                if event is not None:
                    self.events.append(event)

    def wait(self, predicate, timeout, what):
        """The first event (in arrival order) for which ``predicate`` holds."""
        deadline = time.monotonic() + timeout
        while True:
            found = next((e for e in self.events if predicate(e)), None)
            if found is not None:
                return found
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError(f'no {what} within {timeout:g} s')
            self.read(min(remaining, 0.5))

    def send(self, line):
        self.proc.stdin.write((line + '\n').encode())
        self.proc.stdin.flush()


def module_pid(group, k):
    """pid of module k's process among the group's descendants (the launcher names its node on
    its command line: ``-r __node:=module_<k>``)."""
    for proc in group.descendants():
        try:
            if f'__node:=module_{k}' in proc.cmdline():
                return proc.pid
        except psutil.Error:
            continue
    return None


def start_echo(group, i):
    return group.start(python_module('mdc_ros.bench.echo', i, '--executor', 'events'))


def start_system(group, system, n, domain_id, log_dir):
    """Start ``system``; the baseline's echo processes by index ({} for the runtime)."""
    if system == 'baseline':
        group.start(python_module('mdc_ros.bench.source', n, '--rate', STATE_RATE))
        return {i: start_echo(group, i) for i in range(1, n + 1)}
    isolation = ['--isolation', 'threads'] if system == 'threads' else []
    group.start(python_module(
        'mdc_ros.launch', '--modules', n, '--mode', 'realtime', *isolation, '--respawn',
        '--respawn-delay', 0, '--state-rate', STATE_RATE, '--domain-id', domain_id,
        '--keep-running', '--quiet', '--duration', 3600,
        '--log-dir', log_dir / f'startup-{system}-{n}'))
    return {}


def measure(system, n, settings, timeout=None):
    """Start ``system`` with ``n`` modules, time its start and one restart; one record."""
    timeout = timeout or settings.ready_timeout
    domain_id = free_domain()
    settings.log_dir.mkdir(parents=True, exist_ok=True)
    group = ProcessGroup(ros_env(domain_id, settings.log_dir),
                         settings.log_dir / f'startup-{system}-{n}.log')
    record = {'system': system, 'n': n, 'domain_id': domain_id}
    k = n // 2 + 1
    try:
        probe = group.start(python_module('mdc_ros.bench.probe', *range(1, n + 1)),
                            stdout=subprocess.PIPE, stdin=subprocess.PIPE)
        lines = ProbeLines(probe)
        lines.wait(lambda e: e['event'] == 'up', 30, 'probe')
        started = time.time()
        echoes = start_system(group, system, n, domain_id, settings.log_dir)
        state = lines.wait(lambda e: e['event'] == 'state', timeout, 'joint state')
        record['first_state_s'] = round(state['t'] - started, 3)
        firsts = [lines.wait(lambda e, i=i: e['event'] == 'answer' and e['module'] == i,
                             timeout, f'answer of module {i}')['t'] for i in range(1, n + 1)]
        record['answered_s'] = round(max(firsts) - started, 3)
        time.sleep(SETTLE)
        if system == 'threads':
            lines.send(f'kill {k}')
            lines.wait(lambda e: e['event'] == 'sent' and e['what'] == 'kill', 10, 'the kill')
            time.sleep(0.5)  # silent for longer than the probe's GAP
            lines.send(f'start {k}')
            killed = lines.wait(lambda e: e['event'] == 'sent' and e['what'] == 'start', 10,
                                'the start')['t']
        else:
            pid = module_pid(group, k) if system == 'process' else echoes[k].pid
            if pid is None:
                raise RuntimeError(f"no module_{k} process among the launcher's children")
            killed = time.time()
            os.kill(pid, signal.SIGKILL)
            if system == 'baseline':
                start_echo(group, k)
        answer = lines.wait(lambda e: e['event'] == 'answer' and e['module'] == k
                            and e['t'] > killed, timeout, f'the restarted module {k}')
        record['restart_s'] = round(answer['t'] - killed, 3)
        record['restarted'] = k
    except (TimeoutError, RuntimeError) as error:
        record['error'] = str(error) or type(error).__name__
    finally:
        record['exit_codes'] = group.stop()
    return record
