#!/usr/bin/env python3
"""The delay analysis against the real system: does the neighbour topology's relay delay make a
realtime run converge slower, or oscillate, where the analysis says it will?

For each gain it runs ``mdc-launch --mode realtime --keep-running`` twice, in the global and the
neighbour topology, on a stretched 12-module arm (the worst case of the sampled loop: the two
effector modes are about ``-gain * n`` and 0 there), at ``--state-rate`` 200 Hz so that the
relay's information ages (about a millisecond per hop here) are whole periods. Once the arm has
settled on the first goal, a listener in this process moves the goal by a small step and the
tool measures the response: the per-state rate ``rho`` at which the distance to the new goal
shrinks (a log-linear fit while it falls from 50 % to 0.1 % of the step), or that it does not
converge. The predictions are the core's, of A at the configuration the arm settled in and the
physics' measured state period, from the ages the modules reported on ``/diagnostics`` (p50):
the hop model (``core.delay.entry_delayed_radius``: joint j's information at module i is ``|i -
j|`` hops old, the hop latency ``age_i / max(i - 1, n - i)``; what the monitor uses) and the
row-wise model of the issue (``delayed_radius``: each module's whole view as old as its oldest
part). The global run is the reference with no relay delay.

Writes ``--out``/delay_runtime.json and delay_runtime.png (distance to the goal after the step).

    python3 tools/delay_check.py --out docs/figures
"""

import argparse
import csv
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _bootstrap

_bootstrap.ensure_venv(__file__)
ROOT = _bootstrap.ROOT

import matplotlib  # noqa: E402

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from _listener import Listener  # noqa: E402

from mdc_ros.core import (  # noqa: E402
    Chain,
    delayed_radius,
    entry_delayed_radius,
    largest_stable_gain_dt,
    system_matrix,
)

N, LENGTH, GOAL = 12, 25.0, (30.0, 290.0)
STEP = (-4.0, 1.0)
"""The goal step, mm: small, so that the response stays in the linear regime."""
SETTLE_S, RESPONSE_S = 10.0, 8.0


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--gains', type=float, nargs='+', default=[12.0, 18.0, 25.0, 30.0])
    parser.add_argument('--state-rate', type=float, default=200.0)
    parser.add_argument('--duration', type=float, default=15.0)
    parser.add_argument('--out', type=Path, default=Path('delay-check-out'))
    return parser.parse_args(argv)


class Probe(Listener):
    """The modules' information ages (from /diagnostics) and the monitor's relay-delay
    verdicts (from /mdc/stability); it also sends the goal step."""

    def __init__(self):
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PointStamped
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        super().__init__('delay_check', '/tools')
        self.delays, self.multipliers = [], []
        self.ages = {}  # module -> newest p50 age, s (the larger of its two halves)
        qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(DiagnosticArray, '/mdc/stability', self.on_stability, qos)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.on_diagnostics, qos)
        self.point = PointStamped
        # the default QoS of `ros2 topic pub` (reliable, volatile): the physics reads /mdc/goal so
        self.goal_pub = self.node.create_publisher(PointStamped, '/mdc/goal', QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self.start()

    def on_stability(self, msg):
        summary = next((s for s in msg.status if s.name == 'mdc: stability'), None)
        values = {kv.key: kv.value for kv in summary.values} if summary else {}
        if 'delays' in values:
            with self.lock:
                self.delays.append([int(d) for d in values['delays'].split(',')])
                self.multipliers.append(float(values['delayed_multiplier']))

    def on_diagnostics(self, msg):
        for status in msg.status:
            if not status.name.startswith('mdc/module_'):
                continue
            values = {kv.key: kv.value for kv in status.values}
            if 'goal_age_p50_ms' in values:
                with self.lock:
                    self.ages[int(status.name.rsplit('_', 1)[1])] = 1e-3 * max(
                        float(values['goal_age_p50_ms']), float(values['effector_age_p50_ms']))

    def send_goal(self, goal):
        msg = self.point()
        msg.header.frame_id = 'base_link'
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.point.x, msg.point.y = float(goal[0]), float(goal[1])
        self.goal_pub.publish(msg)

    def take(self):
        with self.lock:
            found = self.delays, self.multipliers, dict(self.ages)
            self.delays, self.multipliers, self.ages = [], [], {}
            return found



def read_record(path):
    with open(path) as stream:
        rows = list(csv.DictReader(stream))
    t = np.array([float(r['t']) for r in rows])
    theta = np.array([[float(r[f'theta_{i}']) for i in range(1, N + 1)] for r in rows])
    return t, theta


def response_rate(distance, step):
    """Per-state rate of the fall from 50 % to 0.1 % of ``step`` (log-linear fit), or None when
    the distance never gets there."""
    high = np.flatnonzero(distance <= 0.5 * step)
    if not len(high):
        return None
    first = high[0]
    low = np.flatnonzero(distance[first:] <= 1e-3 * step)
    if not len(low) or low[0] < 3:
        return None
    k = np.arange(low[0] + 1)
    slope = np.polyfit(k, np.log(distance[first:first + low[0] + 1]), 1)[0]
    return float(np.exp(slope))


def run(topology, gain, args, listener, env, work):
    record = work / f'{topology}-{gain:g}.csv'
    logs = work / f'{topology}-{gain:g}-logs'
    second = (GOAL[0] + STEP[0], GOAL[1] + STEP[1])
    command = [sys.executable, '-m', 'mdc_ros.launch', '--quiet', '--mode', 'realtime',
               '--topology', topology, '--modules', str(N), '--lengths', *[str(LENGTH)] * N,
               '--goal', *map(str, GOAL), '--gain', str(gain), '--state-rate',
               str(args.state_rate), '--dt', str(1.0 / args.state_rate), '--keep-running',
               '--duration', str(SETTLE_S + RESPONSE_S + 30.0), '--domain-id',
               env['ROS_DOMAIN_ID'], '--record', str(record), '--log-dir', str(logs)]
    launcher = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, cwd=ROOT)
    try:
        time.sleep(SETTLE_S)
        listener.take()  # what was reported before the step
        listener.send_goal(second)
        time.sleep(RESPONSE_S)
        delays_seen, multipliers, ages = listener.take()
    finally:
        launcher.send_signal(signal.SIGINT)
        out, _ = launcher.communicate(timeout=60)
    t, theta = read_record(record)
    chain = Chain([LENGTH] * N)
    effector = chain.effector(theta)
    to_second = np.linalg.norm(effector - np.array(second), axis=-1)
    to_first = np.linalg.norm(effector - np.array(GOAL), axis=-1)
    step = float(np.hypot(*STEP))
    # the step's response begins when the arm, settled on the first goal, leaves it
    settled = np.flatnonzero(to_first <= 1e-3)
    left = np.flatnonzero(to_first[settled[0]:] > 1e-2) if len(settled) else []
    begin = int(settled[0] + left[0] - 1) if len(left) else len(t) - 1
    before = theta[begin]  # where the arm had settled on the first goal
    period = float(np.median(np.diff(t)))
    delays = [int(np.floor(ages.get(i, 0.0) / period)) for i in range(1, N + 1)]
    rho = response_rate(to_second[begin:], step)
    a = system_matrix(chain, before, GOAL, gain)
    if topology == 'global':
        delays = [0] * N
    # row-wise (the model): each module's whole view as old as its oldest part
    rowwise = float(delayed_radius(a, delays, period, marginal=N - 2))
    critical = float(largest_stable_gain_dt(a / gain, delays, marginal=N - 2)) / period
    # the hop model: joint j's information at module i is |i - j| hops old, h_i from its age
    index = np.arange(1, N + 1)
    hop = np.array([ages.get(i, 0.0) if topology == 'neighbour' else 0.0 for i in index])
    hop = hop / np.maximum(np.maximum(index - 1, N - index), 1)
    entries = np.floor(np.abs(index[:, None] - index[None, :]) * hop[:, None] / period
                       + 1e-9).astype(int)
    predicted = entry_delayed_radius(a, entries, period, marginal=N - 2)
    warned = sum('relay delay' in line
                 for line in (logs / 'monitor.log').read_text().splitlines())
    final = float(to_second[-1])
    rates = [line.strip() for line in out.splitlines() if 'rates:' in line]
    print(f'{topology} gain {gain:g}: state period {1e3 * period:.2f} ms, delays {delays}, '
          f'predicted rho {predicted:.4f} (hop model; row-wise {rowwise:.4f}, critical gain '
          f'{critical:.1f}), measured rho {"-" if rho is None else f"{rho:.4f}"}, final '
          f'{final:.3g} mm, relay-delay warnings {warned}', file=sys.stderr, flush=True)
    return {
        'topology': topology, 'gain': gain, 'state_period_ms': 1e3 * period,
        'ages_ms': {str(i): 1e3 * ages[i] for i in sorted(ages)}, 'delays': delays,
        'hop_latency_ms': (1e3 * hop).tolist(), 'predicted_rho': predicted,
        'rowwise_rho': rowwise, 'rowwise_critical_gain': critical, 'measured_rho': rho,
        'converged': final <= 1e-3, 'final_distance_mm': final,
        'monitor_delayed_multiplier_max': max(multipliers, default=None),
        'relay_delay_warnings': warned, 'rates': rates[0] if rates else '',
        't': (t[begin:] - t[begin]).tolist(), 'distance_mm': to_second[begin:].tolist(),
    }


def plot(runs, path, state_rate):
    figure, ax = plt.subplots(figsize=(8.0, 4.5))
    styles = {'global': '-', 'neighbour': '--'}
    colours = dict(zip(sorted({r['gain'] for r in runs}), plt.cm.viridis([0.1, 0.5, 0.85, 0.3]),
                       strict=False))
    for r in runs:
        measured = '-' if r['measured_rho'] is None else f"{r['measured_rho']:.3f}"
        label = (f"{r['topology']}, gain {r['gain']:g}: rho predicted {r['predicted_rho']:.3f} "
                 f"(row-wise {r['rowwise_rho']:.3f}), measured {measured}")
        ax.semilogy(r['t'], np.maximum(r['distance_mm'], 1e-4), styles[r['topology']],
                    color=colours[r['gain']], label=label)
    ax.set_xlabel('time after the goal step, s (wall)')
    ax.set_ylabel('distance to the new goal, mm')
    ax.set_xlim(0.0, 3.0)
    ax.set_title(f'Realtime, {N} modules stretched to ({GOAL[0]:g}, {GOAL[1]:g}) mm, '
                 f'{state_rate:g} Hz: a {np.hypot(*STEP):.2g} mm goal step')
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
        listener = Probe()
        try:
            runs = [run(topology, gain, args, listener, env, work)
                    for gain in args.gains for topology in ('global', 'neighbour')]
        finally:
            listener.close()
    plot(runs, args.out / 'delay_runtime.png', args.state_rate)
    summary = [{k: v for k, v in r.items() if k not in ('t', 'distance_mm')} for r in runs]
    for r in summary:  # stable as predicted (rho < 1) and as measured (converged)
        r['agrees'] = (r['predicted_rho'] < 1.0) == r['converged']
        r['rowwise_agrees'] = (r['rowwise_rho'] < 1.0) == r['converged']
    (args.out / 'delay_runtime.json').write_text(json.dumps(
        {'n': N, 'length_mm': LENGTH, 'goal_mm': GOAL, 'step_mm': STEP,
         'state_rate_hz': args.state_rate, 'runs': summary}, indent=1))
    agree = [r['agrees'] for r in summary]
    rowwise = [r['rowwise_agrees'] for r in summary]
    print(f'{sum(agree)} of {len(agree)} runs as the hop model predicts (stable iff rho < 1); '
          f'{sum(rowwise)} as the row-wise model does')
    return 0 if all(agree) else 1


if __name__ == '__main__':
    sys.exit(main())
