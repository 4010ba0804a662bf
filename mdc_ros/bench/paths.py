"""The realtime runtime's path against eq. 1's from the same start (``mdc-bench``'s paths part).

Each run is ``mdc-launch --mode realtime --record`` of the default problem (goal (0, 100),
start -1 deg at the base) at n modules; eq. 1 is ``core.simulate`` from the same start at the
same dt. Per run: whether and when it reached the goal (wall time from the first state), how
long the arm stood before it moved (``start_s``: every joint is held until its module's first
answer), and the largest distance between the two effector paths, two ways: at the same time
since the arm started moving (``at_same_time_mm``, eq. 1's path interpolated between its steps:
the realtime arm late or early shows here) and from each realtime point to eq. 1's path, the
polyline through its steps (``off_path_mm``: the shape of the path). Eq. 1's steps are long at
the start (from the straight arm at n = 24 its first step moves the effector 800 mm), so the
distance to its sampled points would mostly measure that sampling. A realtime run's record
starts at the first state the launcher's observer heard; where that is not the start (it
matched the physics after the arm had moved: seen with 24 module processes), the run is
counted as reached or not but not compared (``compared`` False).

    python -m mdc_ros.bench.paths --modules 24 --isolation containers --runs 5
"""

import argparse
import csv
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from ..core import Chain, simulate
from ..launch.rosenv import free_domain, ros_env

DT = 0.01
GOAL = (0.0, 100.0)


def eq1_path(n, dt=DT, goal=GOAL):
    """Eq. 1's effector path (steps + 1, 2) and its time to the goal, s."""
    chain = Chain([100.0] * n)
    theta0 = np.radians([-1.0] + [0.0] * (n - 1))
    run = simulate(chain, theta0, goal, 1.0, dt, record_eigs=False)
    return np.array([chain.effector(theta) for theta in run.theta]), run.steps * dt


def read_record(path):
    """Times (s) and effector points (k, 2) of an ``mdc-launch --record`` CSV."""
    with open(path, newline='') as stream:
        rows = list(csv.DictReader(stream))
    t = np.array([float(r['t']) for r in rows])
    return t, np.array([[float(r['x']), float(r['y'])] for r in rows])


def start_index(points):
    """The index of the last state before the effector first moved."""
    moved = np.flatnonzero(np.linalg.norm(points - points[0], axis=1) > 0.0)
    return max(int(moved[0]) - 1, 0) if moved.size else 0


def distance_to_polyline(points, line):
    """Each point's distance to the polyline through ``line`` (k, 2)."""
    start, end = line[:-1], line[1:]
    along = end - start
    length2 = np.maximum(np.sum(along * along, axis=1), 1e-300)
    share = np.clip(np.einsum('pkd,kd->pk', points[:, None, :] - start[None], along) / length2,
                    0.0, 1.0)
    nearest = start[None] + share[..., None] * along[None]
    return np.min(np.linalg.norm(points[:, None, :] - nearest, axis=2), axis=1)


def compare(t, points, reference, dt=DT):
    """The two distances (mm) between a realtime path and eq. 1's ``reference``, the realtime
    clock started when the arm first moved; and that start (s)."""
    k0 = start_index(points)
    steps = np.clip((t[k0:] - t[k0]) / dt, 0.0, len(reference) - 1)
    below = np.minimum(np.floor(steps).astype(int), len(reference) - 2)
    share = (steps - below)[:, None]
    at = (1.0 - share) * reference[below] + share * reference[below + 1]
    same_time = np.linalg.norm(points[k0:] - at, axis=1)
    off_path = distance_to_polyline(points, reference)
    return float(same_time.max()), float(off_path.max()), float(t[k0])


def one_run(n, isolation, duration, log_dir):
    """One realtime run: its exit code, record, and the figures against eq. 1."""
    record = log_dir / f'run-{n}-{isolation}.csv'
    domain = free_domain()
    command = [sys.executable, '-m', 'mdc_ros.launch', '--modules', str(n), '--mode',
               'realtime', '--isolation', isolation, '--duration', str(duration), '--quiet',
               '--domain-id', str(domain), '--record', str(record), '--log-dir',
               str(log_dir / f'logs-{n}-{isolation}')]
    done = subprocess.run(command, env=ros_env(domain, log_dir), capture_output=True, text=True,
                          timeout=duration + 120, check=False)
    result = {'n': n, 'isolation': isolation, 'exit_code': done.returncode}
    reference, eq1_time = eq1_path(n)
    result['eq1_time_s'] = eq1_time
    if not record.exists():
        result['error'] = done.stderr[-500:]
        return result
    t, points = read_record(record)
    result['reached'] = done.returncode == 0
    result['compared'] = bool(np.linalg.norm(points[0] - reference[0]) < 1e-6)
    if result['compared']:
        distance = np.linalg.norm(points - np.array(GOAL), axis=1)
        reached = np.flatnonzero(distance <= 1e-3)
        result['time_to_goal_s'] = float(t[reached[0]]) if reached.size else None
        result['at_same_time_mm'], result['off_path_mm'], result['start_s'] = compare(
            t, points, reference)
    result['states'] = len(t)
    braked = [line for line in done.stdout.splitlines() if 'locked joints' in line]
    result['locked'] = braked[0].split(':', 1)[1].split(';')[0].strip() if braked else None
    return result


def run_paths(cases, runs, duration=60.0, progress=print):
    """``runs`` runs of each ``(n, isolation)`` case; one record each."""
    records = []
    with tempfile.TemporaryDirectory(prefix='mdc-paths-') as folder:
        for n, isolation in cases:
            for k in range(runs):
                record = one_run(n, isolation, duration, Path(folder))
                record['run'] = k + 1
                progress(f'paths n={n} {isolation} run {k + 1}: exit {record["exit_code"]}, '
                         f'goal at {record.get("time_to_goal_s")} s (eq. 1: '
                         f'{record["eq1_time_s"]:.2f} s), moving from '
                         f'{record.get("start_s", float("nan")):.3f} s, at the same time '
                         f'{record.get("at_same_time_mm", float("nan")):.3g} mm, off the path '
                         f'{record.get("off_path_mm", float("nan")):.3g} mm')
                records.append(record)
    return records


def table(records):
    """A markdown table of the runs, one row per case (median and range over its runs)."""
    lines = ['| n | isolation | reached | recorded from the start | time to goal s (median, '
             'range) | eq. 1 s | '
             "largest distance at the same time mm (median, max) | largest off eq. 1's path mm "
             '(median, max) |', '|---|---|---|---|---|---|---|---|']
    cases = sorted({(r['n'], r['isolation']) for r in records})
    for n, isolation in cases:
        rs = [r for r in records if (r['n'], r['isolation']) == (n, isolation)]
        times = [r['time_to_goal_s'] for r in rs if r.get('time_to_goal_s') is not None]
        same = [r['at_same_time_mm'] for r in rs if 'at_same_time_mm' in r]
        off = [r['off_path_mm'] for r in rs if 'off_path_mm' in r]
        shown_time = (f'{np.median(times):.2f} ({min(times):.2f}-{max(times):.2f})' if times
                      else '-')
        lines.append(
            f'| {n} | {isolation} | {sum(r.get("reached", False) for r in rs)} of {len(rs)} | '
            f'{sum(r.get("compared", False) for r in rs)} | {shown_time} | '
            f'{rs[0]["eq1_time_s"]:.2f} | '
            + (f'{np.median(same):.3g}, {max(same):.3g}' if same else '-') + ' | '
            + (f'{np.median(off):.3g}, {max(off):.3g}' if off else '-') + ' |')
    return '\n'.join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--modules', type=int, nargs='+', default=[24])
    parser.add_argument('--isolation', nargs='+', default=['containers'],
                        choices=('process', 'threads', 'containers'))
    parser.add_argument('--runs', type=int, default=5)
    parser.add_argument('--duration', type=float, default=60.0)
    parser.add_argument('--out', type=Path, help='write the records here (JSON)')
    args = parser.parse_args(argv)
    records = run_paths([(n, i) for n in args.modules for i in args.isolation], args.runs,
                        args.duration, progress=lambda text: print(text, file=sys.stderr))
    if args.out is not None:
        args.out.write_text(json.dumps(records, indent=1))
    print(table(records))
    return 0


if __name__ == '__main__':
    sys.exit(main())
