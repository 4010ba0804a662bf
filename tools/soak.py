#!/usr/bin/env python3
"""Restart soak: kill -9 modules and the physics over and over, and count deaf restarts.

It runs ``mdc-launch --keep-running --respawn`` (realtime by default), and for each cycle of a
shuffled plan of ``--module-kills`` module kills and ``--physics-kills`` physics kills it
SIGKILLs one child by pid, waits for the launcher's restart, and waits for the new process to
be *heard*:

- a restarted module: a command on its ``/mdc/module_<i>/command`` arriving after its restart;
- a restarted physics: a joint state arriving after its restart, and a command of every
  module after it.

A restart not heard within ``--deaf-after`` s is *deaf* (the Fast DDS 2.14 shared-memory
restart issue looks like that: the new participant never receives a sample). Every cycle is a
JSON line in ``--out``/soak.jsonl; the summary goes to stdout and soak.json, the figure to
soak.png. The summary also counts the runtime's actions against modules in the run's logs
(``bench.harness.runtime_actions``: route-arounds, brakes, late holds, refused answers) and the
false brakes (``false_brakes``: every brake but the one of each module kill, see
``false_brakes``). Exit code 0 when no restart was deaf, 1 otherwise.

    python3 tools/soak.py --transport udp --out out/soak-udp
"""

import argparse
import json
import math
import os
import random
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _bootstrap

_bootstrap.ensure_venv(__file__)
ROOT = _bootstrap.ROOT

import numpy as np  # noqa: E402
import psutil  # noqa: E402
from _listener import Listener  # noqa: E402

from mdc_ros.bench.harness import runtime_actions  # noqa: E402
from mdc_ros.launch.supervisor import stop_processes, transport_env  # noqa: E402


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--module-kills', type=int, default=50)
    parser.add_argument('--physics-kills', type=int, default=20)
    parser.add_argument('--modules', type=int, default=4)
    parser.add_argument('--mode', choices=('realtime', 'lockstep'), default='realtime')
    parser.add_argument('--transport', choices=('udp', 'shm'), default='udp')
    parser.add_argument('--deaf-after', type=float, default=15.0,
                        help='s: a restart not heard by then is deaf (default 15)')
    parser.add_argument('--respawn-delay', type=float, default=0.5)
    parser.add_argument('--seed', type=int, default=None)
    parser.add_argument('--domain-id', type=int, default=None)
    parser.add_argument('--out', type=Path, default=Path('soak-out'))
    return parser.parse_args(argv)


class Ear(Listener):
    """An rclpy node of this process: the arrival (monotonic) of every joint state and of every
    module's command, with the stamps they carry."""

    def __init__(self, n):
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState

        super().__init__('soak_ear', '/soak')
        self.state = None  # (arrival, stamp_s) of the last joint state
        self.states_since = {}  # monotonic since -> first stamp after it (see mark)
        self.commands = {i: (None, None) for i in range(1, n + 1)}  # last (arrival, stamp_s)
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(JointState, '/joint_states', self.on_state, qos)
        for i in range(1, n + 1):
            self.node.create_subscription(JointState, f'/mdc/module_{i}/command',
                                          lambda m, i=i: self.on_command(i, m), qos)
        self.start()

    @staticmethod
    def seconds(stamp):
        return stamp.sec + 1e-9 * stamp.nanosec

    def on_state(self, msg):
        with self.lock:
            self.state = (time.monotonic(), self.seconds(msg.header.stamp))

    def on_command(self, i, msg):
        with self.lock:
            self.commands[i] = (time.monotonic(), self.seconds(msg.header.stamp))



def child_pid(launcher_pid, name):
    """pid of the launcher's child whose command line carries ``__node:=<name>``."""
    try:
        children = psutil.Process(launcher_pid).children()
    except psutil.NoSuchProcess:
        return None
    for child in children:
        try:
            if f'__node:={name}' in child.cmdline():
                return child.pid
        except psutil.NoSuchProcess:
            continue
    return None


def wait_for(predicate, timeout, interval=0.02):
    """The monotonic time at which ``predicate()`` first held, or None after ``timeout``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return time.monotonic()
        time.sleep(interval)
    return None


def heard(ear, kind, index, restarted, n):
    """Whether the restarted process has been heard (see the module docstring)."""
    with ear.lock:
        if kind == 'module':
            arrival, _ = ear.commands[index]
            return arrival is not None and arrival > restarted
        state = ear.state
        if state is None or state[0] <= restarted:
            return False
        return all(a is not None and a > restarted for a, _ in ear.commands.values())


BRAKE = re.compile(r'\[(\d+\.\d+)\] \[[\w.]*physics\]: joint_(\d+) braked at state \d+')


def false_brakes(log_dir, results):
    """Brakes of live modules in the physics' logs of ``log_dir``: each kill of module j accounts
    for one brake of joint j, the first between the kill and its restart's first command heard;
    every other brake is false: a second one in that time (the joint was released by an answer
    sent before the brake), or one of a module whose restart was heard (alive). Returns them,
    (epoch, j)."""
    dead = [(r['killed_epoch'], r['killed_epoch'] + r['restart_s']
             + (r['heard_after_s'] if r['heard_after_s'] is not None else math.inf),
             r['index']) for r in results if r['kind'] == 'module' and 'deaf' in r]
    brakes = sorted((float(t), int(j)) for path in sorted(Path(log_dir).glob('physics*.log'))
                    for t, j in BRAKE.findall(path.read_text(errors='replace')))
    accounted, false = set(), []
    for t, j in brakes:
        kill = next((k for k, (begin, end, index) in enumerate(dead)
                     if index == j and begin <= t <= end and k not in accounted), None)
        if kill is None:
            false.append((t, j))
        else:
            accounted.add(kill)
    return false


def cycle(ear, launcher, kind, index, args):
    name = 'physics' if kind == 'physics' else f'module_{index}'
    old = child_pid(launcher.pid, name)
    if old is None:
        return dict(kind=kind, index=index, error=f'{name} not running')
    killed, epoch = time.monotonic(), time.time()
    os.kill(old, signal.SIGKILL)
    new = None

    def restarted():
        nonlocal new
        pid = child_pid(launcher.pid, name)
        new = pid if pid not in (None, old) else None
        return new is not None

    started = wait_for(restarted, 30.0)
    if started is None:
        return dict(kind=kind, index=index, error='the launcher did not restart it')
    when = wait_for(lambda: heard(ear, kind, index, started, args.modules), args.deaf_after)
    return dict(kind=kind, index=index, old_pid=old, new_pid=new, killed_epoch=epoch,
                restart_s=round(started - killed, 3), deaf=when is None,
                heard_after_s=None if when is None else round(when - started, 3))


def plot(path, results, title):
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 4.5))
    for kind, colour in (('module', 'tab:blue'), ('physics', 'tab:orange')):
        rows = [r for r in results if r['kind'] == kind and 'deaf' in r]
        x = [k for k, r in enumerate(results) if r['kind'] == kind and 'deaf' in r]
        y = [r['heard_after_s'] if not r['deaf'] else np.nan for r in rows]
        ax.plot(x, y, 'o', color=colour, ms=4, label=f'{kind} restarts: heard after (s)')
        deaf = [k for k, r in zip(x, rows, strict=True) if r['deaf']]
        if deaf:
            ax.plot(deaf, [0.0] * len(deaf), 'x', color='tab:red', ms=9,
                    label=f'{kind}: deaf ({len(deaf)})')
    ax.set(xlabel='cycle', ylabel='restart -> heard (s)', title=title)
    ax.grid(alpha=0.3)
    ax.legend(loc='best', fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    from tqdm import tqdm

    args = parse_args(argv)
    seed = args.seed if args.seed is not None else random.SystemRandom().randrange(2**32)
    rng = random.Random(seed)
    domain = args.domain_id if args.domain_id is not None else rng.randrange(120, 200)
    plan = ([('module', rng.randrange(1, args.modules + 1)) for _ in range(args.module_kills)]
            + [('physics', 0)] * args.physics_kills)
    rng.shuffle(plan)
    args.out.mkdir(parents=True, exist_ok=True)
    log_dir = Path(tempfile.mkdtemp(prefix='mdc-soak-'))
    env = transport_env(dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED='1'),
                        args.transport, log_dir)
    os.environ.clear()
    os.environ.update(env)  # the ear is a participant on the same transport
    command = [sys.executable, '-m', 'mdc_ros.launch', '--modules', str(args.modules),
               '--mode', args.mode, '--keep-running', '--respawn', '--respawn-delay',
               str(args.respawn_delay), '--duration', '100000', '--quiet', '--transport',
               args.transport, '--domain-id', str(domain), '--log-dir', str(log_dir)]
    print(f'soak: seed {seed}, domain {domain}, {args.mode}, transport {args.transport}, '
          f'{args.module_kills} module and {args.physics_kills} physics kills; logs {log_dir}',
          flush=True)
    results = []
    with open(args.out / 'launcher.err', 'wb') as err:
        launcher = subprocess.Popen(command, cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                                    stderr=err, stdin=subprocess.DEVNULL)
    ear = Ear(args.modules)
    try:
        if wait_for(lambda: heard(ear, 'physics', 0, -1.0, args.modules), 60.0) is None:
            sys.exit('soak: the system never came up')
        with open(args.out / 'soak.jsonl', 'w') as lines:
            for kind, index in tqdm(plan, desc='soak', unit='kill', file=sys.stderr):
                result = cycle(ear, launcher, kind, index, args)
                results.append(result)
                lines.write(json.dumps(result) + '\n')
                lines.flush()
                if result.get('deaf'):
                    tqdm.write(f'soak: deaf restart: {result}', file=sys.stderr)
                # the next kill once everyone answers again (or the deaf wait is over)
                wait_for(lambda: heard(ear, 'physics', 0, time.monotonic() - 0.2,
                                       args.modules), 5.0)
    finally:
        ear.close()
        stop_processes([launcher])
        stop_processes([p.pid for p in psutil.Process().children(recursive=True)])
    done = [r for r in results if 'deaf' in r]
    # a brake beyond the one of each module kill was taken against a live module (route-arounds
    # of live modules are not told apart from those of killed ones here)
    actions = runtime_actions([log_dir])
    summary = dict(
        seed=seed, mode=args.mode, transport=args.transport, modules=args.modules,
        module_kills=sum(r['kind'] == 'module' for r in done),
        physics_kills=sum(r['kind'] == 'physics' for r in done),
        deaf=sum(r['deaf'] for r in done), errors=[r for r in results if 'error' in r],
        runtime_actions=actions,
        false_brakes=len(false_brakes(log_dir, done)),
        heard_after_s={kind: {q: round(float(np.percentile(v, p)), 3)
                              for q, p in (('p50', 50), ('p95', 95), ('max', 100))}
                       for kind in ('module', 'physics')
                       if (v := [r['heard_after_s'] for r in done
                                 if r['kind'] == kind and not r['deaf']])},
    )
    (args.out / 'soak.json').write_text(json.dumps(summary, indent=1) + '\n')
    plot(args.out / 'soak.png', results,
         f'Restart soak ({args.mode}, {args.transport}): {summary["module_kills"]} module and '
         f'{summary["physics_kills"]} physics kills, {summary["deaf"]} deaf')
    print(json.dumps(summary), flush=True)
    return 0 if summary['deaf'] == 0 and not summary['errors'] else 1


if __name__ == '__main__':
    sys.exit(main())
