"""``mdc-bench``: the MDC runtime against bare rclpy on this machine, side by side in one run.

    mdc-bench --quick            # about 130 s here: a few n of each part
    mdc-bench --out bench-out    # the full run; also writes docs/benchmarks.md
    mdc-bench --systems process,process-global --modules 12,24 --window 4
                                 # those systems at those n only (docs untouched)

Writes OUT/bench.json (every figure, the machine, what else ran), OUT/bench.md (tables with
ratios to the baseline) and OUT/bench.png; progress goes to stderr. Timing targets are checked
here and reported, never asserted by the tests.
"""

import argparse
import datetime
import json
import os
import platform
import sys
import time
from dataclasses import asdict, replace
from importlib import metadata
from pathlib import Path

import psutil
from tqdm import tqdm

from . import core_bench, paths, report, startup
from .harness import memory_floor
from .scenarios import SYSTEMS, Settings, measure

PROCESS_TRIO = ('baseline', 'baseline-relay', 'modules-process', 'process')
THREADS_TRIO = ('baseline-threads', 'modules-threads', 'threads')
LOCKSTEP_TRIO = ('baseline-lockstep', 'modules-physics-lockstep', 'lockstep')
CONTAINERS_PAIR = ('baseline-threads', 'baseline-containers', 'containers')
def transport_pairs(n_realtime, n_lockstep):
    """The runtime on both transports at one n of each mode, next to each other."""
    return [('process', n_realtime), ('process-shm', n_realtime),
            ('lockstep', n_lockstep), ('lockstep-shm', n_lockstep)]


def topology_pairs(ns_realtime, ns_lockstep):
    """The runtime in both topologies at each n, neighbour (the default) first."""
    return [*[(s, n) for n in ns_realtime for s in ('process', 'process-global')],
            *[(s, n) for n in ns_lockstep for s in ('lockstep', 'lockstep-global')]]


PATH_RUNS = 5
"""Realtime runs of each paths case (``bench.paths``: the realtime path against eq. 1's)."""
HOLD_HZ = 95.0
"""A realtime system holds its 100 Hz target at this rate (the issue's 95 %)."""

PLANS = {
    # (system, n) in the order run: each MDC system right after its baseline at the same n, so
    # both see the same machine. 'extend': (system, n) -> further (system, n) run only when
    # that system held HOLD_HZ at that n ("and more if it holds").
    'quick': {
        'realtime': [*[(s, n) for n in (6, 12) for s in ('baseline', 'process')],
                     *[(s, 24) for s in ('baseline-threads', 'threads', 'baseline-containers',
                                         'containers')],
                     *[(s, 3) for s in LOCKSTEP_TRIO],
                     *transport_pairs(6, 3), *topology_pairs([6], [3])],
        'extend': {},
        'core': [3, 6, 24],
        'engine': [3, 24],
        'startup': [3],
        'paths': [],
        'settings': Settings(warmup=1.0, window=2.5, ready_timeout=40.0),
        'core_seconds': 0.3,
    },
    'full': {
        'realtime': [
            *[(s, n) for n in (3, 6, 12, 24, 48) for s in PROCESS_TRIO],
            *[('modules-physics', n) for n in (12, 24)],
            *[(s, n) for n in (6, 24, 64, 121) for s in THREADS_TRIO],
            *[(s, n) for n in (24, 48, 121) for s in CONTAINERS_PAIR],
            *[(s, n) for n in (24, 48) for s in ('baseline-lockstep', 'baseline-relay-lockstep',
                                                  'lockstep-global', 'lockstep',
                                                  'lockstep-containers')],
            *[(s, n) for n in (3, 6, 12) for s in LOCKSTEP_TRIO],
            *transport_pairs(6, 3), *transport_pairs(24, 12),
            *topology_pairs([3, 6, 12, 24, 48], [3, 6, 12, 24, 48]),
            *[(s, n) for n in (6, 24) for s in ('hosts-1', 'hosts-2')],
        ],
        'extend': {('modules-physics', 24): [('modules-physics', 48)]},
        'core': [3, 6, 24],
        'engine': [3, 6, 12, 24, 64, 121],
        'startup': [3, 24, 48],
        'paths': [(24, 'process'), (24, 'containers'), (48, 'containers')],
        'settings': Settings(warmup=2.0, window=6.0, ready_timeout=60.0),
        'core_seconds': 1.5,
    },
}

DOCS = Path(__file__).resolve().parents[2] / 'docs'


def progress(text, bar=None):
    line = f'[mdc-bench {time.strftime("%H:%M:%S")}] {text}'
    if bar is not None:
        bar.write(line, file=sys.stderr)  # above the bar, which stays at the bottom
    else:
        print(line, file=sys.stderr, flush=True)


def select(plan, systems=None, modules=None, window=None):
    """``plan`` cut down to ``systems`` and/or ``modules`` (each a list, or None: all) and with
    a measuring ``window`` of that many s. With ``systems`` and ``modules`` both given it is
    every system at every n, in that order; a cut plan runs no core or engine part."""
    unknown = sorted(set(systems or ()) - set(SYSTEMS))
    if unknown:
        raise ValueError(f"unknown system(s) {', '.join(unknown)}; known: "
                         + ', '.join(SYSTEMS))
    if modules is not None and any(n < 1 for n in modules):
        raise ValueError(f'--modules must be positive, got {modules}')
    if window is not None and not window > 0.0:
        raise ValueError(f'--window must be > 0 s, got {window}')
    cut = dict(plan)
    if systems is not None and modules is not None:
        cut['realtime'] = [(s, n) for n in modules for s in systems]
    elif systems is not None or modules is not None:
        cut['realtime'] = [(s, n) for s, n in plan['realtime']
                           if (systems is None or s in systems)
                           and (modules is None or n in modules)]
    if systems is not None or modules is not None:
        cut.update(extend={}, core=[], engine=[], startup=[], paths=[])
    if window is not None:
        cut['settings'] = replace(plan['settings'], window=window)
    if not cut['realtime'] and not cut['core']:
        raise ValueError('the selection leaves nothing to run')
    return cut


def machine():
    model = platform.processor()
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass

    def version(name):
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            return 'unknown'

    return {
        'cpu_count': psutil.cpu_count(),
        'cpu_model': model,
        'memory_gb': psutil.virtual_memory().total / 1e9,
        'platform': platform.platform(),
        'python': platform.python_version(),
        'rclpy': version('ros-jazzy-rclpy'),
        'numpy': version('numpy'),
        'rmw': os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp (default)'),
        'load_average': os.getloadavg(),
    }


def summarize_concurrent(scenarios):
    """Every outside process seen busy in some window, with its largest CPU share."""
    busiest = {}
    for record in scenarios:
        for busy in record.get('concurrent', []):
            key = busy['cmdline']
            if key not in busiest or busy['cpu_percent'] > busiest[key]['cpu_percent']:
                busiest[key] = busy
    return sorted(busiest.values(), key=lambda b: -b['cpu_percent'])


def log_line(record):
    if 'rate_hz' not in record:
        return f"{record['system']} n={record['n']}: {record.get('error', 'no result')}"
    lat = record['latency_ms']['publish']
    p99 = '-' if lat['p99'] is None else f"{lat['p99']:.2f}"
    cpu, rss = record['cpu_percent']['per_module'], record['rss_mb']['per_module']

    def hz(value):
        return '-' if value is None else f'{value:.1f}'

    unheard = record.get('unheard')
    slowest = (f'modules {unheard} not heard' if unheard
               else f"slowest {hz(record['rate_hz']['min'])} Hz")
    return (f"{record['system']} n={record['n']}: {slowest}, "
            f"states {hz(record['state_rate_hz'])} Hz, p99 {p99} ms, "
            f"CPU/module {cpu or 0:.1f} %, RSS/module {rss or 0:.1f} MB "
            f"({record['wall_s']:.0f} s)")


def run(plan, out, settings=None, docs=None):
    """Run ``plan`` (a ``PLANS`` entry), write OUT/bench.{json,md,png}; return the results."""
    settings = settings or plan['settings']
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    settings = replace(settings, log_dir=out / 'logs')
    started = time.monotonic()
    results = {
        'quick': plan is PLANS['quick'],
        'started': datetime.datetime.now(datetime.UTC).strftime('%Y-%m-%d %H:%M UTC'),
        'machine': machine(),
        'settings': {k: str(v) if isinstance(v, Path) else v
                     for k, v in asdict(settings).items()},
        'scenarios': [],
        'core': [],
    }
    queue = list(plan['realtime'])
    starts = [(s, n) for n in plan.get('startup', []) for s in startup.SYSTEMS]
    cases = plan.get('paths', [])
    bar = tqdm(total=len(queue) + len(plan['core']) + len(starts) + PATH_RUNS * len(cases),
               desc='mdc-bench', unit='part', file=sys.stderr,
               disable=None)  # no bar when stderr is no terminal
    while queue:
        system, n = queue.pop(0)
        bar.set_postfix_str(f'{system} n={n}')
        progress(f'{system} n={n} ...', bar)
        record = measure(system, n, settings)
        results['scenarios'].append(record)
        progress(log_line(record), bar)
        bar.update()
        if (report.figure(record, 'rate') or 0.0) >= HOLD_HZ:
            more = plan.get('extend', {}).get((system, n), [])
            queue[:0] = more
            bar.total += len(more)
    results['startup'] = []
    for system, n in starts:
        bar.set_postfix_str(f'start {system} n={n}')
        record = startup.measure(system, n, settings)
        results['startup'].append(record)
        progress(f'start {system} n={n}: ' + (record['error'] if 'error' in record else
                 f"first state {record['first_state_s']:.2f} s, all answered "
                 f"{record['answered_s']:.2f} s, restart {record['restart_s']:.3f} s"), bar)
        bar.update()
    results['paths'] = []
    for case in cases:
        bar.set_postfix_str(f'paths n={case[0]} {case[1]}')

        def said(text):
            progress(text, bar)
            bar.update()

        results['paths'] += paths.run_paths([case], PATH_RUNS, progress=said)
    for n in plan['core']:
        bar.set_postfix_str(f'core n={n}')
        record = core_bench.measure(n, plan['core_seconds'])
        results['core'].append(record)
        f = record['per_s']
        progress(f"core n={n}: {f['single']:,.0f}/s single, {f['vectorised']:,.0f}/s "
                 'vectorised', bar)
        bar.update()
    bar.close()
    engine = [(n, s) for n in plan.get('engine', []) for s in core_bench.ENGINE_SUBSTEPS]
    results['engine'] = [core_bench.engine_step(n, substeps=s) for n, s in engine]
    progress('physics engine step: ' + ', '.join(
        f"n={e['n']} x{e['substeps']} {e['step_ms']:.2f} ms" for e in results['engine']))
    results['engine_tracking'] = [core_bench.engine_tracking(n, s) for n, s in engine]
    progress('engine tracking, gap/step p50: ' + ', '.join(
        f"n={t['n']} x{t['substeps']} {t['gap_p50']:.3f}" for t in results['engine_tracking']))
    results['memory_floor'] = memory_floor()
    results['wall_s'] = time.monotonic() - started
    results['targets'] = report.evaluate_targets(results)
    results['concurrent_summary'] = summarize_concurrent(results['scenarios'])
    (out / 'bench.json').write_text(json.dumps(results, indent=1, default=float) + '\n')
    text = report.markdown(results)
    (out / 'bench.md').write_text(text)
    report.plot(results, out / 'bench.png')
    if docs is not None:
        report.plot(results, docs / 'figures' / 'bench.png')
        page = docs / 'benchmarks.md'
        existing = page.read_text() if page.exists() else ''
        page.write_text(report.docs_page(existing, text))
    progress(f'wrote {out}/bench.json, bench.md, bench.png in {results["wall_s"]:.0f} s')
    return results


def names(text):
    return [t.strip() for t in text.split(',') if t.strip()]


def numbers(text):
    try:
        return [int(t) for t in names(text)]
    except ValueError:
        raise argparse.ArgumentTypeError(f'a comma-separated list of n, got {text!r}') from None


def main(argv=None):
    parser = argparse.ArgumentParser(prog='mdc-bench', description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true',
                        help='a short run (about 130 s on a 2-core machine)')
    parser.add_argument('--out', type=Path, default=Path('bench-out'), help='output directory')
    parser.add_argument('--docs', type=Path, default=DOCS,
                        help='full run: write DOCS/benchmarks.md and DOCS/figures/bench.png')
    parser.add_argument('--no-docs', action='store_true', help='full run: do not touch docs')
    parser.add_argument('--systems', type=names, metavar='A,B',
                        help='only these systems (' + ', '.join(SYSTEMS) + ')')
    parser.add_argument('--modules', type=numbers, metavar='N,M',
                        help='only these n (with --systems: each system at each n)')
    parser.add_argument('--window', type=float, metavar='S', help='measuring window, s')
    args = parser.parse_args(argv)
    try:
        plan = select(PLANS['quick' if args.quick else 'full'], args.systems, args.modules,
                      args.window)
    except ValueError as error:
        parser.error(str(error))
    cut = args.systems is not None or args.modules is not None
    docs = None if args.quick or args.no_docs or cut else args.docs
    results = run(plan, args.out, docs=docs)
    for row in results['targets']:
        state = {True: 'holds', False: 'MISSED', None: 'not measured'}[row['holds']]
        value = '-' if row['value'] is None else f"{row['value']:.4g}"
        print(f"{row['target']}: {value} {row['unit']} ({row['limit']}): {state}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
