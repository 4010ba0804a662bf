#!/usr/bin/env python3
"""The delay analysis against the real system: does the neighbour topology's relay delay make a
realtime run oscillate where the analysis says it will, and only there?

For each gain it runs ``mdc-launch --mode realtime`` twice, in the global and the neighbour
topology, on a stretched 12-module arm (the worst case of the sampled loop: the two effector
modes are about ``-gain * n`` and 0), at ``--state-rate`` 200 Hz so that the relay's information
ages (about a millisecond per hop here) are whole periods. A listener in this process reads the
monitor's ``/mdc/stability`` summaries: the delays it measured (from the modules' reported ages,
``d_i = floor(age_i / dt)``) and its delayed multiplier. The prediction for a run is the core's
(``core.delay.largest_stable_gain_dt``) at the goal configuration the global run reached, with
the delays the neighbour run measured: predicted stable iff ``gain < critical gain``. Observed:
the goal reached within ``--duration`` or not.

Writes ``--out``/delay_runtime.json and delay_runtime.png (distance to the goal against time).

    python3 tools/delay_check.py --out docs/figures
"""

import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import _bootstrap

_bootstrap.ensure_venv(__file__)
ROOT = _bootstrap.ROOT

import matplotlib  # noqa: E402

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import rclpy  # noqa: E402

from mdc_ros.core import Chain, largest_stable_gain_dt, system_matrix  # noqa: E402

N, LENGTH, GOAL = 12, 25.0, (30.0, 290.0)


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--gains', type=float, nargs='+', default=[12.0, 18.0, 25.0])
    parser.add_argument('--state-rate', type=float, default=200.0)
    parser.add_argument('--duration', type=float, default=15.0)
    parser.add_argument('--out', type=Path, default=Path('delay-check-out'))
    return parser.parse_args(argv)


class Listener:
    """The monitor's latest delays and delayed multiplier, from /mdc/stability."""

    def __init__(self):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions

        self.context = rclpy.Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('delay_check', namespace='/tools', context=self.context)
        self.lock = threading.Lock()
        self.delays, self.multipliers = [], []
        qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(DiagnosticArray, '/mdc/stability', self.on_stability, qos)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.spin, daemon=True)
        self.thread.start()

    def spin(self):
        try:
            while self.context.ok():
                self.executor.spin_once(timeout_sec=0.05)
        except Exception:  # shut down under the executor
            pass

    def on_stability(self, msg):
        summary = next((s for s in msg.status if s.name == 'mdc: stability'), None)
        values = {kv.key: kv.value for kv in summary.values} if summary else {}
        if 'delays' in values:
            with self.lock:
                self.delays.append([int(d) for d in values['delays'].split(',')])
                self.multipliers.append(float(values['delayed_multiplier']))

    def take(self):
        with self.lock:
            found = self.delays, self.multipliers
            self.delays, self.multipliers = [], []
            return found

    def close(self):
        rclpy.try_shutdown(context=self.context)
        self.thread.join(timeout=2.0)
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()


def read_record(path):
    with open(path) as stream:
        rows = list(csv.DictReader(stream))
    t = np.array([float(r['t']) for r in rows])
    theta = np.array([[float(r[f'theta_{i}']) for i in range(1, N + 1)] for r in rows])
    return t, theta


def run(topology, gain, args, listener, env, work):
    record = work / f'{topology}-{gain:g}.csv'
    logs = work / f'{topology}-{gain:g}-logs'
    command = [sys.executable, '-m', 'mdc_ros.launch', '--quiet', '--mode', 'realtime',
               '--topology', topology, '--modules', str(N), '--lengths', *[str(LENGTH)] * N,
               '--goal', *map(str, GOAL), '--gain', str(gain), '--state-rate',
               str(args.state_rate), '--dt', str(1.0 / args.state_rate), '--duration',
               str(args.duration), '--domain-id', env['ROS_DOMAIN_ID'], '--record', str(record),
               '--log-dir', str(logs)]
    listener.take()
    began = time.monotonic()
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=300,
                          cwd=ROOT)
    delays, multipliers = listener.take()
    t, theta = read_record(record)
    chain = Chain([LENGTH] * N)
    distance = np.linalg.norm(chain.effector(theta) - np.array(GOAL), axis=-1)
    warned = sum('relay delay' in line
                 for line in (logs / 'monitor.log').read_text().splitlines())
    rates = [line for line in done.stdout.splitlines() if 'rates:' in line]
    latency = [line for line in done.stdout.splitlines() if 'latency' in line]
    # the delays of the second half of the run (the modules report ages over their last
    # 2000 commands): the most frequent delay of each module
    late = np.array(delays[len(delays) // 2:]) if delays else np.zeros((0, N), dtype=int)
    typical = ([int(np.bincount(column).argmax()) for column in late.T] if len(late)
               else [0] * N)
    print(f'{topology} gain {gain:g}: exit {done.returncode}, final distance '
          f'{distance[-1]:.4g} mm, delays {typical}, relay-delay warnings {warned} '
          f'({time.monotonic() - began:.0f} s)', file=sys.stderr, flush=True)
    return {
        'topology': topology, 'gain': gain, 'exit_code': done.returncode,
        'reached': done.returncode == 0, 'final_distance_mm': float(distance[-1]),
        'delays': typical, 'max_delayed_multiplier': max(multipliers, default=None),
        'relay_delay_warnings': warned, 'rates': rates[0].strip() if rates else '',
        'latency': latency[0].strip() if latency else '',
        'final_theta': theta[-1].tolist(), 't': t.tolist(), 'distance_mm': distance.tolist(),
    }


def predict(runs, dt):
    """Each neighbour run's critical gain: at the global run's goal configuration (same
    gain), with the neighbour run's delays."""
    chain = Chain([LENGTH] * N)
    for run_ in runs:
        if run_['topology'] != 'neighbour':
            continue
        reference = next((r for r in runs if r['topology'] == 'global' and r['reached']
                          and r['gain'] == run_['gain']), None)
        if reference is None:
            continue
        a = system_matrix(chain, np.array(reference['final_theta']), GOAL, 1.0)
        for delays, key in ((run_['delays'], 'critical_gain'), ([0] * N, 'critical_gain_0')):
            run_[key] = float(largest_stable_gain_dt(a, delays, marginal=N - 2)) / dt
        run_['predicted_stable'] = run_['gain'] < run_['critical_gain']
        run_['agrees'] = run_['predicted_stable'] == run_['reached']


def plot(runs, path, state_rate):
    figure, ax = plt.subplots(figsize=(8.0, 4.5))
    styles = {'global': '-', 'neighbour': '--'}
    colours = dict(zip(sorted({r['gain'] for r in runs}), plt.cm.viridis([0.1, 0.5, 0.85, 0.3]),
                       strict=False))
    for r in runs:
        label = f"{r['topology']}, gain {r['gain']:g}"
        if 'critical_gain' in r:
            label += f" (predicted critical gain {r['critical_gain']:.1f})"
        ax.semilogy(r['t'], np.maximum(r['distance_mm'], 1e-4), styles[r['topology']],
                    color=colours[r['gain']], label=label)
    ax.set_xlabel('time, s (wall)')
    ax.set_ylabel('distance to the goal, mm')
    ax.set_title(f'Realtime, {N} modules stretched to ({GOAL[0]:g}, {GOAL[1]:g}) mm, '
                 f'{state_rate:g} Hz: relay delay against the prediction')
    ax.legend(fontsize=7)
    ax.grid(True, which='both', alpha=0.3)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def main(argv=None):
    args = parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    domain = 100 + os.getpid() % 100
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    os.environ.update(ROS_DOMAIN_ID=env['ROS_DOMAIN_ID'],  # the listener's participant
                      ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    with tempfile.TemporaryDirectory(prefix='mdc-delay-') as work:
        work = Path(work)
        listener = Listener()
        try:
            runs = [run(topology, gain, args, listener, env, work)
                    for gain in args.gains for topology in ('global', 'neighbour')]
        finally:
            listener.close()
    predict(runs, 1.0 / args.state_rate)
    plot(runs, args.out / 'delay_runtime.png', args.state_rate)
    summary = [{k: v for k, v in r.items() if k not in ('t', 'distance_mm')} for r in runs]
    (args.out / 'delay_runtime.json').write_text(json.dumps(
        {'n': N, 'length_mm': LENGTH, 'goal_mm': GOAL, 'state_rate_hz': args.state_rate,
         'runs': summary}, indent=1))
    for r in summary:
        if r['topology'] == 'neighbour' and 'critical_gain' in r:
            print(f"gain {r['gain']:g}: delays {r['delays']}, critical gain "
                  f"{r['critical_gain']:.2f} (no delay {r['critical_gain_0']:.2f}), predicted "
                  f"{'stable' if r['predicted_stable'] else 'unstable'}, observed "
                  f"{'reached' if r['reached'] else 'not reached'} "
                  f"({r['final_distance_mm']:.3g} mm), warnings {r['relay_delay_warnings']}")
    agree = [r['agrees'] for r in summary if 'agrees' in r]
    print(f'{sum(agree)} of {len(agree)} neighbour runs as predicted')
    return 0 if agree and all(agree) else 1


if __name__ == '__main__':
    sys.exit(main())
