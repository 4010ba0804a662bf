"""``mdc-analysis profile``: motion profiles of Figs. 12 and 15.

Two modules from (-1, 0) deg and three modules from (-1, 0, 0) deg, 100 mm links, goal
(0, 100) mm: joint angles, the real and imaginary parts of A's eigenvalues, and the effector
path over time, with the modes of A where the run stops.
"""

import matplotlib.pyplot as plt
import numpy as np

from ..core import Chain, modes, simulate
from .common import GOAL, Progress, degrees, draw_arm, save_figure, write_json

CASES = {'two_module': (-1.0, 0.0), 'three_module': (-1.0, 0.0, 0.0)}
"""Initial angles of Figs. 12 and 15, deg."""

STOP = {'tol_mm': 1e-3, 'max_steps': 20000, 'gain': 1.0}

FINAL_MODE_TOL = 1e-3
"""Stopped within tol_mm = 1e-3 of the goal, marginal eigenvalues are off zero by ~1e-5: the
final modes are classified with this tolerance (1/s) instead of the core's exact 1e-6."""


def _plot(chain, run, out, name):
    fig, axes = plt.subplots(2, 2, figsize=(11.0, 8.2), layout='constrained')
    labels = [f'theta_{k + 1}' for k in range(chain.n)]
    axes[0, 0].plot(run.t, degrees(run.theta), label=labels)
    axes[0, 0].set(xlabel='time (s)', ylabel='joint angle (deg)', title='Joint angles')
    axes[0, 0].legend()
    values = run.eigenvalues
    for k in range(values.shape[1]):
        axes[0, 1].plot(run.t, values[:, k].real, label=f'lambda_{k + 1}')
        axes[1, 0].plot(run.t, values[:, k].imag, label=f'lambda_{k + 1}')
    axes[0, 1].axhline(0.0, color='k', lw=0.8)
    axes[0, 1].set(xlabel='time (s)', ylabel='Re lambda (1/s)',
                   title='Real parts of the eigenvalues of A (sorted, least stable first)')
    axes[1, 0].set(xlabel='time (s)', ylabel='Im lambda (1/s)', title='Imaginary parts')
    axes[0, 1].legend()
    axes[1, 0].legend()
    ax = axes[1, 1]
    draw_arm(ax, chain, run.theta[0], color='0.6')
    draw_arm(ax, chain, run.final, run.goal, color='k')
    ax.plot(*run.effector.T, color='tab:red', lw=1.5, label='effector path')
    ax.set(xlabel='x (mm)', ylabel='y (mm)', title='Effector path (start grey, end black)')
    ax.legend(loc='lower left')
    start = ', '.join(f'{a:g}' for a in degrees(run.theta[0]))
    fig.suptitle(f'{chain.n} modules from ({start}) deg to ({GOAL[0]:g}, {GOAL[1]:g}) mm: '
                 f'{run.reason} in {run.steps} steps, dt = {run.dt:g} s')
    return save_figure(fig, out, name)


def profile(chain, start_deg):
    """Run one profile and summarise it; returns ``(summary, trajectory)``."""
    run = simulate(chain, np.radians(start_deg), GOAL, STOP['gain'], tol=STOP['tol_mm'],
                   max_steps=STOP['max_steps'])
    final = modes(chain, run.final, GOAL, STOP['gain'], dt=run.dt, tol=FINAL_MODE_TOL,
                  motion_tol=1e-3)
    values = run.eigenvalues
    summary = {
        'start_deg': start_deg,
        'reason': run.reason,
        'steps': run.steps,
        'time_s': float(run.t[-1]),
        'dt_s': run.dt,
        'final_theta_deg': degrees(run.final),
        'final_distance_mm': float(run.distance[-1]),
        'max_real_part': float(np.nanmax(values.real)),
        'share_steps_positive_real': float(np.mean(np.any(values.real > 1e-6, axis=1))),
        'share_steps_complex': float(np.mean(np.any(np.abs(values.imag) > 1e-6, axis=1))),
        'max_abs_imag': float(np.nanmax(np.abs(values.imag))),
        'final_eigenvalues': final.eigenvalues,
        'final_classes': final.classes,
        'final_moves_effector': final.moves_effector,
        'final_effector_motion': final.effector_motion,
        'final_stable_effector_modes': int(np.sum(final.moves_effector
                                                  & (final.stability == 'stable'))),
        'final_marginal_modes': final.count('marginal'),
    }
    return summary, run


def run(out, quick=False):
    """Compute and draw both profiles (``quick`` changes nothing: they take < 1 s)."""
    progress = Progress('profile', len(CASES))
    results = {'settings': {'quick': quick, 'goal_mm': GOAL, **STOP,
                            'final_mode_tol': FINAL_MODE_TOL}, 'figures': {}}
    for name, start in CASES.items():
        chain = Chain([100.0] * len(start))
        summary, trajectory = profile(chain, start)
        results[name] = summary
        results['figures'][name] = _plot(chain, trajectory, out, f'profile_{name}')
        progress.step()
    write_json(out, 'profile', results)
    return results
