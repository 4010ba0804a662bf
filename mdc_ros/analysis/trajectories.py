"""``mdc-analysis trajectories``: two-module approaches to three goals (Figs. 6-11).

Two 100 mm modules, goals (0, 50), (0, 100), (0, 150) mm, four starts each (Figs. 6-8); the
eigenvalue classes met on the way; the flow and the stereotyped joint-space approaches to
(0, 100) (Fig. 9); which of the two goal solutions every start of a grid reaches, and the starts
that reach neither: they lie on the paper's critical lines and end at the folded arm, points 2
and 8 of Fig. 5 (Fig. 10); the same map over two periods in each angle (Fig. 11).
"""

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap

from ..core import Chain, classify, goal_configurations, mdc_error, mdc_field, simulate
from ..core.batch import simulate_batch
from ..core.simulate import default_dt
from .common import (
    GOAL,
    LINKS,
    Progress,
    degrees,
    draw_arm,
    grid_configurations,
    save_figure,
    wrapped_distance,
    write_json,
)
from .equilibria import GOAL_DISTANCES

STARTS_DEG = ((-150.0, 60.0), (-60.0, -100.0), (45.0, 150.0), (150.0, -30.0))
"""The four initial configurations of Figs. 6-8, deg (the paper's are not given)."""

STOP = {'tol_mm': 1e-3, 'max_steps': 8000, 'settle_speed_rad_s': 1e-9, 'gain': 1.0}
"""Stop rule of every run here: within tol of the goal, or the horizon (dt = default_dt)."""

BASIN_MAX_STEPS = 4000
"""Horizon of the basin maps: every converging grid start to (0, 100) needs < 2500 steps."""

CLASS_TOL = 1e-6
"""An eigenvalue is unstable / oscillatory when Re / |Im| exceeds this (1/s, gain 1)."""

FOLDED_DEG = (0.0, 180.0)
"""Points 2 and 8 of Fig. 5 (one point on the torus): the arm folded onto its base."""

CLASS_COLOURS = {'stable, real': 'tab:green', 'oscillatory': 'tab:blue', 'unstable': 'tab:red'}


def eigen_classes(values):
    """Per sample (rows of ``values``, (T, n)) 'unstable', 'oscillatory' or 'stable, real'."""
    stability, oscillatory = classify(values, tol=CLASS_TOL)
    return np.where(
        np.any(stability == 'unstable', axis=-1),
        'unstable',
        np.where(np.any(oscillatory, axis=-1), 'oscillatory', 'stable, real'),
    )


def run_summary(chain, run):
    """Numbers of one ``simulate`` run: outcome, eigenvalue classes met, final eigenvalues."""
    classes = eigen_classes(run.eigenvalues)
    final = run.eigenvalues[-1]
    stability, oscillatory = classify(final, tol=1e-3)
    return {
        'theta0_deg': degrees(run.theta[0]),
        'reason': run.reason,
        'steps': run.steps,
        'final_theta_deg': degrees(np.angle(np.exp(1j * run.final))),
        'share_unstable': float(np.mean(classes == 'unstable')),
        'share_oscillatory': float(np.mean(classes == 'oscillatory')),
        'final_eigenvalues': final,
        'final_both_real_and_stable': bool(np.all(stability == 'stable') and not any(oscillatory)),
    }


def _plot_goal_runs(chain, goal, runs, out, name):
    fig, axes = plt.subplots(2, 2, figsize=(9.0, 9.0), layout='constrained')
    for ax, run in zip(axes.ravel(), runs, strict=True):
        classes = eigen_classes(run.eigenvalues)
        draw_arm(ax, chain, run.theta[0], color='0.6')
        draw_arm(ax, chain, run.final, goal, color='k')
        for label, colour in CLASS_COLOURS.items():
            mask = classes == label
            ax.scatter(*run.effector[mask].T, s=4, color=colour, label=label)
        start = degrees(run.theta[0])
        ax.set(xlim=(-210, 210), ylim=(-210, 210), xlabel='x (mm)', ylabel='y (mm)',
               title=f'start ({start[0]:.0f}, {start[1]:.0f}) deg: {run.reason} '
                     f'in {run.steps} steps')
    axes[0, 0].legend(title='A along the path', loc='lower left', markerscale=3)
    fig.suptitle(f'Two modules to the goal ({goal[0]:g}, {goal[1]:g}) mm: effector paths '
                 f'coloured by the eigenvalues of A; start grey, end black')
    return save_figure(fig, out, name)


def basin_map(chain, goal, theta, progress_label, max_steps):
    """Which goal solution each start reaches within ``max_steps``: label 0 or 1, or -1.

    Returns ``(labels, run, solutions)`` for the (B, 2) starts ``theta``.
    """
    progress = Progress(progress_label, max_steps)
    run = simulate_batch(chain, theta, goal, STOP['gain'], tol=STOP['tol_mm'],
                         max_steps=max_steps, settle_speed=STOP['settle_speed_rad_s'],
                         progress=progress.runs_going)
    progress.step(progress.total - progress.done, 'done')
    solutions = goal_configurations(chain, goal)
    nearest = np.argmin(wrapped_distance(run.theta[:, None, :], solutions[None]), axis=1)
    return np.where(run.converged, nearest, -1), run, solutions


BASIN_COLOURS = ListedColormap(['black', '#9ecae1', '#fdae6b'])


def _plot_flow(chain, goal, runs, solutions, out):
    fig, ax = plt.subplots(figsize=(7.0, 7.0))
    axis = np.linspace(-180.0, 180.0, 61)
    first, second = np.meshgrid(axis, axis, indexing='xy')
    field = degrees(mdc_field(chain, np.radians(np.stack([first, second], -1)), goal))
    ax.streamplot(axis, axis, field[..., 0], field[..., 1], color='0.75', density=1.2,
                  linewidth=0.6, arrowsize=0.7)
    for run in runs:
        path = degrees(np.angle(np.exp(1j * run.theta)))
        jumps = np.flatnonzero(np.any(np.abs(np.diff(path, axis=0)) > 180.0, axis=1))
        for piece in np.split(path, jumps + 1):
            ax.plot(piece[:, 0], piece[:, 1], color='tab:purple', lw=1.6)
        ax.plot(*path[0], 'o', color='tab:purple', ms=5)
    ax.plot(*degrees(solutions).T, '*', ms=16, color='tab:green', mec='k', label='goal solutions')
    ax.plot([], [], color='tab:purple', label='joint paths of Figs. 6-8 starts')
    ax.set(xlim=(-180, 180), ylim=(-180, 180), xlabel='theta_1 (deg)', ylabel='theta_2 (deg)',
           xticks=np.arange(-180, 181, 60), yticks=np.arange(-180, 181, 60),
           title=f'Stereotyped approaches to ({goal[0]:g}, {goal[1]:g}) mm (Fig. 9): '
                 'flow and joint paths')
    ax.set_aspect('equal')
    ax.legend(loc='lower left')
    return save_figure(fig, out, 'trajectories_flow')


def _plot_basins(labels, axis, solutions, out, name, title, critical=None):
    fig, ax = plt.subplots(figsize=(7.4, 7.0))
    grid = labels.reshape(axis.size, axis.size).T
    extent = np.degrees([axis[0], axis[-1], axis[0], axis[-1]])
    ax.imshow(grid, origin='lower', extent=extent, cmap=BASIN_COLOURS, vmin=-1, vmax=1,
              interpolation='nearest')
    for k, solution in enumerate(degrees(solutions)):
        ax.plot(*solution, '*', ms=15, color='tab:green', mec='k',
                label=f'solution {k} ({solution[0]:.0f}, {solution[1]:.0f}) deg')
    ax.plot([], [], 's', color='#9ecae1', label='start reaches solution 0')
    ax.plot([], [], 's', color='#fdae6b', label='start reaches solution 1')
    ax.plot([], [], 's', color='black',
            label='reaches neither (critical lines, degenerate starts)')
    if critical is not None:
        for start, end in critical:
            ax.annotate('', xy=end, xytext=start,
                        arrowprops=dict(arrowstyle='->', color='tab:red', lw=1.3))
        for number, pose in ((2, FOLDED_DEG), (8, (0.0, -180.0)), (4, (-180.0, 0.0)),
                             (6, (180.0, 0.0))):
            ax.annotate(f'{number}', pose, xytext=(6, -14 if pose[1] > 0 else 4),
                        textcoords='offset points', color='tab:red', weight='bold')
        ax.plot([], [], color='tab:red', label='drawn to points 2 / 8 (arrows)')
    step = 90 if extent[1] > 180 else 60
    ax.set(xlabel='theta_1 at the start (deg)', ylabel='theta_2 at the start (deg)',
           title=title, xticks=np.arange(extent[0], extent[1] + 1, step),
           yticks=np.arange(extent[0], extent[1] + 1, step))
    ax.legend(loc='upper center', bbox_to_anchor=(0.5, -0.1), ncol=2, fontsize=8)
    return save_figure(fig, out, name)


def run(out, quick=False):
    """Simulate, map and draw the two-module approaches; see the module docstring."""
    chain = Chain(LINKS)
    progress = Progress('trajectories: goal runs', len(GOAL_DISTANCES) * len(STARTS_DEG))
    goals, figures = {}, {}
    for distance in GOAL_DISTANCES:
        goal = (0.0, distance)
        runs = []
        for start in STARTS_DEG:
            runs.append(simulate(chain, np.radians(start), goal, STOP['gain'],
                                 tol=STOP['tol_mm'], max_steps=STOP['max_steps']))
            progress.step()
        summaries = [run_summary(chain, r) for r in runs]
        goals[f'{distance:g}'] = {
            'runs': summaries,
            'share_unstable': float(np.mean([s['share_unstable'] for s in summaries])),
            'share_oscillatory': float(np.mean([s['share_oscillatory'] for s in summaries])),
            'all_converged': all(r.converged for r in runs),
            'all_final_real_stable': all(s['final_both_real_and_stable'] for s in summaries),
        }
        figures[f'goal_{distance:g}'] = _plot_goal_runs(chain, goal, runs, out,
                                                        f'trajectories_goal_{distance:g}')
        if goal == GOAL:
            figures['flow'] = _plot_flow(chain, goal, runs, goal_configurations(chain, goal),
                                         out)

    max_steps = BASIN_MAX_STEPS
    axis, theta = grid_configurations(17 if quick else 91)
    labels, batch, solutions = basin_map(chain, GOAL, theta, 'trajectories: basin map',
                                         max_steps)
    neither = labels == -1
    folded = wrapped_distance(batch.theta[neither], np.radians(FOLDED_DEG))
    link_two = degrees(np.angle(np.exp(1j * (theta[neither].sum(axis=1) - np.pi))))
    # Arrows for a few critical-line starts that travel (the degenerate starts do not move).
    starts, ends = theta[neither], batch.theta[neither]
    ends = starts + np.angle(np.exp(1j * (ends - starts)))  # the end's copy nearest the start
    moving = np.flatnonzero(np.linalg.norm(ends - starts, axis=1) > np.radians(10.0))
    chosen = moving[np.linspace(0, moving.size - 1, min(8, moving.size)).astype(int)]
    starts, ends = starts[chosen], ends[chosen]
    arrows = [(degrees(a), degrees(b)) for a, b in zip(starts, ends, strict=True)]
    critical = {
        'starts': int(labels.size),
        'reach_solution': [int(np.sum(labels == k)) for k in range(solutions.shape[0])],
        'reach_neither': int(neither.sum()),
        'neither_end_within_2deg_of_folded': int(np.sum(folded <= np.radians(2.0))),
        'neither_median_end_distance_to_folded_deg': float(np.degrees(np.median(folded)))
        if neither.any() else None,
        'neither_median_abs_link2_offset_from_down_deg': float(np.median(np.abs(link_two)))
        if neither.any() else None,
        'neither_starts_deg': degrees(theta[neither]),
        'grid_step_deg': float(np.degrees(axis[1] - axis[0])),
        'median_steps_converged': float(np.median(batch.steps[batch.converged])),
        'dt_s': default_dt(chain.n),
        'max_steps': max_steps,
        'max_steps_converged': int(batch.steps[batch.converged].max()),
    }
    figures['basins'] = _plot_basins(
        labels, axis, solutions, out, 'trajectories_critical_lines',
        f'Saddle points 2 / 8 and the critical lines (Fig. 10): goal (0, 100) mm,\n'
        f'{critical["reach_neither"]} of {labels.size} grid starts reach neither solution',
        critical=arrows)

    periodic_axis, periodic_theta = grid_configurations(17 if quick else 91, 360.0)
    periodic_labels, _, _ = basin_map(chain, GOAL, periodic_theta, 'trajectories: periodic map',
                                      max_steps)
    grid = periodic_labels.reshape(periodic_axis.size, periodic_axis.size)
    shift = (periodic_axis.size - 1) // 2
    same_first = grid[shift:, :] == grid[: grid.shape[0] - shift, :]
    same_second = grid[:, shift:] == grid[:, : grid.shape[1] - shift]
    differ = np.concatenate([(grid[shift:, :] != grid[: grid.shape[0] - shift, :]).ravel(),
                             (grid[:, shift:] != grid[:, : grid.shape[1] - shift]).ravel()])
    on_line = np.concatenate([
        ((grid[shift:, :] == -1) | (grid[: grid.shape[0] - shift, :] == -1)).ravel(),
        ((grid[:, shift:] == -1) | (grid[:, : grid.shape[1] - shift] == -1)).ravel()])
    first_angle = degrees(periodic_axis)
    cells = np.argwhere(grid[shift:, :] != grid[: grid.shape[0] - shift, :])
    starts_differing = periodic_axis[np.concatenate([cells, cells + [shift, 0]])]
    cells_second = np.argwhere(grid[:, shift:] != grid[:, : grid.shape[1] - shift])
    second = periodic_axis[np.concatenate([cells_second, cells_second + [0, shift]])]
    starts_differing = np.concatenate([starts_differing, second]).reshape(-1, 2)
    on_wrap = np.max(np.abs(mdc_error(chain, starts_differing, GOAL)), axis=-1) > np.pi - 1e-6
    periodic = {
        'differing_pairs': int(differ.sum()),
        'differing_first_cells_deg': [(first_angle[i], first_angle[j]) for i, j in cells][:10],
        'differing_starts_with_a_module_error_of_180deg': int(on_wrap.sum()),
        'differing_starts': int(on_wrap.size),
        'differing_pairs_touching_critical_line': int(np.sum(differ & on_line)),
        'grid_step_deg': float(np.degrees(periodic_axis[1] - periodic_axis[0])),
        'share_same_after_360_theta1': float(np.mean(same_first)),
        'share_same_after_360_theta2': float(np.mean(same_second)),
        'share_reach_neither': float(np.mean(periodic_labels == -1)),
    }
    figures['periodic'] = _plot_basins(
        periodic_labels, periodic_axis, solutions, out, 'trajectories_periodic_map',
        'Periodic motion map to (0, 100) mm (Fig. 11): the solution each start reaches,\n'
        f'{100 * periodic["share_same_after_360_theta1"]:.1f} % / '
        f'{100 * periodic["share_same_after_360_theta2"]:.1f} % of cells repeat after 360 deg '
        'in theta_1 / theta_2')
    results = {
        'settings': {'quick': quick, 'links_mm': LINKS, 'starts_deg': STARTS_DEG, **STOP,
                     'dt_s': default_dt(chain.n), 'class_tol': CLASS_TOL,
                     'final_eigenvalue_tol': 1e-3},
        'goals': goals,
        'solutions_deg': degrees(solutions),
        'critical_lines': critical,
        'periodic': periodic,
        'figures': figures,
    }
    write_json(out, 'trajectories', results)
    return results
