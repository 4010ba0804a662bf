"""``mdc-analysis delay``: what the neighbour topology's delays cost the sampled loop.

For hop latencies h in {0 (global), 0.1, 0.3, 1, 3} ms at dt = 0.01 s and a state-to-command
latency c = 0.5 ms, the delays of ``core.delay.hop_delays`` and the largest stable ``gain * dt``
for n = 2..48: the aligned (collinear) limit, the bound ``core.delay.safe`` uses (the aligned
limit capped at the no-delay 2 / n), and the minimum over exact goal configurations of seeded
random goals, which must not fall below the bound. A map over n and a finer grid of h says
where the default settings (gain 1, dt 0.01 s) stop being safe. Finally the nonlinear law with
delayed views (``simulate_delayed``) against the linear prediction, from a small perturbation
of a goal configuration at 0.8 and 1.25 times that configuration's own limit.
"""

import json
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from ..core import (
    Chain,
    aligned_gain_dt,
    delayed_radius,
    goal_configurations,
    goal_gain_dt,
    hop_delays,
    largest_stable_gain_dt,
    safe_gain_dt,
    simulate_delayed,
    system_matrix,
)
from ..core.delay import entry_delayed_radius, entry_delays, entry_stable_gain_dt
from .common import Progress, save_figure, write_json
from .eigen_structure import random_goals

LINK_MM = 100.0

DT = 0.01
"""Control period, s (state_rate 100 Hz)."""

COMMAND_LATENCY = 0.0005
"""State in to command out of one module, s."""

HOP_LATENCIES = (0.0, 1e-4, 3e-4, 1e-3, 3e-3)
"""Relay hop latencies, s; 0 is the global topology."""

DEFAULT_GAIN = 1.0
"""The runtime's default gain, 1/s."""

CHECK_FACTORS = (0.8, 1.25)
"""The nonlinear check runs at these multiples of the start configuration's own limit."""

CHECK_PERTURBATION = 2e-3
"""Standard deviation of the start's offset from the goal configuration, rad."""

CHECK_ZOOM_S = 1.5
"""The check figure's top row shows this much of each run, s: the linear regime."""


def _limits(n, delays, goals, samples, seed, cache):
    """(aligned, safe bound, goal-sampled or None) gain*dt limits, cached by delay profile."""
    key = (n, tuple(delays.tolist()), goals is not None)
    if key not in cache:
        sampled = None
        if goals is not None:
            chain = Chain([LINK_MM] * n)
            sampled = min(goal_gain_dt(chain, goal, delays, samples, seed + k)
                          for k, goal in enumerate(goals))
        cache[key] = (aligned_gain_dt(delays), safe_gain_dt(delays), sampled)
    return cache[key]


def curves(ns, sampled_ns, goals_per_n, samples, progress):
    """Per hop latency, one row per n: delays and the largest stable gain*dt."""
    rng = np.random.default_rng(11)
    goals = {n: random_goals(rng, Chain([LINK_MM] * n), goals_per_n) for n in sampled_ns}
    cache, table = {}, {}
    for h in HOP_LATENCIES:
        rows = []
        for n in ns:
            delays = hop_delays(n, h, DT, COMMAND_LATENCY)
            aligned, bound, sampled = _limits(n, delays, goals.get(n), samples, 100 * n,
                                              cache)
            rows.append({
                'n': n,
                'min_delay': int(delays.min()),
                'max_delay': int(delays.max()),
                'no_delay_gain_dt': 2.0 / n,
                'aligned_gain_dt': aligned,
                'safe_gain_dt': bound,
                'goal_gain_dt': sampled,
                'safe_gain_at_dt': bound / DT,
                'default_safe': DEFAULT_GAIN * DT < bound,
            })
            progress.step(note=f'h = {1e3 * h:g} ms, n = {n}')
        table[f'{1e3 * h:g}'] = rows
    return table


def safe_map(ns, hop_grid):
    """``safe_gain_dt / DT`` (the largest safe gain) on the grid n x h, (len(ns), H)."""
    cache = {}
    gains = np.empty((len(ns), len(hop_grid)))
    for row, n in enumerate(ns):
        for column, h in enumerate(hop_grid):
            key = tuple(hop_delays(n, h, DT, COMMAND_LATENCY).tolist())
            if key not in cache:
                cache[key] = safe_gain_dt(key)
            gains[row, column] = cache[key] / DT
    return gains


def first_unsafe(ns, hop_grid, gains):
    """Per n, the smallest h on the grid with the default gain unsafe, and if it comes back."""
    rows = []
    for n, row in zip(ns, gains, strict=True):
        unsafe = row <= DEFAULT_GAIN
        first = int(np.argmax(unsafe)) if unsafe.any() else None
        rows.append({
            'n': n,
            'first_unsafe_hop_ms': None if first is None else 1e3 * hop_grid[first],
            'safe_again_above_it': bool(first is not None and not unsafe[first:].all()),
        })
    return rows


def check_case(n, hop_latency, goal_share, max_steps, seed):
    """Nonlinear delayed runs near one goal configuration against the linear prediction."""
    chain = Chain([LINK_MM] * n)
    delays = hop_delays(n, hop_latency, DT, COMMAND_LATENCY)
    goal = goal_share * chain.reach * np.array([np.sin(0.4), np.cos(0.4)])
    configuration = goal_configurations(chain, goal, samples=16, seed=seed)[0]
    limit = float(largest_stable_gain_dt(system_matrix(chain, configuration, goal, 1.0),
                                         delays))
    rng = np.random.default_rng(seed)
    theta0 = configuration + rng.normal(0.0, CHECK_PERTURBATION, n)
    runs = []
    for factor in CHECK_FACTORS:
        gain = factor * limit / DT
        radius = float(delayed_radius(system_matrix(chain, configuration, goal, gain), delays,
                                      DT))
        run = simulate_delayed(chain, theta0, goal, gain, DT, delays, max_steps=max_steps,
                               tol=1e-4)
        # The linear regime: until the distance leaves [tol, 1 % of the reach].
        inside = np.flatnonzero((run.distance < 0.01 * chain.reach) & (run.distance > 1e-4))
        stop = int(inside[np.argmax(np.diff(np.append(inside, -1)) != 1)]) if inside.size else 0
        window = max(5, min(40, stop // 4))
        measured = None
        if stop > 2 * window:
            first = run.distance[:window].max()
            last = run.distance[stop - window:stop].max()
            measured = float((last / first) ** (1.0 / (stop - window)))
        runs.append({
            'factor': factor,
            'gain': gain,
            'gain_dt': gain * DT,
            'predicted_radius': radius,
            'predicted_stable': radius < 1.0,
            'measured_rate_per_step': measured,
            'linear_steps': stop,
            'reason': run.reason,
            'steps': run.steps,
            'max_distance_mm': float(run.distance.max()),
            'final_distance_mm': float(run.distance[-1]),
            't': run.t,
            'distance': run.distance,
        })
    return {'n': n, 'hop_latency_ms': 1e3 * hop_latency, 'goal': goal,
            'delays': delays, 'configuration_gain_dt': limit,
            'aligned_gain_dt': aligned_gain_dt(delays), 'runs': runs}


def runtime_models(n, length, theta, goal, gain, period, ages):
    """What each model predicts for a realtime run at a goal configuration, dict.

    ``theta`` (n,) rad is the configuration on ``goal`` of a chain of ``n`` links of
    ``length``; ``period`` s the measured state period; ``ages`` (n,) s each module's view age
    (p50 of the oldest part at its commands; zeros in the global topology). For each model the
    largest stable gain (1/s) and the multiplier radius at ``gain``, the n - 2 self-motions
    left out: ``undelayed`` (no delay: eq. 1 at this period), ``rowwise`` (``delayed_radius``:
    each module's whole view ``floor(age / period)`` periods late) and ``hop``
    (``entry_delays``: each joint's angle as late as the relay made it, with no state or
    command latency beyond what the ages hold).
    """
    chain = Chain([float(length)] * n)
    a1 = system_matrix(chain, np.asarray(theta, dtype=float), goal, 1.0)
    marginal = n - 2
    ages = np.asarray(ages, dtype=float)
    rows = np.floor(ages / period + 1e-9).astype(int)
    entries = entry_delays(ages, period)
    undelayed = float(largest_stable_gain_dt(a1, np.zeros(n, dtype=int), marginal)) / period
    return {
        'period_s': period, 'ages_s': ages.tolist(), 'row_delays': rows.tolist(),
        'entry_delays': entries.tolist(),
        'undelayed_gain': undelayed,
        'undelayed_rho': float(delayed_radius(gain * a1, np.zeros(n, dtype=int), period,
                                              marginal)),
        'rowwise_gain': float(largest_stable_gain_dt(a1, rows, marginal)) / period,
        'rowwise_rho': float(delayed_radius(gain * a1, rows, period, marginal)),
        'hop_gain': entry_stable_gain_dt(a1, entries, marginal) / period,
        'hop_rho': entry_delayed_radius(gain * a1, entries, period, marginal),
    }


def _plot_region(table, ns, hop_grid, gains, out):
    fig, axes = plt.subplots(1, 2, figsize=(13.0, 4.8), layout='constrained')
    ax = axes[0]
    ax.plot(ns, 2.0 / np.array(ns), color='0.6', lw=5, alpha=0.5, label='no delay: 2 / n')
    for name, rows in table.items():
        line, = ax.plot([r['n'] for r in rows], [r['safe_gain_dt'] for r in rows], '-',
                        label=f'h = {name} ms' + (' (global)' if name == '0' else ''))
        sampled = [r for r in rows if r['goal_gain_dt'] is not None]
        ax.plot([r['n'] for r in sampled], [r['goal_gain_dt'] for r in sampled], 'o', ms=4,
                mfc='none', color=line.get_color())
    ax.axhline(DEFAULT_GAIN * DT, color='k', ls='--', lw=1,
               label=f'default: gain {DEFAULT_GAIN:g} x dt {DT:g} s')
    ax.plot([], [], 'o', mfc='none', color='k', label='worst sampled goal configuration')
    ax.set(xlabel='modules n', ylabel='largest stable gain * dt', yscale='log',
           title=f'Safe bound (lines), dt = {DT:g} s, c = {1e3 * COMMAND_LATENCY:g} ms')
    ax.legend(ncol=2)
    ax = axes[1]
    mesh = ax.pcolormesh(1e3 * np.asarray(hop_grid), ns, gains, shading='nearest',
                         norm='log', cmap='viridis')
    ax.contour(1e3 * np.asarray(hop_grid), ns, gains, levels=[DEFAULT_GAIN], colors='w')
    fig.colorbar(mesh, ax=ax, label=f'largest safe gain at dt = {DT:g} s, 1/s')
    ax.set(xlabel='hop latency h, ms', ylabel='modules n',
           title=f'White: gain {DEFAULT_GAIN:g} at the limit (unsafe above-right)')
    ax.grid(False)
    return save_figure(fig, out, 'delay_safe_region')


def _plot_check(cases, out):
    """Top row: the linear regime (first ``CHECK_ZOOM_S``); bottom row: the whole runs."""
    fig, axes = plt.subplots(2, len(cases), figsize=(4.6 * len(cases), 7.6),
                             layout='constrained', squeeze=False)
    for column, case in enumerate(cases):
        for row, ax in enumerate(axes[:, column]):
            for run in case['runs']:
                color = 'tab:blue' if run['predicted_stable'] else 'tab:red'
                verdict = 'stable' if run['predicted_stable'] else 'unstable'
                ax.semilogy(run['t'], run['distance'], color=color, lw=1,
                            label=f'gain*dt = {run["gain_dt"]:.3g}: predicted {verdict} '
                                  f'(rho = {run["predicted_radius"]:.3f})')
                envelope = run['distance'][0] * run['predicted_radius'] ** np.arange(
                    run['t'].size)
                shown = envelope < 2.0 * run['distance'].max()
                ax.semilogy(run['t'][shown], envelope[shown], 'k--', lw=0.8)
            if row == 0:
                ax.set_xlim(0.0, CHECK_ZOOM_S)
                ax.set_title(f'n = {case["n"]}, h = {case["hop_latency_ms"]:g} ms, '
                             f'max delay {int(np.max(case["delays"]))}: first '
                             f'{CHECK_ZOOM_S:g} s')
            else:
                ax.set_title('whole run')
            ax.set(xlabel='t, s', ylabel='effector to goal, mm')
    axes[0][0].plot([], [], 'k--', lw=0.8, label='linear: d0 * rho^k')
    for ax in axes[0]:
        ax.legend(loc='lower right')
    return save_figure(fig, out, 'delay_check')


def plot_topology(out, n=5, dead=3):
    """Who talks to whom: the neighbour topology with every module alive, and with module
    ``dead`` dead (its neighbours route around it through its held joint's state)."""
    fig, axes = plt.subplots(2, 1, figsize=(10.0, 6.4))
    for ax, killed in zip(axes, (None, dead), strict=True):
        ax.set_xlim(-0.8, n + 0.9)
        ax.set_ylim(-1.6, 1.5)
        ax.axis('off')
        title = ('every module alive' if killed is None else
                 f'module {killed} dead: modules {killed - 1} and {killed + 1} route around it')
        ax.set_title(title, fontsize=10)
        ax.add_patch(plt.Rectangle((-0.6, -1.5), n + 1.2, 0.45, color='0.9'))
        ax.text(n / 2 + 0.5, -1.28, 'physics (the hardware): /joint_states, each module takes '
                'its own joint (braked ones too)', ha='center', va='center', fontsize=8)
        ax.text(-0.45, 0.0, 'goal\n/mdc/goal', ha='center', va='center', fontsize=8)
        for i in range(1, n + 1):
            alive = i != killed
            ax.add_patch(plt.Rectangle((i - 0.35, -0.3), 0.7, 0.6,
                                       color='tab:blue' if alive else '0.75', alpha=0.85))
            ax.text(i, 0.0, f'module {i}' + ('' if alive else '\n(dead)'), ha='center',
                    va='center', color='white' if alive else 'black', fontsize=8)
            ax.annotate('', xy=(i, -0.3), xytext=(i, -1.05),
                        arrowprops=dict(arrowstyle='->', color='0.4'))
        for i in range(1, n):
            for j, step, y, colour, name in ((i, 1, 0.55, 'tab:green', 'G'),
                                             (i + 1, -1, 0.9, 'tab:red', 'E')):
                source, target = j, j + step
                if killed in (source, target):
                    continue
                ax.annotate('', xy=(target - 0.3 * step, y), xytext=(source + 0.3 * step, y),
                            arrowprops=dict(arrowstyle='->', color=colour))
                label = f'{name}$_{{{i + 1}}}$'
                ax.text((source + target) / 2, y + 0.12, label, ha='center', fontsize=8,
                        color=colour)
        if killed is not None:
            for source, target, y, colour, name in (
                    (killed - 1, killed + 1, 1.25, 'tab:green', f'G$_{{{killed}}}$ + joint '
                     f'{killed} held: G$_{{{killed + 1}}}$'),
                    (killed + 1, killed - 1, -0.5, 'tab:red', f'E$_{{{killed + 1}}}$ + joint '
                     f'{killed} held: E$_{{{killed}}}$')):
                ax.annotate('', xy=(target, y - 0.1 if y > 0 else y + 0.1),
                            xytext=(source, y - 0.1 if y > 0 else y + 0.1),
                            arrowprops=dict(arrowstyle='->', color=colour, linestyle='--',
                                            connectionstyle='arc3,rad=0.0'))
                ax.text(killed, y if y > 0 else y - 0.02, name, ha='center', fontsize=8,
                        color=colour, va='bottom' if y > 0 else 'top')
            for reader in (killed - 1, killed + 1):  # both read the held joint's own state
                ax.annotate('', xy=(reader + 0.25 * (killed - reader), -0.3),
                            xytext=(killed, -1.05),
                            arrowprops=dict(arrowstyle='->', color='tab:orange', linestyle='--'))
            ax.text(killed, -0.95, f'joint_{killed} (held)', ha='center', fontsize=7,
                    color='tab:orange')
    axes[0].text(n + 0.5, 0.55, 'goal relay\n(downstream)', color='tab:green', fontsize=8,
                 va='center')
    axes[0].text(n + 0.5, 0.9, 'effector relay\n(upstream)', color='tab:red', fontsize=8,
                 va='center')
    return save_figure(fig, out, 'topology')


def run(out, quick=False):
    """Delays, limits, the safe map and the nonlinear check; see the module docstring."""
    if quick:
        ns, sampled_ns, goals_per_n, samples = (2, 4, 8, 16, 32), (4, 16), 2, 4
        hop_grid = np.linspace(0.0, 3e-3, 7)
        cases, max_steps = ((6, 3e-3, 0.6),), 400
    else:
        ns = tuple(range(2, 49))
        sampled_ns, goals_per_n, samples = ns, 6, 16
        hop_grid = np.linspace(0.0, 3e-3, 61)
        cases, max_steps = ((6, 3e-3, 0.6), (16, 1e-3, 0.5), (32, 1e-3, 0.2)), 3000
    progress = Progress('delay: limits', len(ns) * len(HOP_LATENCIES))
    table = curves(ns, sampled_ns, goals_per_n, samples, progress)
    gains = safe_map(ns, hop_grid)
    unsafe_rows = first_unsafe(ns, hop_grid, gains)
    progress = Progress('delay: nonlinear check', len(cases))
    checks = []
    for n, h, share in cases:
        checks.append(check_case(n, h, share, max_steps, seed=n))
        progress.step(note=f'n = {n}')
    sampled = [r for rows in table.values() for r in rows
               if r['goal_gain_dt'] is not None and np.isfinite(r['goal_gain_dt'])]
    figures = {'delay_safe_region': _plot_region(table, ns, hop_grid, gains, out),
               'delay_check': _plot_check(checks, out),
               'topology': plot_topology(out)}
    results = {
        'settings': {'quick': quick, 'link_mm': LINK_MM, 'dt_s': DT,
                     'command_latency_s': COMMAND_LATENCY, 'hop_latencies_s': HOP_LATENCIES,
                     'ns': ns, 'sampled_ns': sampled_ns, 'goals_per_n': goals_per_n,
                     'samples_per_goal': samples, 'default_gain': DEFAULT_GAIN,
                     'hop_grid_s': hop_grid, 'check_factors': CHECK_FACTORS,
                     'check_perturbation_rad': CHECK_PERTURBATION, 'seed': 11},
        'limits': table,
        'default_unsafe_from_n': {
            name: next((r['n'] for r in rows if not r['default_safe']), None)
            for name, rows in table.items()},
        'default_first_unsafe_hop': unsafe_rows,
        'safe_gain_map': {'ns': ns, 'hop_ms': 1e3 * hop_grid, 'gain': gains},
        'goal_over_safe_min': min(r['goal_gain_dt'] / r['safe_gain_dt'] for r in sampled),
        'goal_over_aligned_min': min(r['goal_gain_dt'] / r['aligned_gain_dt'] for r in sampled),
        'check': [{**case, 'runs': [{k: v for k, v in r.items() if k not in ('t', 'distance')}
                                    for r in case['runs']]} for case in checks],
        'figures': figures,
    }
    runtime = Path(out) / 'delay_runtime.json'
    if runtime.exists():
        results['runtime_models'] = runtime_check(json.loads(runtime.read_text()))
    write_json(out, 'delay', results)
    return results


def runtime_check(saved):
    """``runtime_models`` again for every run ``tools/delay_check.py`` saved (its
    delay_runtime.json), from the configuration, period and ages it recorded (the ages the
    modules reported while the goal step's response ran), next to what the run did."""
    rows = []
    for key, case in saved['cases'].items():
        for r in case['runs']:
            ages = 1e-3 * np.array(r['ages_ms'])
            models = runtime_models(case['n'], case['length_mm'], r['theta_settled'],
                                    case['goal_mm'], r['gain'], 1e-3 * r['state_period_ms'],
                                    ages)
            rows.append({'case': key, 'topology': r['topology'], 'gain': r['gain'],
                         'converged': r['converged'],
                         'max_distance_after_step_mm': r['max_distance_after_step_mm'],
                         **{k: v for k, v in models.items() if k != 'entry_delays'}})
    return rows
