"""``mdc-analysis laws``: the module laws (``core.laws``) tuned, compared and judged.

1. **Tuning.** Every law's parameters are picked from a stated grid (``GRIDS``) on training
   problems of their own (seed ``TRAIN_SEED``, ``TRAIN_NS``, ``TRAIN_TRIALS`` each; never the
   problems of the comparison). The rule, in this order: keep the candidates whose three-module
   demo (the paper's start (-1, 0, 0) deg to (0, 100) mm) ends within ``DEMO_DEG`` of the
   proportional law's answer, if any does; then the highest success; then the shortest median
   time to the goal; then the smallest median final distance. ``pid`` starts from ``pi``'s pick
   and adds the derivative (its grid is kd and tau).
2. **Comparison.** Every tuned law and the classical solvers of ``compare`` on the same seeded
   problems (``compare.problems``, seed ``SEED``, ``TRIALS`` per n, n = 2..24), free and with one
   seeded joint locked, with ``compare``'s budget and tolerance (100 s, 0.001 mm): success,
   within 1 mm, median time to the goal (simulated s; the solvers are not controllers and have
   none, their iterations are given), joint travel, overshoot, the worst sampled multiplier
   ``|1 + dt lambda|`` of the law's augmented matrix along the way, and the joint speed left at
   the stop.
3. **Rates on other sets and horizons.** The same rates on a second report set (seed
   ``REPORT_SEED``, ``REPORT_TRIALS`` problems per n of ``REPORT_NS``, free chains), on a
   near-reach set (goals at ``NEAR_SHARE`` of the reach, seed ``NEAR_SEED``), and against the
   horizon: one run of ``HORIZONS_S[-1]`` s per law on the second set, the share within tol by
   each of ``HORIZONS_S`` read off each run's first time within tol, and what the misses at
   the comparison's budget are doing (distance still falling, the small eigenvalue of S).
   Every rate is given with its count and 95 % Wilson interval.
4. **Robustness.** At n = 12 and 24, one seeded module per run answers ``LATE_STEPS`` steps
   late, or sees its views with normal noise of ``NOISE_RAD`` (``core.batch.simulate_batch``'s
   ``delay``, ``view_noise``, ``faulty``).
5. **Structure at the goal.** The eigenvalues of each law's augmented matrix on exact goal
   configurations (``core.equilibria.goal_configurations``): how many move the effector, how
   many are marginal, how many of those are defective (a Jordan block: a drift, not a rest).

``run`` writes ``OUT/laws.md`` and its figures and data into ``OUT/figures``.
"""

import time
from dataclasses import replace
from itertools import product
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import MaxNLocator

from ..core import Chain, classify, eigenvalues, simulate
from ..core.batch import simulate_batch
from ..core.equilibria import goal_configurations
from ..core.laws import LAWS, Law, alignment, law_field, law_matrix
from ..core.simulate import default_dt
from . import alignment_age
from .alignment_age import needs_markdown
from .baselines import SOLVERS
from .common import (
    Progress,
    degrees,
    draw_arm,
    markdown_table,
    rate_text,
    save_figure,
    wilson_interval,
    wrapped_distance,
    write_csv,
    write_json,
)
from .compare import NEAR_MM, STOP, problem_distribution, problems, solve_baseline

SEED, TRIALS, NS = 7, 40, (2, 3, 4, 5, 6, 8, 10, 12, 16, 20, 24)
TRAIN_SEED, TRAIN_TRIALS, TRAIN_NS = 1507, 20, (6, 12, 24)
REPORT_SEED, REPORT_TRIALS, REPORT_NS = 2611, 200, (12, 24)
"""The second report set: drawn as the comparison's (``compare.problems``), its own seed."""

NEAR_SEED, NEAR_TRIALS, NEAR_NS, NEAR_SHARE = 2612, 100, (12, 24), (0.8, 0.95)
"""The near-reach set: goals at ``NEAR_SHARE`` of the reach, starts as in ``compare.problems``."""

HORIZONS_S = (10.0, 100.0, 1000.0)
"""Simulated seconds at which the share reached is read off one long run per law; the middle
one is the comparison's budget."""

ROBUST_NS, LATE_STEPS, NOISE_RAD = (12, 24), 5, 0.01
DEMO = {'lengths': (100.0, 100.0, 100.0), 'start_deg': (-1.0, 0.0, 0.0), 'goal': (0.0, 100.0)}
DEMO_DEG = 0.1
"""A law keeps MDC's behaviour at n = 3 when the demo ends within this of ``p``'s answer."""

TARGET = {'n': 24, 'success': 0.95, 'travel_vs_dls': 1.2}
"""Issue 15's target: success at n = 24 (free) and median joint travel against DLS's."""

GRIDS = {
    'p': {},
    'pi': {'ki': (0.3, 1.0, 3.0), 'windup': (1e-4, 1e-3, 1e-2, np.inf)},
    'pid': {'kd': (0.002, 0.01, 0.05), 'tau': (0.02, 0.1)},
    'boost': {'floor': (0.1, 0.25, 0.5), 'near': (0.02, 0.05, 0.1)},
}
SAMPLES = 400
"""Recorded path samples per run (overshoot and multipliers are read off them)."""

MULTIPLIER_SAMPLES = 100
"""Of those, this many (evenly spaced) get the eigenvalues of the augmented matrix."""

STYLE = {'p': 'ko-', 'pi': 'C0o-', 'pid': 'C1s--', 'boost': 'r^-', 'CCD': 'C2x:',
         'Jacobian transpose': 'C3+:', 'DLS': 'C4v:', 'FABRIK': 'C5d:'}
LINE = {'p': 'k-', 'pi': 'C0-', 'pid': 'C1--', 'boost': 'r-'}


QUICK_SECONDS = 10.0
"""The budget of ``--quick`` (the tests), s of simulated time; the real runs use compare's."""


def budget(quick):
    """Simulated seconds a run may take."""
    return QUICK_SECONDS if quick else STOP['mdc_horizon_s']


def horizons(quick):
    """The horizons the share reached is read at, s; the middle one is ``budget(quick)``."""
    return (1.0, QUICK_SECONDS, 2.0 * QUICK_SECONDS) if quick else HORIZONS_S


def horizon(n, seconds):
    """``(dt, max_steps)`` of a budget of ``seconds`` for n modules."""
    dt = default_dt(n, STOP['gain'])
    return dt, int(round(seconds / dt))


def run_law(law, chain, starts, goals, locks=None, record=True, seconds=None, every=None,
            **faults):
    """``simulate_batch`` under ``law`` with compare's budget (or ``seconds``); ``locks`` (B,)
    joint or -1; the path recorded ``SAMPLES`` times (or every ``every`` steps)."""
    dt, steps = horizon(chain.n, STOP['mdc_horizon_s'] if seconds is None else seconds)
    locked = () if locks is None else (
        np.arange(chain.n)[None, :] == np.asarray(locks)[:, None])
    return simulate_batch(chain, starts, goals, STOP['gain'], dt, tol=STOP['tol_mm'],
                          max_steps=steps, locked=locked, law=law,
                          record_every=(every or max(1, steps // SAMPLES)) if record else 0,
                          **faults)


def demo_answer(law, seconds):
    """Final angles of the three-module demo under ``law``, deg, and whether it converged
    within ``seconds``."""
    chain = Chain(DEMO['lengths'])
    dt, steps = horizon(chain.n, seconds)
    run = simulate(chain, np.radians(DEMO['start_deg']), DEMO['goal'], STOP['gain'], dt,
                   tol=STOP['tol_mm'], max_steps=steps, record_eigs=False, law=law)
    return np.degrees(run.final), run.converged


def _median(values):
    values = np.asarray(values, dtype=float)
    return float(np.median(values)) if values.size else None


def score(law, sets, seconds):
    """Success, median time and median final distance of ``law`` on training ``sets``."""
    ok, times, distances = [], [], []
    for chain, goals, starts, _ in sets:
        run = run_law(law, chain, starts, goals, record=False, seconds=seconds)
        ok.append(run.converged)
        times.append(run.steps[run.converged] * run.dt)
        distances.append(run.distance)
    ok = np.concatenate(ok)
    return {'reached': int(ok.sum()), 'trials': int(ok.size), 'success': float(ok.mean()),
            'median_time_s': _median(np.concatenate(times)),
            'median_distance_mm': _median(np.concatenate(distances))}


def _better(row):
    """Sort key of the tuning rule (smaller is better)."""
    time = row['median_time_s']
    return (not row['keeps_demo'], -row['success'], np.inf if time is None else time,
            row['median_distance_mm'])


def tune(quick, progress):
    """Every law's pick from its grid: ``(laws {name: Law}, rows of every candidate)``."""
    rng = np.random.default_rng(TRAIN_SEED)
    ns, trials = ((4,), 3) if quick else (TRAIN_NS, TRAIN_TRIALS)
    sets = [problems(n, trials, rng) for n in ns]
    seconds = budget(quick)
    reference, _ = demo_answer(Law('p'), seconds)
    picked, rows = {}, []
    for name in LAWS:
        base = picked.get('pi', Law('pi')) if name == 'pid' else Law(name)
        grid = GRIDS[name]
        values = [v[:2] if quick else v for v in grid.values()]
        candidates = []
        for combo in product(*values):
            law = replace(base, name=name, **dict(zip(grid, combo, strict=True)))
            answer, converged = demo_answer(law, seconds)
            row = {'law': name, 'parameters': law.describe(), **score(law, sets, seconds),
                   'demo_deg': np.round(answer, 3).tolist(), 'demo_converged': bool(converged),
                   'demo_off_deg': float(np.max(np.abs(answer - reference))),
                   'keeps_demo': bool(converged and np.max(np.abs(answer - reference))
                                      <= DEMO_DEG)}
            candidates.append((row, law))
            progress.step(note=f'tuning {law.describe()}')
        best_row, best = min(candidates, key=lambda c: _better(c[0]))
        picked[name] = best
        for row, law in candidates:
            rows.append({**row, 'picked': law == best})
    return picked, rows


def overshoot(chain, path, starts, goals):
    """How far past the goal each effector went along its start-to-goal line, mm (>= 0).

    ``path`` (S, B, n) is the recorded run; samples after a run's stop repeat its final angles.
    """
    effector = chain.effector(path)  # (S, B, 2)
    start = chain.effector(starts)
    line = goals - start
    unit = line / np.maximum(np.linalg.norm(line, axis=-1, keepdims=True), 1e-300)
    beyond = np.einsum('sbi,bi->sb', effector - goals[None], unit)
    return np.maximum(beyond.max(axis=0), 0.0)


def worst_multiplier(law, chain, run, goals, locks):
    """Per run, the largest ``|1 + dt lambda|`` of the non-marginal modes of the law's
    augmented matrix on ``MULTIPLIER_SAMPLES`` samples of its recorded path up to its stop."""
    taken = np.unique(np.linspace(0, run.path.shape[0] - 1, MULTIPLIER_SAMPLES).astype(int))
    worst = np.zeros(run.theta.shape[0])
    tol = max(1e-6, 10.0 * STOP['tol_mm'] / chain.reach)
    for b in range(run.theta.shape[0]):
        reached = taken[run.path_steps[taken] <= run.steps[b]]
        locked = () if locks is None or locks[b] < 0 else (int(locks[b]),)
        values = eigenvalues(chain, run.path[reached, b], goals[b], STOP['gain'], locked,
                             law=law)
        stability, _ = classify(values, STOP['gain'], tol)
        sampled = np.where(stability == 'marginal', 0.0, np.abs(1.0 + run.dt * values))
        worst[b] = np.nanmax(sampled) if sampled.size else 0.0
    return worst


def law_rows(law, chain, goals, starts, locks, variant, dls_travel, seconds):
    """The comparison row of one law on one problem set."""
    run = run_law(law, chain, starts, goals, None if variant == 'free' else locks,
                  seconds=seconds)
    ok = run.converged
    travel = degrees(wrapped_distance(run.theta, starts))
    speed, _ = law_field(chain, run.theta, goals, STOP['gain'], law, run.state)
    if variant != 'free':
        speed[np.arange(len(locks)), locks] = 0.0
    both = ok & np.isfinite(dls_travel)
    return {
        'reached': int(ok.sum()),
        'within_1mm': int(np.sum(run.distance <= NEAR_MM)),
        'success_rate': float(ok.mean()),
        'within_1mm_rate': float(np.mean(run.distance <= NEAR_MM)),
        'median_time_s': _median(run.steps[ok] * run.dt),
        'median_iterations': _median(run.steps[ok]),
        'median_joint_travel_deg': _median(travel[ok]),
        'travel_vs_dls': _median(travel[both] / dls_travel[both]) if both.any() else None,
        'median_overshoot_mm': _median(overshoot(chain, run.path, starts, goals)),
        'worst_multiplier': float(np.max(worst_multiplier(
            law, chain, run, goals, None if variant == 'free' else locks))),
        'max_speed_at_stop_deg_s': float(np.degrees(np.abs(speed[ok]).max())) if ok.any()
        else None,
    }


def compare_laws(laws, quick, progress):
    """Rows per n, variant and method: the laws and the classical solvers."""
    rng = np.random.default_rng(SEED)
    ns, trials = ((2, 4), 3) if quick else (NS, TRIALS)
    rows = []
    for n in ns:
        chain, goals, starts, locked_joint = problems(n, trials, rng)
        for variant, locks in (('free', np.full(trials, -1)), ('locked', locked_joint)):
            base = {'n': n, 'variant': variant, 'trials': trials}
            dls_travel = None
            for method in SOLVERS:
                theta, iterations, ok, _, distance = solve_baseline(method, chain, starts,
                                                                    goals, locks)
                travel = degrees(wrapped_distance(theta, starts))
                if method == 'DLS':
                    dls_travel = np.where(ok, travel, np.nan)
                rows.append({**base, 'method': method, 'reached': int(ok.sum()),
                             'within_1mm': int(np.sum(distance <= NEAR_MM)),
                             'success_rate': float(ok.mean()),
                             'within_1mm_rate': float(np.mean(distance <= NEAR_MM)),
                             'median_time_s': None, 'median_iterations': _median(iterations[ok]),
                             'median_joint_travel_deg': _median(travel[ok]),
                             'travel_vs_dls': None, 'median_overshoot_mm': None,
                             'worst_multiplier': None, 'max_speed_at_stop_deg_s': None})
            for name, law in laws.items():
                rows.append({**base, 'method': name, **law_rows(
                    law, chain, goals, starts, locks, variant, dls_travel, budget(quick))})
            progress.step(note=f'n = {n} {variant}')
    return rows


def robustness(laws, quick, progress):
    """Success with one late or one noisy module per run, free chains."""
    rng = np.random.default_rng(SEED + 1)
    ns, trials = ((4,), 3) if quick else (ROBUST_NS, TRIALS)
    rows = []
    for n in ns:
        chain, goals, starts, _ = problems(n, trials, rng)
        faulty = np.zeros((trials, n), dtype=bool)
        faulty[np.arange(trials), rng.integers(0, n, trials)] = True
        for fault, options in (('none', {}), ('late', {'delay': LATE_STEPS}),
                               ('noisy', {'view_noise': NOISE_RAD})):
            for name, law in laws.items():
                run = run_law(law, chain, starts, goals, record=False, faulty=faulty, seed=n,
                              seconds=budget(quick), **options)
                rows.append({'n': n, 'fault': fault, 'law': name, 'trials': trials,
                             'reached': int(run.converged.sum()),
                             'within_1mm': int(np.sum(run.distance <= NEAR_MM)),
                             'success_rate': float(run.converged.mean()),
                             'within_1mm_rate': float(np.mean(run.distance <= NEAR_MM)),
                             'median_distance_mm': float(np.median(run.distance))})
            progress.step(note=f'robustness n = {n} {fault}')
    return rows


def solver_rows(chain, goals, starts, base):
    """The classical solvers' reached and within-1-mm counts on free chains."""
    rows = []
    for method in SOLVERS:
        _, _, ok, _, distance = solve_baseline(method, chain, starts, goals,
                                               np.full(len(goals), -1))
        rows.append({**base, 'method': method, 'reached': int(ok.sum()),
                     'within_1mm': int(np.sum(distance <= NEAR_MM)), 'median_time_s': None})
    return rows


def reached_within(first_step, dt, limits):
    """(L,) int: how many runs had reached the goal by each of ``limits`` (s), from each run's
    first step within tol ``first_step`` (B,), inf for a run that never got there."""
    steps = np.round(np.asarray(limits, dtype=float) / dt)
    return np.sum(np.asarray(first_step, dtype=float)[None, :] <= steps[:, None], axis=1)


def long_run(law, chain, starts, goals, limits):
    """One run of ``limits[-1]`` s per problem under ``law``, sampled every ``limits[0]`` s.

    Returns ``(run, first_step, distance, sigma)``: the ``BatchRun``, each run's first step
    within tol (inf if none), and on every sample (S, B) the effector's distance to the goal,
    mm, and the small eigenvalue of the chain's alignment matrix S (``core.laws.alignment``),
    whose r n sigma is the rate of the effector's slow direction near the goal.
    """
    dt, steps = horizon(chain.n, limits[-1])
    every = int(round(limits[0] / dt))
    run = run_law(law, chain, starts, goals, seconds=limits[-1], every=every)
    first = np.where(run.converged, run.steps, np.inf)
    # the recording ends when every run has stopped; later samples repeat the final angles
    path = np.concatenate([run.path, np.repeat(run.theta[None], steps // every + 1
                                               - len(run.path), axis=0)])
    points = chain.points(path)  # (S, B, n + 1, 2)
    distance = np.linalg.norm(points[..., -1, :] - goals[None], axis=-1)
    sigma = np.linalg.eigvalsh(alignment(points[..., -1:, :] - points[..., :-1, :]))[..., 0]
    return run, first, distance, sigma


def second_set(laws, quick, progress):
    """The second report set, free chains: the solvers, and per law one long run read at every
    horizon. Returns ``(rows, first_times)``, the latter {``'n law'``: sorted times within tol,
    s} for the figure."""
    rng = np.random.default_rng(REPORT_SEED)
    ns, trials = ((4,), 3) if quick else (REPORT_NS, REPORT_TRIALS)
    limits = horizons(quick)
    rows, first_times = [], {}
    for n in ns:
        chain, goals, starts, _ = problems(n, trials, rng)
        base = {'n': n, 'trials': trials}
        rows += solver_rows(chain, goals, starts, base)
        for name, law in laws.items():
            run, first, distance, sigma = long_run(law, chain, starts, goals, limits)
            at = int(round(limits[1] / limits[0]))  # the sample at the comparison's budget
            by = reached_within(first, run.dt, limits)
            missed = first > round(limits[1] / run.dt)
            never = ~run.converged
            rows.append({
                **base, 'method': name, 'reached': int(by[1]),
                'within_1mm': int(np.sum(distance[at] <= NEAR_MM)),
                'median_time_s': _median(first[run.converged] * run.dt),
                'horizons_s': list(limits), 'reached_by': by.tolist(),
                'misses': int(missed.sum()),
                'misses_reached_later': int(np.sum(missed & run.converged)),
                'misses_still_closing_in': int(np.sum(never & (run.reason == 'horizon')
                                                      & (distance[-1] < distance[-2]))),
                'misses_settled': int(np.sum(missed & (run.reason == 'settled'))),
                'median_miss_distance_mm': _median(distance[at][missed]),
                'median_miss_sigma': _median(sigma[at][missed]),
                'median_reached_sigma': _median(sigma[at][~missed]),
            })
            first_times[f'{n} {name}'] = np.sort(first[run.converged] * run.dt).tolist()
            progress.step(note=f'long runs n = {n} {name}')
    return rows, first_times


def near_reach(laws, quick, progress):
    """Rates on the near-reach set (goals at ``NEAR_SHARE`` of the reach), free chains, the
    comparison's budget."""
    rng = np.random.default_rng(NEAR_SEED)
    ns, trials = ((4,), 3) if quick else (NEAR_NS, NEAR_TRIALS)
    rows = []
    for n in ns:
        chain, goals, starts, _ = problems(n, trials, rng, NEAR_SHARE)
        base = {'n': n, 'trials': trials}
        rows += solver_rows(chain, goals, starts, base)
        for name, law in laws.items():
            run = run_law(law, chain, starts, goals, record=False, seconds=budget(quick))
            rows.append({**base, 'method': name, 'reached': int(run.converged.sum()),
                         'within_1mm': int(np.sum(run.distance <= NEAR_MM)),
                         'median_time_s': _median(run.steps[run.converged] * run.dt)})
        progress.step(note=f'near reach n = {n}')
    return rows


def structure(laws, quick):
    """Mode counts of each law's augmented matrix at exact goal configurations."""
    ns = (3, 5) if quick else (3, 4, 6, 8, 12, 16, 24)
    rows = []
    for name, law in laws.items():
        for n in ns:
            chain = Chain([100.0] * n)
            # half the reach, or less for long chains: random distal angles seldom reach far
            goal = np.array([0.0, min(0.5 * chain.reach, 150.0 * np.sqrt(n))])
            thetas = goal_configurations(chain, goal, samples=4 if quick else 12, seed=n)
            if not len(thetas):
                raise RuntimeError(f'no goal configuration drawn for n = {n}, goal {goal}')
            counts = {'moving': [], 'stable': [], 'marginal': [], 'unstable': [],
                      'defective': [], 'slowest_moving': []}
            for theta in thetas:
                a = law_matrix(chain, theta, goal, STOP['gain'], law)
                values, vectors = np.linalg.eig(a)
                stability, _ = classify(values, STOP['gain'], 1e-6)
                jac = chain.jacobian(theta)
                motion = np.linalg.norm(jac @ vectors[:n], axis=0) / np.linalg.norm(jac, 2)
                moving = (motion > 1e-6) & (stability == 'stable')
                marginal = int(np.sum(stability == 'marginal'))
                rank = np.linalg.matrix_rank(a, tol=1e-8 * max(1.0, np.abs(a).max()))
                nullity = a.shape[0] - rank
                counts['moving'].append(int(moving.sum()))
                counts['stable'].append(int(np.sum(stability == 'stable')))
                counts['marginal'].append(marginal)
                counts['unstable'].append(int(np.sum(stability == 'unstable')))
                counts['defective'].append(int(marginal - nullity))
                counts['slowest_moving'].append(float(-np.max(values.real[moving])))
            rows.append({'law': name, 'n': n, 'size': int(a.shape[0]),
                         'configurations': len(thetas),
                         **{k: sorted(set(v)) for k, v in counts.items()
                            if k != 'slowest_moving'},
                         'slowest_moving_rate': float(min(counts['slowest_moving']))})
    return rows


def trajectory_problem(quick):
    """The long-chain problem the trajectory figure shows: the first comparison problem at the
    largest n that ``p`` misses (the first one if it misses none)."""
    n = 4 if quick else max(NS)
    rng = np.random.default_rng(SEED)
    for m in ((2, 4) if quick else NS):
        chain, goals, starts, _ = problems(m, 3 if quick else TRIALS, rng)
        if m == n:
            break
    run = run_law(Law('p'), chain, starts, goals, record=False, seconds=budget(quick))
    missed = np.flatnonzero(~run.converged)
    k = int(missed[0]) if missed.size else 0
    return chain, starts[k], goals[k], k


def _trajectory_figure(laws, quick, out):
    chain, start, goal, k = trajectory_problem(quick)
    fig, axes = plt.subplots(1, len(laws) + 1, figsize=(4.2 * (len(laws) + 1), 5.0),
                             layout='constrained')
    summary = {}
    for ax, (name, law) in zip(axes, laws.items(), strict=False):
        run = run_law(law, chain, start[None], goal[None], seconds=budget(quick), every=1)
        path = chain.effector(run.path[:, 0])
        draw_arm(ax, chain, start, color='0.7', lw=1.0)
        draw_arm(ax, chain, run.theta[0], goal, color='tab:blue', lw=1.5)
        ax.plot(path[:, 0], path[:, 1], 'r-', lw=1.0, label='effector')
        result = (f'reached in {run.steps[0] * run.dt:.1f} s' if run.converged[0]
                  else f'{run.distance[0]:.3g} mm away at {budget(quick):g} s')
        ax.set(title=f'{law.describe()}\n{result}', aspect='equal')
        distance = np.linalg.norm(path - goal, axis=-1)
        end = run.steps[0] + 1
        axes[-1].semilogy(run.path_steps[:end] * run.dt, np.maximum(distance[:end], 1e-6),
                          LINE[name], label=name)
        summary[name] = {'converged': bool(run.converged[0]),
                         'time_s': float(run.steps[0] * run.dt),
                         'distance_mm': float(run.distance[0])}
    axes[-1].axhline(STOP['tol_mm'], color='0.5', lw=0.8, ls=':')
    axes[-1].set(xlabel='t (s)', ylabel='effector to goal (mm)', title='Distance to the goal')
    axes[-1].legend()
    fig.suptitle(f'n = {chain.n}, comparison problem {k} (grey: start, blue: end)')
    return save_figure(fig, out, 'laws_trajectory'), {'n': chain.n, 'problem': k, **summary}


def _horizon_figure(rows, first_times, out):
    """Share of the second set's problems within tol against the simulated time, per n."""
    ns = sorted({r['n'] for r in rows if 'reached_by' in r})
    fig, axes = plt.subplots(1, len(ns), figsize=(6.5 * len(ns), 4.8), layout='constrained',
                             squeeze=False)
    for ax, n in zip(axes[0], ns, strict=True):
        for row in (r for r in rows if r['n'] == n and 'reached_by' in r):
            times = np.asarray(first_times[f'{n} {row["method"]}'])
            limits = row['horizons_s']
            line, = ax.step(np.concatenate([[limits[0] / 100.0], times, [limits[-1]]]),
                            np.arange(times.size + 2).clip(max=times.size) / row['trials'],
                            LINE[row['method']], where='post', label=row['method'])
            low, high = np.transpose([wilson_interval(k, row['trials'])
                                      for k in row['reached_by']])
            share = np.asarray(row['reached_by']) / row['trials']
            ax.errorbar(limits, share, yerr=[share - low, high - share], fmt='none',
                        ecolor=line.get_color(), capsize=3)
        for limit in limits:
            ax.axvline(limit, color='0.6', lw=0.8, ls=':')
        ax.set(xscale='log', xlabel='simulated time t (s)', ylabel='share within tol by t',
               title=f'n = {n}, {row["trials"]} problems', ylim=(0.0, 1.02))
        ax.legend(loc='lower right')
    fig.suptitle(f'Goal reached within {STOP["tol_mm"]:g} mm by time t (one run of '
                 f'{limits[-1]:g} s per law; bars: 95 % Wilson intervals)')
    return save_figure(fig, out, 'laws_horizon')


def _against_n(rows, panels, title, out, name):
    fig, axes = plt.subplots(1, len(panels), figsize=(6.5 * len(panels), 4.8),
                             layout='constrained')
    for ax, (variant, key, label, log) in zip(np.atleast_1d(axes), panels, strict=True):
        for method in (*SOLVERS, *LAWS):  # the laws drawn last, on top
            chosen = [r for r in rows if r['method'] == method and r['variant'] == variant
                      and r[key] is not None]
            if chosen:
                law = method in LAWS
                ax.plot([r['n'] for r in chosen], [r[key] for r in chosen], STYLE[method],
                        ms=6 if law else 4, lw=1.8 if law else 1.0, alpha=1.0 if law else 0.7,
                        label=method)
        ax.set(xlabel='modules n', ylabel=label, title=f'{label} ({variant})')
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        if log:
            ax.set_yscale('log')
    for ax in np.atleast_1d(axes):  # each panel names what it shows
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    fig.suptitle(title)
    return save_figure(fig, out, name)


def _rate(row):
    """A row's reached count as ``65 % (26/40, 95 % CI 49-78 %)``."""
    return rate_text(row['reached'], row['trials'])


def target_verdict(counts, ratio, keeps_demo):
    """Issue 15's verdict on success counts ``[(reached, trials), ...]`` of the report sets.

    Met: every set's rate at or above the target, travel and demo kept. Missed: travel or demo
    not kept, or some set's 95 % interval wholly below the target. Else unresolved: an interval
    spans the target.
    """
    if ratio is None or ratio > TARGET['travel_vs_dls'] or not keeps_demo:
        return 'misses the target'
    if all(k >= TARGET['success'] * t for k, t in counts):
        return 'meets the target'
    if any(wilson_interval(k, t)[1] < TARGET['success'] for k, t in counts):
        return 'misses the target'
    return 'unresolved: an interval spans the target'


def verdicts(laws, settings, rows, tuning, robust, shape, second, near):
    """Each finding as ``{claim, number, verdict}``, computed from the results."""
    def row(n, variant, method):
        return next((r for r in rows if r['n'] == n and r['variant'] == variant
                     and r['method'] == method), None)

    def other(table, n, method):
        return next((r for r in table if r['n'] == n and r['method'] == method), None)

    n = max(r['n'] for r in rows)
    found = []
    dls, dls_b = row(n, 'free', 'DLS'), other(second, n, 'DLS')
    best = max(LAWS, key=lambda m: (row(n, 'free', m)['success_rate'],
                                    -(row(n, 'free', m)['median_time_s'] or np.inf)))
    budget_s = settings['budget_s']
    for name in LAWS:
        r, b = row(n, 'free', name), other(second, n, name)
        picked = next(t for t in tuning if t['law'] == name and t['picked'])
        ratio = r['travel_vs_dls']
        sets = [(r['reached'], r['trials'])] + ([(b['reached'], b['trials'])] if b else [])
        rates = (f'seed {settings["seed"]}: {_rate(r)}, DLS {_rate(dls)}' + (
            f'; seed {settings["report_seed"]}: {_rate(b)}, DLS {_rate(dls_b)}' if b else ''))
        found.append({
            'claim': f'{laws[name].describe()} reaches the goal (within {STOP["tol_mm"]:g} mm, '
                     f'{budget_s:g} s of simulated time) in >= {TARGET["success"]:.0%} of the '
                     f'free runs at n = {n}, with joint travel within '
                     f'{TARGET["travel_vs_dls"]:g} of DLS and the demo kept',
            'number': f"{rates}; travel {_fmt(ratio)} of DLS's (paired median, seed "
                      f'{settings["seed"]}); demo ends {picked["demo_off_deg"]:.3g} deg from '
                      f"p's answer",
            'verdict': target_verdict(sets, ratio, picked['keeps_demo'])})
    for name in LAWS:
        b = other(second, n, name)
        if b is None:
            continue
        creep = b['misses_reached_later'] + b['misses_still_closing_in']
        claim = (f'{name}: what its misses at {budget_s:g} s are (n = {n}, seed '
                 f'{settings["report_seed"]}, run on to {b["horizons_s"][-1]:g} s)')
        if not b['misses']:
            found.append({'claim': claim, 'number': f'none of {b["trials"]} missed at '
                          f'{budget_s:g} s', 'verdict': 'no misses'})
            continue
        found.append({
            'claim': claim,
            'number': f'{b["misses"]} of {b["trials"]} missed at {budget_s:g} s; '
                      f'{b["misses_reached_later"]} of them reach the goal by '
                      f'{b["horizons_s"][-1]:g} s ({rate_text(b["reached_by"][-1], b["trials"])}'
                      f' overall); {b["misses_still_closing_in"]} still closing in at the end, '
                      f'{b["misses_settled"]} settled; at {budget_s:g} s the misses were a median '
                      f'{_fmt(b["median_miss_distance_mm"])} mm away with the small eigenvalue '
                      f'of S at {_fmt(b["median_miss_sigma"])} (the runs already there: '
                      f'{_fmt(b["median_reached_sigma"])})',
            'verdict': 'creep, not failure' if creep == b['misses'] else 'partly stuck'})
    near_n = max((r['n'] for r in near), default=None)
    if near_n is not None:
        share = settings['near_share']
        found.append({
            'claim': f'goals near the edge of the workspace ({share[0]:g}-{share[1]:g} of the '
                     f'reach), n = {near_n}, seed {settings["near_seed"]}, within '
                     f'{STOP["tol_mm"]:g} mm in {budget_s:g} s',
            'number': '; '.join(f'{r["method"]} {_rate(r)}, within 1 mm '
                                f'{rate_text(r["within_1mm"], r["trials"])}'
                                for r in near if r['n'] == near_n),
            'verdict': 'measured'})
    for name in LAWS:
        mine = [s for s in shape if s['law'] == name]
        moving = sorted({m for s in mine for m in s['moving']})
        marginal = [(s['n'], s['marginal']) for s in mine]
        defective = sorted({d for s in mine for d in s['defective']})
        found.append({
            'claim': f'{name}: "two effector modes, n - 2 marginal" at the goal',
            'number': f'stable effector-moving modes {moving}; marginal (n: count) '
                      f'{", ".join(f"{k}: {v}" for k, v in marginal)}; defective marginal '
                      f'{defective}; slowest effector mode '
                      f'{min(s["slowest_moving_rate"] for s in mine):.3g} /s',
            'verdict': 'survives' if moving == [2] and all(
                v == [k - 2] for k, v in marginal) and defective == [0] else 'changes'})
    windup = [t for t in tuning if t['law'] == 'pi' and 'windup inf' in t['parameters']]
    if windup:
        found.append({
            'claim': 'pi without anti-windup (integral unclamped)',
            'number': ', '.join(f'{t["parameters"]}: {_rate(t)} of the training runs, '
                                f'demo ends at {t["demo_deg"]} deg' for t in windup),
            'verdict': 'fails'})
    for fault, what in (('late', f'{LATE_STEPS} steps late'),
                        ('noisy', f'{NOISE_RAD:g} rad view noise')):
        mine = [r for r in robust if r['fault'] == fault]
        found.append({
            'claim': f'one {fault} module per run ({what})',
            'number': '; '.join(f'n = {r["n"]} {r["law"]}: {_rate(r)} reached, '
                                f'{rate_text(r["within_1mm"], r["trials"])} within 1 mm'
                                for r in mine),
            'verdict': 'measured'})
    found.append({'claim': 'the law that reaches the goal most often at the largest n',
                  'number': best, 'verdict': 'measured'})
    found.append({
        'claim': f'the worst sampled multiplier on the way, n = {n}, free chains',
        'number': '; '.join(f'{name} {_fmt(row(n, "free", name)["worst_multiplier"])}'
                            for name in LAWS),
        'verdict': 'measured'})
    stale = [name for name in LAWS if laws[name] != Law(name)]
    found.append({
        'claim': 'the runtime runs the tuned laws (the defaults of core.laws.Law and of the '
                 'law parameters are the picks)',
        'number': 'every pick is the default' if not stale else
                  f'picks differ from the defaults for {", ".join(stale)}',
        'verdict': 'holds' if not stale else 'does not hold'})
    return found


def _fmt(value, digits=3):
    if value is None:
        return '-'
    if isinstance(value, list) and all(isinstance(v, int) for v in value):
        return ', '.join(map(str, value))
    if isinstance(value, float):
        return f'{value:.{digits}g}'
    return str(value)


def _table(head, rows):
    return markdown_table(head, rows, _fmt)


def _trajectory_text(t):
    outcomes = '; '.join(
        f'`{name}` ' + (f'reached it in {v["time_s"]:.3g} s' if v['converged']
                        else f'ended {v["distance_mm"]:.3g} mm away')
        for name, v in t.items() if isinstance(v, dict))
    return (f'Comparison problem {t["problem"]} at n = {t["n"]} (the first one `p` misses): '
            f'{outcomes}.')


def _sets_table(r):
    """The laws and the solvers on each report set side by side, free chains."""
    settings = r['settings']
    ns = sorted({x['n'] for x in r['second']} | {x['n'] for x in r['near']})

    def cell(table, n, method, key='reached'):
        x = next((x for x in table if x['n'] == n and x['method'] == method
                  and x.get('variant', 'free') == 'free'), None)
        return '-' if x is None else rate_text(x[key], x['trials'])

    return _table(
        ['n', 'method', f'seed {settings["seed"]}', f'seed {settings["report_seed"]}',
         f'near reach, seed {settings["near_seed"]}', 'near reach, within 1 mm'],
        [[n, method, cell(r['rows'], n, method), cell(r['second'], n, method),
          cell(r['near'], n, method), cell(r['near'], n, method, 'within_1mm')]
         for n in ns for method in (*SOLVERS, *LAWS)])


def _horizon_table(r):
    """Per law and n of the second set: the share reached by each horizon, and the misses."""
    rows = [x for x in r['second'] if 'reached_by' in x]
    if not rows:
        return ''
    limits = rows[0]['horizons_s']
    budget_s = limits[1]
    return _table(
        ['n', 'law', *[f'within {t:g} s' for t in limits], f'missed at {budget_s:g} s',
         f'of them reached by {limits[-1]:g} s', f'still closing in at {limits[-1]:g} s',
         'settled', f'misses: median distance at {budget_s:g} s (mm)',
         f'misses: median small σ of S at {budget_s:g} s',
         f'reached: median small σ of S at {budget_s:g} s'],
        [[x['n'], x['method'], *[rate_text(k, x['trials']) for k in x['reached_by']],
          x['misses'], x['misses_reached_later'], x['misses_still_closing_in'],
          x['misses_settled'], x['median_miss_distance_mm'], x['median_miss_sigma'],
          x['median_reached_sigma']] for x in rows])


def write_markdown(out, results):
    """``OUT/laws.md`` from the results (the equations are those of ``core.laws``)."""
    r = results
    show_ns = sorted({2, 3, 6, 12, 24} & {row['n'] for row in r['rows']}) or sorted(
        {row['n'] for row in r['rows']})
    table = _table(
        ['n', 'variant', 'method', 'success', 'within 1 mm', 'time to goal (s)', 'iterations',
         'joint travel (deg)', 'travel / DLS', 'overshoot (mm)', 'worst multiplier',
         'speed at stop (deg/s)'],
        [[x['n'], x['variant'], x['method'], _rate(x),
          rate_text(x['within_1mm'], x['trials']), x['median_time_s'], x['median_iterations'],
          x['median_joint_travel_deg'], x['travel_vs_dls'], x['median_overshoot_mm'],
          x['worst_multiplier'], x['max_speed_at_stop_deg_s']]
         for x in r['rows'] if x['n'] in show_ns])
    tuning = _table(['law', 'parameters', 'success', 'median time (s)', 'demo ends (deg)',
                     'demo off p (deg)', 'picked'],
                    [[t['law'], t['parameters'], _rate(t), t['median_time_s'],
                      t['demo_deg'], t['demo_off_deg'], 'yes' if t['picked'] else '']
                     for t in r['tuning']])
    robust = _table(['n', 'fault', 'law', 'success', 'within 1 mm', 'median distance (mm)'],
                    [[x['n'], x['fault'], x['law'], _rate(x),
                      rate_text(x['within_1mm'], x['trials']), x['median_distance_mm']]
                     for x in r['robustness']])
    shape = _table(['law', 'n', 'matrix size', 'stable effector modes', 'marginal',
                    'of them defective', 'unstable', 'slowest effector mode (1/s)'],
                   [[x['law'], x['n'], x['size'], x['moving'], x['marginal'], x['defective'],
                     x['unstable'], x['slowest_moving_rate']] for x in r['structure']])
    found = _table(['finding', 'our number', 'verdict'],
                   [[v['claim'], v['number'], f'**{v["verdict"]}**'] for v in r['verdicts']])
    settings = r['settings']
    text = TEMPLATE.format(
        laws='\n'.join(f'- `{name}`: ' + (law if law != name else 'no parameters')
                       for name, law in r['laws'].items()),
        found=found, tuning=tuning, table=table, robust=robust, shape=shape,
        sets=_sets_table(r), horizon_table=_horizon_table(r),
        problems=settings['problems'], near_problems=settings['near_problems'],
        budget=f'{settings["budget_s"]:g}', tol=f'{settings["tol_mm"]:g}',
        horizons=', '.join(f'{t:g}' for t in settings['horizons_s']),
        cost=f'the second set with its long runs '
             f'{settings["cpu_s"]["second_set_with_long_runs"]:.0f} s of CPU, the near-reach '
             f'set {settings["cpu_s"]["near_reach"]:.0f} s',
        long=f'{settings["horizons_s"][-1]:g}', first=f'{settings["horizons_s"][0]:g}',
        second=f'seed {settings["report_seed"]}, n = {settings["report_ns"]}, '
               f'{settings["report_trials"]} problems each',
        near=f'seed {settings["near_seed"]}, n = {settings["near_ns"]}, '
             f'{settings["near_trials"]} problems each',
        robust_set=f'seed {settings["seed"] + 1}, n = {settings["robust_ns"]}, '
                   f'{settings["trials"]} problems each',
        train=f'seed {settings["train_seed"]}, n = {settings["train_ns"]}, '
              f'{settings["train_trials"]} problems each',
        compare=f'seed {settings["seed"]}, n = {settings["ns"]}, {settings["trials"]} problems '
                'each', quick=' (quick settings: not the real numbers)' if settings['quick']
        else '', late=LATE_STEPS, noise=NOISE_RAD, demo=DEMO_DEG,
        trajectory=_trajectory_text(r['trajectory']))
    if 'alignment_age' in r:
        text += '\n' + alignment_age.markdown(r['alignment_age'])
    path = Path(out) / 'laws.md'
    path.write_text(text)
    return str(path)


TEMPLATE = r"""# Module laws: beyond proportional{quick}

Generated by `mdc-analysis laws --out docs` (`mdc_ros/analysis/laws.py`); every number below
comes from that run. The laws are `mdc_ros/core/laws.py`; a module runs one with the parameter
`law` (`mdc-launch --law pid`, `mdc-sim --law boost`).

## The laws

Module i knows its view error e_i (the angle from the effector to the goal, seen from its
joint), its views v_i (goal) and w_i (effector) as vectors from its joint, its own history, and
what its neighbours pass it. r is the gain.

| law | module i | state per module |
|---|---|---|
| `p` (the paper's, default) | θ̇_i = r e_i | none |
| `pi` | θ̇_i = r (e_i + ki z_i), ż_i = e_i, with \|ki z_i\| <= windup | 1 |
| `pid` | θ̇_i = r (e_i + ki z_i + kd (e_i - f_i) / τ), ż_i = e_i, ḟ_i = (e_i - f_i) / τ | 2 |
| `boost` (ours) | θ̇_i = r (e_i + g(d) J_iᵀ (Q - I)(v_i - w_i) / \|w_i\|²) | none |

Two degenerate views have one rule in every law and in every form of it (the core, the relays,
the per-message scalar views; planar and spatial). *No view*: the goal or the effector lies on
the module's own joint, within `DEGENERATE_DISTANCE` = 1e-9 of the reach (`core.law.no_view`,
the rule the relay and the protocol apply too): e_i = 0, the module holds its joint, its law
state stays and `boost` adds nothing. *Exactly behind*: the angle between the two views is within
`BEHIND` = 1e-12 rad of π (`core.law.is_behind`): e_i = +π on whichever side of the line
rounding put the goal (in space, π about the yaw axis: the same +π in the plane).

What each law needs to know, and from whom (`core.laws.NEEDS`; G_i and E_i are the neighbour
relay's vectors, [topology.md](topology.md); x: the law needs it):

""" + needs_markdown() + r"""

`boost` is aimed at the slow creep of long chains. Near the goal the proportional law moves the
effector as ė = r n S (g - e) with S = (1/n) Σ u_i u_iᵀ, u_i = perp(w_i) / |w_i|: S's two
eigenvalues are σ = (1 ± |Σ exp(2jα_i)| / n) / 2 (α_i: the bearing of the effector from joint i).
When every joint sees the effector in nearly one direction the small σ vanishes, and so does
the effector's speed along that direction. `boost` lifts every σ below `floor` to `floor`
(Q = U diag(max(1, floor / max(σ_k, 0.01))) Uᵀ, J_i = perp(w_i)) and leaves the rest alone.
S's two eigenvalues add up to 1, so σ_min <= 0.5: with the tuned floor 0.5 the lift
floor / σ_min − 1 is positive everywhere but where σ_min = 0.5 exactly, and within the gate
`boost` is never `p` (how large the lift is at the goals the runs reach: "boost with a stale S"
below). The gate g(d) is 1 within `near` of the reach of the goal and 0 beyond twice that, so
far from the goal a module runs the paper's law.

The one thing a module cannot see itself is S: it is a sum over every module. `boost` runs in
both topologies. In the global topology every module reads `/joint_states` and sums S itself.
In the neighbour topology `core.relay.alignment_relay` carries it: a complex number and a count
travel up the chain to module 1 and the total comes back down, two more O(1) messages per
module per state. The S of a state reaches module i (n − 1) + (i − 1) hops after the state,
its view after max(i − 1, n − i), so a module commands with an older S than its view (the
ages measured: [topology.md](topology.md), "boost in the neighbour topology"; what that age
costs: "boost with a stale S" below).

Tuned parameters:

{laws}

## Linearisation

A linear law is one filter per module from error to speed, ṡ = a s + b e, θ̇ = c·s + d e. With
M the Jacobian of the errors (the paper's A at gain 1), the chain's augmented matrix is

    [[d M,    c_1 I, ..., c_m I],
     [b_1 M,  a_11 I, ...     ],
     ...                        ]

(`core.laws.law_matrix`; tested against central differences of the law's field for every
law, `test/test_laws.py`). `boost`'s matrix is the numerical Jacobian of its field; at the goal
it is -r W⁻¹ Jᵀ Q J (W = diag |w_i|²), whose non-zero eigenvalues are -r n max(σ_k, floor)
(a σ below the cap `BOOST_CAP_SIGMA` = 0.01 is lifted by floor / 0.01 only: a larger lift made
the lift's own derivative, which grows as 1 / σ², take the sampled loop far out of the unit
circle on the way, see the constant's docstring). The monitor publishes the eigenvalues of the
running law's matrix on `/mdc/eigs`.

At exact goal configurations ("defective": marginal eigenvalues without their own eigenvector,
a Jordan block: the linear loop drifts there at constant speed instead of resting):

{shape}

## Findings

Unless a finding says otherwise, a run succeeds when the effector comes within {tol} mm of the
goal within {budget} s of simulated time, on free chains; problems: {problems}. Every rate comes
with its count and its 95 % Wilson interval. The target's verdict needs every report set's rate
at or above the target; it is missed when an interval lies wholly below it.

{found}

## Tuning

Each law's parameters come from a grid on training problems that the comparison never uses
({train}; drawn as the comparison's, {budget} s each). The rule, in order: keep the
candidates whose three-module demo ends within {demo} deg of `p`'s answer, if any does; then the
highest success; then the shortest median time to the goal; then the smallest median final
distance. `pid` starts from `pi`'s pick.

{tuning}

## Comparison

The same seeded problems for every method ({compare}; {problems}), `compare`'s budget
({budget} s of simulated time at `default_dt`, {tol} mm). Time to goal is the simulated time
of the controller; the classical solvers are not controllers and are given by their
iterations. Travel / DLS is the
median, over the runs both solved, of the law's joint travel over DLS's. Overshoot: how far the
effector went past the goal along its start-to-goal line (path sampled 400 times per run). The
worst multiplier is the largest |1 + dt λ| of a non-marginal mode of the law's augmented matrix
on 100 samples of each path. Speed at stop: the largest joint speed the law still commands when
the run reaches the goal (a law that keeps turning its joints in self-motion shows here).
The full table (every n) is `docs/figures/laws.csv`.

![success](figures/laws_success.png)

![time](figures/laws_time.png)

{table}

## Rates on every problem set

Tuning on one set and reporting on others: beside the comparison set ({compare}), a second
report set drawn the same way from a seed of its own ({second}) and a near-reach set
({near}; {near_problems}). Free chains, {budget} s, {tol} mm; the classical solvers with
`compare`'s 1000 iterations. On the second set the laws' rates are read off the long runs of
the next section at {budget} s (they equal a run of {budget} s: the law is deterministic).
What these sets cost on this run: {cost}.

{sets}

## Rates against the horizon

On the second report set, one run of {long} s per law and problem; the share within {tol} mm
by each of {horizons} s is read off each run's first time within tol. A miss at {budget} s
"still closing in" had not reached the goal by {long} s but was nearer to it than {first} s
before; "settled" stopped short with every joint still. σ is the small eigenvalue of the
chain's alignment matrix S (see the laws above): near the goal the two effector modes run at
r n σ and r n (1 - σ), so a small σ makes the pair stiff and the effector creeps along the slow
direction. A miss whose σ is small and whose distance is still falling is slow, not stuck.

![horizon](figures/laws_horizon.png)

{horizon_table}

## A long chain, law by law

{trajectory}

![trajectory](figures/laws_trajectory.png)

## Robustness

One seeded module per run answers {late} steps late (it acts on its view of {late} steps
before), or sees the goal and the effector with normal angle noise of {noise} rad (each view
turned independently every step). Free chains, the same budget, problems drawn as the
comparison's ({robust_set}).

{robust}
"""


def run(out, quick=False):
    """Tune, compare, test robustness and structure; write ``OUT/laws.md`` and its figures."""
    out = Path(out)
    figures = out / 'figures'
    grid_size = sum(len(list(product(*[v[:2] if quick else v for v in g.values()])))
                    for g in GRIDS.values())
    ns = (2, 4) if quick else NS
    progress = Progress('laws', grid_size + 2 * len(ns) + 3 * len(
        (4,) if quick else ROBUST_NS) + (len(LAWS) + 1) * len((4,) if quick else REPORT_NS))
    laws, tuning = tune(quick, progress)
    rows = compare_laws(laws, quick, progress)
    began = time.process_time()
    second, first_times = second_set(laws, quick, progress)
    cpu_s = {'second_set_with_long_runs': time.process_time() - began}
    near = near_reach(laws, quick, progress)
    cpu_s['near_reach'] = time.process_time() - began - cpu_s['second_set_with_long_runs']
    robust = robustness(laws, quick, progress)
    shape = structure(laws, quick)
    stale = alignment_age.run(out, quick)
    write_csv(figures, 'laws', rows)
    trajectory_png, trajectory = _trajectory_figure(laws, quick, figures)
    results = {
        'settings': {'quick': quick, 'seed': SEED, 'ns': list(ns),
                     'trials': 3 if quick else TRIALS, 'train_seed': TRAIN_SEED,
                     'train_ns': [4] if quick else list(TRAIN_NS),
                     'train_trials': 3 if quick else TRAIN_TRIALS, **STOP,
                     'late_steps': LATE_STEPS, 'noise_rad': NOISE_RAD, 'grids': GRIDS,
                     'problems': problem_distribution(), 'budget_s': budget(quick),
                     'report_seed': REPORT_SEED, 'report_ns': [4] if quick else list(REPORT_NS),
                     'report_trials': 3 if quick else REPORT_TRIALS,
                     'horizons_s': list(horizons(quick)),
                     'near_seed': NEAR_SEED, 'near_ns': [4] if quick else list(NEAR_NS),
                     'near_trials': 3 if quick else NEAR_TRIALS, 'near_share': NEAR_SHARE,
                     'near_problems': problem_distribution(NEAR_SHARE, locked=False),
                     'robust_ns': [4] if quick else list(ROBUST_NS), 'cpu_s': cpu_s},
        'laws': {name: law.describe() for name, law in laws.items()},
        'law_parameters': {name: law.parameters() for name, law in laws.items()},
        'tuning': tuning, 'rows': rows, 'robustness': robust, 'structure': shape,
        'second': second, 'near': near, 'first_times_s': first_times,
        'trajectory': trajectory, 'alignment_age': stale,
        'figures': {
            'success': _against_n(rows, [('free', 'success_rate', 'success', False),
                                         ('locked', 'success_rate', 'success', False)],
                                  'Goal reached within 0.001 mm in 100 s', figures,
                                  'laws_success'),
            'time': _against_n(rows, [('free', 'median_time_s', 'time to goal (s)', True),
                                      ('free', 'median_joint_travel_deg', 'joint travel (deg)',
                                       False)],
                               'Time to the goal and joint travel (median, solved runs)',
                               figures, 'laws_time'),
            'trajectory': trajectory_png,
            'horizon': _horizon_figure(second, first_times, figures),
        },
    }
    results['verdicts'] = verdicts(laws, results['settings'], rows, tuning, robust, shape,
                                   second, near)
    write_json(figures, 'laws', results)
    results['report'] = write_markdown(out, results)
    return results
