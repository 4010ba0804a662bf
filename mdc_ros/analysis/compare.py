"""``mdc-analysis compare``: MDC against CCD, Jacobian transpose, DLS and FABRIK, n = 2..24.

Every method gets the same seeded random goals and starts. MDC is the discrete law (eq. 1) at
``default_dt``; one MDC iteration is one Euler step of every module at once, while a CCD
iteration is a sweep over all joints and a FABRIK iteration two passes over the chain, so the
iteration counts are set beside wall-clock time per iteration and per solve. Baselines are
timed solve by solve; MDC runs are stepped together for speed and their time is the step count
times the measured time of one step of the plain ``simulate`` loop (one Python process for all).
MDC appears twice: at ``default_dt`` and at ``dt = 1/(gain n)``, since its step count is set by
the period. The final configurations are compared by how far
each method moved the joints from the start and by how far its answer lies from MDC's. The
locked-joint variant holds one seeded random joint at its start angle for every method.
"""

import time

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import MaxNLocator

from ..core import Chain, simulate
from ..core.batch import simulate_batch
from ..core.simulate import default_dt
from .baselines import CLAMP, DAMPING, SOLVERS, STALL
from .common import Progress, degrees, save_figure, wrapped_distance, write_csv, write_json
from .eigen_structure import GOAL_DISTANCE, LINK_MM, random_goals

STOP = {'tol_mm': 1e-3, 'mdc_horizon_s': 100.0, 'baseline_max_iterations': 1000, 'gain': 1.0}

NEAR_MM = 1.0
"""Besides success (within tol), how often a method stops within this distance, mm."""

METHODS = ('MDC', 'MDC dt=1/n', *SOLVERS)

STYLE = {'MDC': 'ko-', 'MDC dt=1/n': 'ko--', 'CCD': 's-', 'Jacobian transpose': '^-',
         'DLS': 'v-', 'FABRIK': 'd-'}


MDC_PERIODS = {'MDC': 'default', 'MDC dt=1/n': 'no-overshoot'}
"""MDC at ``default_dt`` (min(0.01, 1/(gain n)) s) and at the largest period that keeps every
goal multiplier in [0, 1], ``1/(gain n)`` s: the iteration count of eq. 1 is set by dt."""


def mdc_period(name, n):
    """The control period of an MDC variant, s."""
    return default_dt(n, STOP['gain']) if MDC_PERIODS[name] == 'default' else 1.0 / n


def mdc_seconds_per_step(chain, theta0, goal, dt, steps=100, repeats=3):
    """Wall time of one step of the real ``simulate`` loop, s (median of ``repeats`` timings)."""
    timings = []
    for _ in range(repeats):
        start = time.perf_counter()
        simulate(chain, theta0, goal, STOP['gain'], dt, tol=0.0, max_steps=steps,
                 record_eigs=False, settle_speed=0.0)
        timings.append((time.perf_counter() - start) / steps)
    return float(np.median(timings))


def solve_mdc(name, chain, starts, goals, locks):
    """All trials of an MDC variant: ``(theta, iterations, converged, seconds, distance)``.

    The runs are stepped together (``simulate_batch``, the same stop rule as ``simulate``);
    the time of a solve is its step count times the measured time of one ``simulate`` step.
    """
    dt = mdc_period(name, chain.n)
    mask = np.arange(chain.n)[None, :] == np.asarray(locks)[:, None]
    run = simulate_batch(chain, starts, goals, STOP['gain'], dt, tol=STOP['tol_mm'],
                         locked=mask, max_steps=int(round(STOP['mdc_horizon_s'] / dt)))
    theta, steps, converged, distance = run.theta, run.steps, run.converged, run.distance
    per_step = mdc_seconds_per_step(chain, starts[0], goals[0], dt)
    return theta, steps, converged, steps * per_step, distance


def solve_baseline(method, chain, starts, goals, locks):
    """All trials of a baseline, one solve at a time, each timed."""
    theta, iterations, converged, seconds, distance = [], [], [], [], []
    for start, goal, lock in zip(starts, goals, locks, strict=True):
        began = time.perf_counter()
        result = SOLVERS[method](chain, start, goal, tol=STOP['tol_mm'],
                                 max_iterations=STOP['baseline_max_iterations'],
                                 locked=() if lock < 0 else (int(lock),))
        seconds.append(time.perf_counter() - began)
        theta.append(result.theta)
        iterations.append(result.iterations)
        converged.append(result.converged)
        distance.append(result.distance)
    return (np.array(theta), np.array(iterations), np.array(converged), np.array(seconds),
            np.array(distance))


def problems(n, trials, rng, share=GOAL_DISTANCE):
    """``trials`` seeded problems with n modules: ``(chain, goals, starts, locked_joint)``, the
    goals (trials, 2) mm, starts (trials, n) rad and the joint locked in the locked variant.

    The draw is the one ``problem_distribution`` describes, goals at ``share`` of the reach.
    """
    chain = Chain([LINK_MM] * n)
    goals = random_goals(rng, chain, trials, share)
    starts = rng.uniform(-np.pi, np.pi, (trials, n))
    return chain, goals, starts, rng.integers(0, n, trials)


def problem_distribution(share=GOAL_DISTANCE, locked=True):
    """How ``problems`` draws a problem (and, if ``locked``, the locked joint), for the pages."""
    return (f'{LINK_MM:g} mm modules; goals at a uniform bearing and a uniform distance of '
            f'{share[0]:g}-{share[1]:g} of the reach from the base; starts uniform in '
            '[-180, 180) deg per joint' + ('; in the locked variant one uniformly drawn joint '
                                            'held at its start angle' if locked else ''))


def compare_n(n, trials, rng):
    """All methods on ``trials`` seeded problems with n modules; rows per method and variant."""
    chain, goals, starts, locked_joint = problems(n, trials, rng)
    rows = []
    for variant, locks in (('free', np.full(trials, -1)), ('locked', locked_joint)):
        reference = None
        for method in METHODS:
            solver = solve_mdc if method in MDC_PERIODS else solve_baseline
            theta, iterations, ok, seconds, distance = solver(method, chain, starts, goals,
                                                              locks)
            if reference is None:
                reference = (theta, ok)
            travel = degrees(wrapped_distance(theta, starts))
            both = ok & reference[1]
            from_mdc = degrees(wrapped_distance(theta, reference[0]))
            rows.append({
                'n': n,
                'variant': variant,
                'method': method,
                'trials': trials,
                'reached': int(ok.sum()),
                'within_1mm': int(np.sum(distance <= NEAR_MM)),
                'success_rate': float(ok.mean()),
                'within_1mm_rate': float(np.mean(distance <= NEAR_MM)),
                'median_iterations': float(np.median(iterations[ok])) if ok.any() else None,
                'median_us_per_iteration': float(np.median(1e6 * seconds / np.maximum(
                    iterations, 1))),
                'median_ms_per_solve': float(np.median(1e3 * seconds[ok])) if ok.any() else None,
                'median_joint_travel_deg': float(np.median(travel[ok])) if ok.any() else None,
                'median_distance_to_mdc_final_deg': float(np.median(from_mdc[both]))
                if method != 'MDC' and both.any() else None,
            })
    return rows


def _plot(rows, out):
    fig, axes = plt.subplots(2, 4, figsize=(20.0, 9.0), layout='constrained')
    panels = [
        ('free', 'success_rate', 'success rate', 'Goal reached (free chain)', False),
        ('free', 'median_iterations', 'iterations (median, solved)', 'Iterations', True),
        ('free', 'median_us_per_iteration', 'time per iteration (us)',
         'Time per iteration (median)', True),
        ('free', 'median_ms_per_solve', 'time per solve (ms)', 'Time per solve (median)', True),
        ('free', 'median_joint_travel_deg', 'joint travel from start (deg)',
         'How far each method moves the joints', False),
        ('locked', 'success_rate', 'success rate', 'Goal reached, one joint locked', False),
        ('free', 'within_1mm_rate', f'stopped within {NEAR_MM:g} mm', 'Near the goal at the stop '
         '(free chain)', False),
    ]
    axes[1, 3].set_visible(False)
    for ax, (variant, key, label, title, log) in zip(axes.ravel(), panels, strict=False):
        for method in METHODS:
            chosen = [r for r in rows if r['method'] == method and r['variant'] == variant
                      and r[key] is not None]
            ax.plot([r['n'] for r in chosen], [r[key] for r in chosen], STYLE[method], ms=4,
                    label=method)
        ax.set(xlabel='modules n', ylabel=label, title=title)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        if log:
            ax.set_yscale('log')
    axes[0, 0].legend()
    fig.suptitle('MDC against classical inverse kinematics on the same seeded goals and starts '
                 f'(tol {STOP["tol_mm"]:g} mm)')
    return save_figure(fig, out, 'compare')


def run(out, quick=False):
    """Run every method on every n; see the module docstring."""
    ns = (2, 4) if quick else (2, 3, 4, 5, 6, 8, 10, 12, 16, 20, 24)
    trials = 3 if quick else 10
    rng = np.random.default_rng(7)
    progress = Progress('compare', len(ns))
    rows = []
    for n in ns:
        rows.extend(compare_n(n, trials, rng))
        progress.step(note=f'n = {n}')
    write_csv(out, 'compare', rows)
    results = {
        'settings': {'quick': quick, 'ns': ns, 'trials_per_n': trials, 'seed': 7, **STOP,
                     'dls_damping_mm': DAMPING, 'error_clamp_share_of_reach': CLAMP,
                     'stall_share_of_reach': STALL, 'link_mm': LINK_MM,
                     'mdc_dt': 'default_dt(n) = min(0.01, 1/(gain n)) s',
                     'problems': problem_distribution()},
        'rows': rows,
        'figures': {'compare': _plot(rows, out)},
    }
    write_json(out, 'compare', results)
    return results
