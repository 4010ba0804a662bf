"""``mdc-analysis eigen-structure``: the modes of A at the goal and on the way, n = 2..24.

At the goal (sec. 4.3): on exact goal configurations of seeded random goals, how many modes
are stable, marginal and unstable and which move the effector, how far the marginal
eigenvalues are from 0, whether the two stable ones are the eigenvalues of the effector's
2 x 2 matrix ``-sum_i u_i u_i^T`` (``u_i`` the unit vector from joint i to the effector: the
non-zero spectrum of ``A = -diag(1 / |w_i|^2) W W^T`` at the goal), and the range of the
non-zero eigenvalues. On the way (abstract, sec. 4.1): runs from seeded random starts to
seeded random goals, with A's eigenvalues sampled along every run: how often A has complex or
positive eigenvalues while the goal is still reached, and whether the oscillating modes form a
harmonic series (the plucked-string remark).
"""

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import MaxNLocator

from ..core import Chain, eigenvalues, goal_configurations, mdc_error, modes
from ..core.batch import simulate_batch
from ..core.simulate import default_dt
from .common import Progress, save_figure, write_csv, write_json

LINK_MM = 100.0

GOAL_TOL = 1e-6
"""Classification tolerance at exact goal configurations, 1/s (gain 1)."""

APPROACH_TOL = 1e-6
"""An approach sample is oscillatory / unstable when |Im| / Re of an eigenvalue exceeds this."""

STOP = {'tol_mm': 1e-3, 'horizon_s': 100.0, 'gain': 1.0, 'record_every_steps': 20}
"""Stop rule of the approach runs: the horizon is in seconds, steps = horizon_s / dt."""

GOAL_DISTANCE = (0.2, 0.8)
"""Random goals lie at this fraction of the reach, at a uniform bearing."""

CLEARLY_UNSTABLE = 0.05
"""Re lambda above this (1/s, 5 % of the gain) is unstable beyond any drift of a marginal mode
near the goal (which is of the order of distance / reach)."""

HARMONIC_TOL = 0.05
"""Imaginary parts are harmonic when each ratio to the smallest is this close to an integer."""


def random_goals(rng, chain, count, share=GOAL_DISTANCE):
    """``count`` goals (count, 2) at a uniform bearing and a uniform distance in ``share`` of
    the reach."""
    distance = rng.uniform(*share, count) * chain.reach
    bearing = rng.uniform(-np.pi, np.pi, count)
    return distance[:, None] * np.stack([np.sin(bearing), np.cos(bearing)], axis=-1)


def at_goal(n, goals, samples, seed):
    """Mode counts on exact goal configurations of every goal, one row for this n."""
    chain = Chain([LINK_MM] * n)
    counts = {'stable': [], 'marginal': [], 'unstable': [], 'moves': [], 'stable_moving': [],
              'oscillatory': [], 'marginal_moving': []}
    traces, extremes, marginal_motion, marginal_size, effector_error = [], [], [], [], []
    for k, goal in enumerate(goals):
        for theta in goal_configurations(chain, goal, samples=samples, seed=seed + k):
            found = modes(chain, theta, goal, tol=GOAL_TOL, motion_tol=1e-6)
            marginal = found.stability == 'marginal'
            marginal_size.append(float(np.abs(found.eigenvalues[marginal]).max(initial=0.0)))
            effector_error.append(effector_matrix_error(chain, theta, found))
            for name in ('stable', 'marginal', 'unstable'):
                counts[name].append(found.count(name))
            counts['moves'].append(int(found.moves_effector.sum()))
            counts['stable_moving'].append(int(np.sum(found.moves_effector
                                                      & (found.stability == 'stable'))))
            counts['marginal_moving'].append(int(np.sum(found.moves_effector & marginal)))
            counts['oscillatory'].append(int(found.oscillatory.sum()))
            traces.append(float(np.sum(found.eigenvalues.real)))
            extremes.append(float(found.eigenvalues.real.min()))
            if marginal.any():
                marginal_motion.append(float(found.effector_motion[marginal].max()))
    structure = np.array([counts['stable_moving'], counts['marginal']]).T
    return {
        'n': n,
        'configurations': len(traces),
        'stable_min_max': (min(counts['stable']), max(counts['stable'])),
        'marginal_min_max': (min(counts['marginal']), max(counts['marginal'])),
        'unstable_max': max(counts['unstable']),
        'oscillatory_max': max(counts['oscillatory']),
        'moving_min_max': (min(counts['moves']), max(counts['moves'])),
        'marginal_moving_max': max(counts['marginal_moving']),
        'share_exactly_2_stable_moving_and_n_minus_2_marginal': float(
            np.mean(np.all(structure == [2, n - 2], axis=1))),
        'marginal_eigenvalue_max': max(marginal_size),
        'effector_matrix_error_max': max(effector_error),
        # a check of the matrix, true anywhere: A's diagonal is -1, so its trace is -n
        'trace_error_max': float(np.max(np.abs(np.array(traces) + n))),
        'most_negative_eigenvalue': float(min(extremes)),
        'max_effector_motion_of_marginal_modes': max(marginal_motion, default=0.0),
    }


def effector_matrix_error(chain, theta, found):
    """Largest gap, 1/s, between the stable eigenvalues of ``found`` (modes at gain 1) and the
    eigenvalues of ``-sum_i u_i u_i^T``, ``u_i`` the unit vector from joint i to the effector;
    inf unless exactly two modes are stable."""
    points = chain.points(theta)
    arms = points[-1] - points[:-1]  # joint i to the effector, (n, 2)
    units = arms / np.linalg.norm(arms, axis=-1, keepdims=True)
    expected = np.linalg.eigvalsh(-units.T @ units)  # ascending
    stable = found.eigenvalues[found.stability == 'stable']
    if stable.size != 2:
        return float('inf')
    return float(np.max(np.abs(np.sort(stable.real) - expected)) + np.max(np.abs(stable.imag)))


def harmonic_share(values):
    """Among samples with >= 3 oscillating pairs, the share whose frequencies are harmonic."""
    harmonic, eligible = 0, 0
    for row in values:
        frequencies = np.sort(row.imag[row.imag > APPROACH_TOL])
        if frequencies.size < 3:
            continue
        eligible += 1
        ratios = frequencies / frequencies[0]
        harmonic += bool(np.all(np.abs(ratios - np.round(ratios)) < HARMONIC_TOL))
    return harmonic, eligible


def approach(n, rng, runs, progress):
    """Runs from random starts to random goals with A sampled along them, one row for this n."""
    chain = Chain([LINK_MM] * n)
    goals = random_goals(rng, chain, runs)
    starts = rng.uniform(-np.pi, np.pi, (runs, n))
    dt = default_dt(n, STOP['gain'])
    max_steps = int(round(STOP['horizon_s'] / dt))
    batch = simulate_batch(chain, starts, goals, STOP['gain'], dt, tol=STOP['tol_mm'],
                           max_steps=max_steps, record_every=STOP['record_every_steps'])
    sample_steps = batch.path_steps[:, None]
    moving = sample_steps < batch.steps[None, :]  # (S, B): the run was still on its way
    values = eigenvalues(chain, batch.path, goals[None, :, :], STOP['gain'])
    valid = moving & np.all(np.isfinite(values), axis=-1)
    complex_sample = np.any(np.abs(values.imag) > APPROACH_TOL, axis=-1) & valid
    positive_sample = np.any(values.real > APPROACH_TOL, axis=-1) & valid
    clearly_positive = np.any(values.real > CLEARLY_UNSTABLE, axis=-1) & valid
    ever_complex = complex_sample.any(axis=0)
    ever_positive = positive_sample.any(axis=0)
    harmonic, eligible = harmonic_share(values[valid])
    pairs = np.sum(values.imag > APPROACH_TOL, axis=-1)
    progress.step(note=f'n = {n}')
    return {
        'n': n,
        'runs': runs,
        'dt_s': dt,
        'max_steps': max_steps,
        'converged': int(batch.converged.sum()),
        'share_converged': float(batch.converged.mean()),
        'share_within_1mm_at_stop': float(np.mean(batch.distance <= 1.0)),
        'runs_settled_off_goal': int(np.sum(batch.reason == 'settled')),
        'runs_at_horizon': int(np.sum(batch.reason == 'horizon')),
        'max_module_error_at_horizon_deg': float(np.degrees(np.max(np.abs(mdc_error(
            chain, batch.theta[batch.reason == 'horizon'], goals[batch.reason == 'horizon'])),
            initial=0.0))),
        'samples': int(valid.sum()),
        'share_samples_complex': float(complex_sample.sum() / max(valid.sum(), 1)),
        'share_samples_positive_real': float(positive_sample.sum() / max(valid.sum(), 1)),
        'share_samples_clearly_unstable': float(clearly_positive.sum() / max(valid.sum(), 1)),
        'runs_ever_clearly_unstable_and_converged': int(
            np.sum(clearly_positive.any(axis=0) & batch.converged)),
        'runs_ever_complex': int(ever_complex.sum()),
        'runs_ever_positive_real': int(ever_positive.sum()),
        'runs_ever_complex_or_positive_and_converged': int(
            np.sum((ever_complex | ever_positive) & batch.converged)),
        'runs_ever_positive_and_converged': int(np.sum(ever_positive & batch.converged)),
        'median_steps_converged': float(np.median(batch.steps[batch.converged]))
        if batch.converged.any() else None,
        'max_oscillating_pairs_in_a_sample': int(pairs[valid].max()) if valid.any() else 0,
        'samples_with_3_or_more_pairs': eligible,
        'harmonic_samples': harmonic,
    }


def _plot(goal_rows, approach_rows, out):
    fig, axes = plt.subplots(1, 2, figsize=(13.0, 4.8), layout='constrained')
    ns = [row['n'] for row in goal_rows]
    ax = axes[0]
    ax.plot(ns, [row['stable_min_max'][1] for row in goal_rows], 'o-', ms=10, mfc='none',
            label='stable (max)')
    ax.plot(ns, [row['moving_min_max'][1] for row in goal_rows], 's--', ms=4,
            label='move the effector (max)')
    ax.plot(ns, [row['marginal_min_max'][0] for row in goal_rows], '^-',
            label='marginal (min)')
    ax.plot(ns, [row['unstable_max'] for row in goal_rows], 'x:', label='unstable (max)')
    ax.plot(ns, np.array(ns) - 2, color='0.6', lw=4, alpha=0.4, zorder=0, label='n - 2')
    ax.set(xlabel='modules n', ylabel='modes of A per goal configuration',
           title='At the goal: modes of A over all sampled goal configurations')
    ax.legend()
    ax = axes[1]
    ns = [row['n'] for row in approach_rows]
    ax.plot(ns, [row['share_samples_complex'] for row in approach_rows], 'o-',
            label='samples with complex eigenvalues')
    ax.plot(ns, [row['share_samples_positive_real'] for row in approach_rows], 's-',
            label=f'samples with Re lambda > {APPROACH_TOL:g} /s')
    ax.plot(ns, [row['share_samples_clearly_unstable'] for row in approach_rows], 'd-',
            label=f'samples with Re lambda > {CLEARLY_UNSTABLE:g} /s')
    ax.plot(ns, [row['share_converged'] for row in approach_rows], 'k^-',
            label='runs that reach the goal')
    ax.set(xlabel='modules n', ylabel='share', ylim=(-0.02, 1.05),
           title='On the way: A along runs from random starts to random goals')
    ax.legend()
    for ax in axes:
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    return save_figure(fig, out, 'eigen_structure')


def run(out, quick=False):
    """Count the modes at the goal and along approaches for every n; see the module docstring."""
    ns = (2, 3, 4, 5, 6) if quick else (*range(2, 13), *range(14, 25, 2))
    approach_ns = (2, 3, 6) if quick else ns
    goals_per_n, samples_per_goal, runs_per_n = (3, 4, 4) if quick else (10, 10, 24)
    rng = np.random.default_rng(5)
    progress = Progress('eigen-structure: at the goal', len(ns))
    goal_rows = []
    for n in ns:
        goals = random_goals(rng, Chain([LINK_MM] * n), goals_per_n)
        goal_rows.append(at_goal(n, goals, samples_per_goal, seed=100 * n))
        progress.step(note=f'n = {n}')
    progress = Progress('eigen-structure: approaches', len(approach_ns))
    approach_rows = [approach(n, rng, runs_per_n, progress) for n in approach_ns]
    write_csv(out, 'eigen_structure_goal', goal_rows)
    write_csv(out, 'eigen_structure_approach', approach_rows)
    results = {
        'settings': {'quick': quick, 'link_mm': LINK_MM, 'ns': ns, 'approach_ns': approach_ns,
                     'goals_per_n': goals_per_n,
                     'samples_per_goal': samples_per_goal, 'runs_per_n': runs_per_n,
                     'goal_tol': GOAL_TOL, 'approach_tol': APPROACH_TOL, **STOP,
                     'goal_distance_share_of_reach': GOAL_DISTANCE, 'seed': 5,
                     'harmonic_tol': HARMONIC_TOL, 'clearly_unstable': CLEARLY_UNSTABLE},
        'at_goal': goal_rows,
        'approach': approach_rows,
        'figures': {'eigen_structure': _plot(goal_rows, approach_rows, out)},
    }
    write_json(out, 'eigen_structure', results)
    return results
