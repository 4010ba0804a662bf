#!/usr/bin/env python3
"""The delay models against the real system: where does the neighbour topology's relay delay
make a realtime run oscillate, and which model said so?

For each gain it runs ``mdc-launch --mode realtime --keep-running`` on a stretched arm of
``--modules`` links of 300 / n mm aimed at (30, 290) mm (the worst case of the sampled loop:
the effector modes are about ``-gain * n`` and a slow one there), the paper's law at any age
(``delay_margin`` 0: no module bounds its gain), started on the goal configuration the core
converges to. Once every module has reported its information age on ``/diagnostics``, a
listener in this process moves the goal by a small step and the tool measures the response:
the per-state rate ``rho`` at which the distance to the new goal shrinks (a log-linear fit
while it falls from 50 % to 0.1 % of the step), and whether it converged (1e-3 mm). The runs
go to ``--out``/delay_runtime.json under their n (a run at another n keeps the others), with
the models' predictions from ``mdc_ros.analysis.delay.runtime_models`` at the state period and
the p50 ages the modules reported during the response (``mdc-analysis delay`` recomputes them
from the saved configurations, periods and ages), and delay_runtime.png (distance to the goal
after the step).

    python3 tools/delay_check.py --modules 12 --gains 12 18 25 30 --out docs/figures
"""

import argparse
import csv
import json
import math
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

from mdc_ros.analysis.delay import runtime_models  # noqa: E402
from mdc_ros.core import Chain, simulate, system_matrix  # noqa: E402

REACH, GOAL = 300.0, (30.0, 290.0)
STEP = (-4.0, 1.0)
"""The goal step, mm: small, so that the response stays in the linear regime."""
REPORTED_S, SETTLE_S, RESPONSE_S = 90.0, 2.0, (8.0, 25.0)
"""Wait up to this long for every module's age report, then this long, then watch the step
for 12 time constants of the slow effector mode, within these bounds (s)."""
CURVE_POINTS = 200
"""The figure's samples of each response (its first 4 s)."""


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--modules', type=int, default=12)
    parser.add_argument('--gains', type=float, nargs='+', default=[12.0, 18.0, 25.0, 30.0])
    parser.add_argument('--topologies', nargs='+', default=['global', 'neighbour'],
                        choices=['global', 'neighbour'])
    parser.add_argument('--state-rate', type=float, default=200.0)
    parser.add_argument('--min-state-rate', type=float, default=None,
                        help='the physics backpressure floor (default: state rate, no pacing)')
    parser.add_argument('--relay-hold', type=float, default=0.0,
                        help='each module holds each relay value this long, s (a slower bus)')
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
            if not status.name.startswith(('mdc/module_', 'mdc/physics')):
                continue
            values = {kv.key: kv.value for kv in status.values}
            if status.name == 'mdc/physics':
                with self.lock:
                    self.ages.setdefault(0, 0.0)  # the physics runs: it takes the goal step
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

    def reported(self):
        """The modules whose age report arrived since the last ``take`` (0: the physics')."""
        with self.lock:
            return set(self.ages)

    def take(self):
        with self.lock:
            found = self.delays, self.multipliers, {
                i: age for i, age in self.ages.items() if i > 0}
            self.delays, self.multipliers, self.ages = [], [], {}
            return found



def read_record(path, n):
    with open(path) as stream:
        rows = list(csv.DictReader(stream))
    t = np.array([float(r['t']) for r in rows])
    theta = np.array([[float(r[f'theta_{i}']) for i in range(1, n + 1)] for r in rows])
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


def goal_configuration(n):
    """The configuration the paper's law converges to from the launcher's start, rad (n,)."""
    chain = Chain([REACH / n] * n)
    start = np.radians([-1.0] + [0.0] * (n - 1))
    run = simulate(chain, start, GOAL, 5.0, 0.005, tol=1e-9, max_steps=100000,
                   record_eigs=False)
    return run.final


def params_file(work, args):
    path = work / 'delay-check.yaml'
    floor = args.state_rate if args.min_state_rate is None else args.min_state_rate
    path.write_text('/**:\n  ros__parameters:\n    delay_margin: 0.0\n'
                    f'    relay_hold: {float(args.relay_hold)!r}\n'
                    f'/mdc/physics:\n  ros__parameters:\n    min_state_rate: {float(floor)!r}\n')
    return path


def run(topology, gain, args, listener, env, work):
    n = args.modules
    length = REACH / n
    record = work / f'{topology}-{gain:g}.csv'
    logs = work / f'{topology}-{gain:g}-logs'
    second = (GOAL[0] + STEP[0], GOAL[1] + STEP[1])
    theta = goal_configuration(n)
    initial = np.degrees(theta)
    values = np.abs(np.linalg.eigvals(system_matrix(Chain([length] * n), theta, GOAL, gain)))
    slow = np.sort(values[values > 1e-9 * values.max()])[0]
    watch = float(np.clip(12.0 / slow, *RESPONSE_S))
    command = [sys.executable, '-m', 'mdc_ros.launch', '--quiet', '--mode', 'realtime',
               '--topology', topology, '--modules', str(n), '--lengths', *[str(length)] * n,
               '--goal', *map(str, GOAL), '--initial', *[f'{a:.12g}' for a in initial],
               '--gain', str(gain), '--state-rate', str(args.state_rate),
               '--dt', str(1.0 / args.state_rate), '--params-file', str(params_file(work, args)),
               '--keep-running', '--duration', str(REPORTED_S + SETTLE_S + watch + 30.0),
               '--domain-id', env['ROS_DOMAIN_ID'], '--record', str(record),
               '--log-dir', str(logs)]
    began = time.monotonic()
    launcher = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, cwd=ROOT)
    try:
        wanted = set(range(n + 1)) if topology == 'neighbour' else {0}
        while time.monotonic() - began < REPORTED_S and not wanted <= listener.reported():
            time.sleep(0.5)
        time.sleep(SETTLE_S)
        _, _, ages_before = listener.take()  # what was reported before the step
        listener.send_goal(second)
        time.sleep(watch)
        delays_seen, multipliers, ages = listener.take()
    finally:
        launcher.send_signal(signal.SIGINT)
        out, _ = launcher.communicate(timeout=90)
    if not record.exists() or record.stat().st_size < 100 or len(read_record(record, n)[0]) < 10:
        print(f'n {n} {topology} gain {gain:g}: no run (the launcher recorded nothing):\n'
              f'{out[-2000:]}', file=sys.stderr, flush=True)
        return None
    t, theta = read_record(record, n)
    chain = Chain([length] * n)
    effector = chain.effector(theta)
    to_second = np.linalg.norm(effector - np.array(second), axis=-1)
    to_first = np.linalg.norm(effector - np.array(GOAL), axis=-1)
    step = float(np.hypot(*STEP))
    # the step's response begins when the arm, settled on the first goal, leaves it
    settled = np.flatnonzero(to_first <= 1e-3)
    left = np.flatnonzero(to_first[settled[0]:] > 1e-2) if len(settled) else []
    begin = int(settled[0] + left[0] - 1) if len(left) else len(t) - 1
    before = theta[begin]  # where the arm had settled on the first goal
    gaps = np.diff(t[begin:])
    period = float(np.median(gaps))
    rho = response_rate(to_second[begin:], step)
    shown = np.flatnonzero(t[begin:] - t[begin] <= 4.0)
    shown = shown[::max(1, math.ceil(shown.size / CURVE_POINTS))]
    ages_s = [ages.get(i, 0.0) if topology == 'neighbour' else 0.0 for i in range(1, n + 1)]
    models = runtime_models(n, length, before.tolist(), GOAL, gain, period, ages_s)
    ages_before = [ages_before.get(i, 0.0) if topology == 'neighbour' else 0.0
                   for i in range(1, n + 1)]
    warned = sum('relay delay' in line
                 for line in (logs / 'monitor.log').read_text().splitlines())
    final = float(to_second[-1])
    rates = [line.strip() for line in out.splitlines() if 'rates:' in line]
    print(f'n {n} {topology} gain {gain:g}: state period {1e3 * period:.2f} ms, ages (ms) '
          f'{[round(1e3 * a, 1) for a in ages_s]}, largest stable gain: undelayed '
          f'{models["undelayed_gain"]:.1f}, hop {models["hop_gain"]:.1f}, row-wise '
          f'{models["rowwise_gain"]:.1f}; measured rho {"-" if rho is None else f"{rho:.4f}"}, '
          f'max {to_second[begin:].max():.3g} mm, final {final:.3g} mm, relay-delay warnings '
          f'{warned}', file=sys.stderr, flush=True)
    return {
        'topology': topology, 'gain': gain, 'state_period_ms': 1e3 * period,
        'state_period_p10_p90_ms': (1e3 * np.percentile(gaps, [10, 90])).tolist(),
        'ages_ms': [1e3 * a for a in ages_s], 'theta_settled': before.tolist(),
        'models': models, 'ages_before_step_ms': [1e3 * a for a in ages_before],
        'measured_rho': rho,
        'converged': final <= 1e-3, 'final_distance_mm': final,
        'max_distance_after_step_mm': float(to_second[begin:].max()),
        'monitor_delayed_multiplier_max': max(multipliers, default=None),
        'relay_delay_warnings': warned, 'rates': rates[0] if rates else '',
        'watched_s': watch, 'load_average_1min': os.getloadavg()[0],
        # the first 4 s of the response, at most CURVE_POINTS samples, for the figure
        't': np.round(t[begin + shown] - t[begin], 4).tolist(),
        'distance_mm': [float(f'{d:.4g}') for d in to_second[begin + shown]],
    }


def plot(cases, path):
    figure, axes = plt.subplots(1, len(cases), figsize=(5.5 * len(cases), 4.2), squeeze=False)
    for ax, (key, case) in zip(axes[0], sorted(cases.items(), key=lambda item: (
            item[1]['n'], item[1].get('relay_hold_ms', 0.0))), strict=True):
        styles = {'global': '-', 'neighbour': '--'}
        gains = sorted({r['gain'] for r in case['runs']})
        colours = dict(zip(gains, plt.cm.viridis(np.linspace(0.05, 0.9, len(gains))),
                           strict=True))
        for r in case['runs']:
            measured = '-' if r['measured_rho'] is None else f"{r['measured_rho']:.3f}"
            ax.semilogy(r['t'], np.maximum(r['distance_mm'], 1e-4), styles[r['topology']],
                        color=colours[r['gain']],
                        label=f"{r['topology']}, gain {r['gain']:g}: rho {measured}")
        ax.set_xlabel('time after the goal step, s (wall)')
        ax.set_ylabel('distance to the new goal, mm')
        ax.set_xlim(0.0, 4.0)
        ax.set_title(f'n = {key}, {case["state_rate_hz"]:g} Hz asked: a '
                     f'{np.hypot(*STEP):.2g} mm goal step')
        ax.legend(fontsize=7)
        ax.grid(True, which='both', alpha=0.3)
    figure.tight_layout()
    figure.savefig(path, dpi=80)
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
                    for gain in args.gains for topology in args.topologies]
            runs = [r for r in runs if r is not None]
        finally:
            listener.close()
    path = args.out / 'delay_runtime.json'
    saved = json.loads(path.read_text()) if path.exists() else {}
    cases = saved.get('cases', {})
    for r in runs:  # stable as the hop model predicts, and as measured
        r['agrees'] = (r['models']['hop_rho'] < 1.0) == r['converged']
        r['rowwise_agrees'] = (r['models']['rowwise_rho'] < 1.0) == r['converged']
    key = str(args.modules) + (f', relay hold {1e3 * args.relay_hold:g} ms'
                               if args.relay_hold else '')
    case = cases.setdefault(key, {
        'n': args.modules, 'relay_hold_ms': 1e3 * args.relay_hold,
        'length_mm': REACH / args.modules, 'goal_mm': GOAL, 'step_mm': STEP, 'runs': []})
    case.update(state_rate_hz=args.state_rate, min_state_rate_hz=(
        args.state_rate if args.min_state_rate is None else args.min_state_rate))
    measured = time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())
    case['runs'] = sorted(case['runs'] + [dict(r, measured=measured) for r in runs],
                          key=lambda r: (r['gain'], r['topology'], r.get('measured', '')))
    plot(cases, args.out / 'delay_runtime.png')
    path.write_text(json.dumps({'cases': cases}, indent=1))
    agree = [r['agrees'] for r in runs]
    rowwise = [r['rowwise_agrees'] for r in runs]
    print(f'{sum(agree)} of {len(agree)} runs as the hop model predicts (stable iff rho < 1); '
          f'{sum(rowwise)} as the row-wise model does')
    return 0


if __name__ == '__main__':
    sys.exit(main())
