"""``mdc-analysis equilibria``: the equilibrium maps of Figs. 4, 5 and 13 and the counts of eq. 10.

The core lists every collinear candidate exactly (``mdc_ros.core.equilibria``); here they are
drawn over the flow, their motion with the goal bearing is measured, and they are counted on
the torus and in the closed box [-pi, pi]^n against the paper's ``u = 3^n``.
"""

from collections import Counter

import matplotlib.pyplot as plt
import numpy as np

from ..core import Chain, equilibria, mdc_field, wrap_angle
from .common import GOAL, LINKS, Progress, degrees, draw_arm, save_figure, write_csv, write_json

GOAL_DISTANCES = (50.0, 100.0, 150.0)
"""The paper's two-module goal distances (Figs. 6-8), mm, on the base +y axis."""

KIND_STYLE = {
    'line': dict(marker='X', color='tab:red', label='line: true equilibrium'),
    'wrap': dict(marker='^', color='tab:orange', label='wrap: error = 180 deg (not a zero)'),
    'degenerate': dict(marker='o', color='0.5', label='degenerate: goal/effector on a joint'),
    'goal': dict(marker='*', color='tab:green', label='goal solution'),
}

PAPER_SQUARE_ORDER = [(t1, t2) for t2 in (180.0, 0.0, -180.0) for t1 in (-180.0, 0.0, 180.0)]
"""The 3x3 square read row by row (theta_2 from +180 down, theta_1 from -180 right), deg.

This numbering (1..9) makes the paper's saddles 2 and 8 the folded arm (0, +-180) and its
critical lines 2-6 and 4-8 run between the folded and the reversed arm, as in Fig. 10."""


def collinear(chain, goal, box=False):
    """The collinear candidates among ``equilibria(chain, goal, box=box)`` (goal set left out)."""
    return [p for p in equilibria(chain, goal, box=box) if p.collinear]


def describe(point):
    """One equilibrium as a plain dict (angles in deg, eigenvalues as [re, im] pairs)."""
    return {
        'theta_deg': degrees(point.theta).round(6),
        'kind': point.kind,
        'type': point.type,
        'eigenvalues': point.eigenvalues,
        'is_zero_of_field': point.is_equilibrium,
        'unstable_equilibrium': point.kind == 'line' and point.type in ('saddle', 'unstable'),
        'distance_mm': point.distance,
    }


def count_points(points):
    """Counts of a list of Equilibrium by kind, by type of the true ones, and in total."""
    kinds = Counter(p.kind for p in points)
    return {
        'total': len(points),
        'collinear_candidates': len(points),
        'by_kind': dict(kinds),
        'unstable_equilibria': sum(
            p.kind == 'line' and p.type in ('saddle', 'unstable') for p in points
        ),
    }


def _kind_legend(fig, kinds=tuple(KIND_STYLE)):
    """One legend for the whole figure, below the panels."""
    handles = [
        plt.Line2D([], [], ls='', marker=KIND_STYLE[k]['marker'], color=KIND_STYLE[k]['color'],
                   mec='k', ms=9, label=KIND_STYLE[k]['label'])
        for k in kinds
    ]
    fig.legend(handles=handles, loc='lower center', ncol=len(handles), fontsize=9,
               bbox_to_anchor=(0.5, -0.02))


def _plot_two_module_map(chain, goals, out, grid):
    fig, axes = plt.subplots(1, len(goals), figsize=(5.6 * len(goals), 5.6), squeeze=False,
                             layout='constrained')
    axis = np.linspace(-180.0, 180.0, grid)
    first, second = np.meshgrid(axis, axis, indexing='xy')
    theta = np.radians(np.stack([first, second], axis=-1))
    for ax, goal in zip(axes[0], goals, strict=True):
        field = degrees(mdc_field(chain, theta, goal))
        speed = np.hypot(field[..., 0], field[..., 1])
        ax.streamplot(axis, axis, field[..., 0], field[..., 1], color=speed, cmap='Blues',
                      density=1.1, linewidth=0.7, arrowsize=0.8)
        for point in equilibria(chain, goal, box=True):
            style = {k: v for k, v in KIND_STYLE[point.kind].items() if k != 'label'}
            ax.scatter(*degrees(point.theta), s=110, zorder=4, edgecolor='k', **style)
        ax.set(xlim=(-190, 190), ylim=(-190, 190), xlabel='theta_1 (deg)',
               ylabel='theta_2 (deg)', title=f'goal ({goal[0]:g}, {goal[1]:g}) mm',
               xticks=np.arange(-180, 181, 90), yticks=np.arange(-180, 181, 90))
        ax.set_aspect('equal')
    fig.get_layout_engine().set(h_pad=0.3)
    _kind_legend(fig)
    fig.suptitle('Two modules (l = 100, 100 mm): equilibria in the box [-180, 180]^2 over the '
                 'MDC flow (Fig. 4); stream colour = joint speed')
    return save_figure(fig, out, 'equilibria_two_module_map')


def _plot_square_poses(chain, goals, out):
    kinds = {pose: {} for pose in PAPER_SQUARE_ORDER}
    for goal in goals:
        for p in collinear(chain, goal, box=True):
            kinds[tuple(degrees(p.theta).round(6))][goal[1]] = f'{p.kind} ({p.type})'
    fig, axes = plt.subplots(3, 3, figsize=(9.5, 10.0))
    for number, (pose, ax) in enumerate(zip(PAPER_SQUARE_ORDER, axes.ravel(), strict=True), 1):
        draw_arm(ax, chain, np.radians(pose), color='k')
        for goal in goals:
            ax.plot(*goal, '*', ms=9, color='gold', mec='k')
        text = '\n'.join(f'goal y={y:g}: {kind}' for y, kind in kinds[pose].items())
        ax.text(0.02, 0.02, text, transform=ax.transAxes, fontsize=7, va='bottom')
        ax.set(xlim=(-230, 230), ylim=(-230, 230),
               title=f'#{number}: ({pose[0]:g}, {pose[1]:g}) deg')
        ax.tick_params(labelsize=7)
    for ax in axes[-1]:
        ax.set_xlabel('x (mm)')
    for ax in axes[:, 0]:
        ax.set_ylabel('y (mm)')
    fig.suptitle('The nine box points as arm poses (Fig. 5); goals (0, 50), (0, 100), (0, 150) '
                 'mm as stars')
    fig.tight_layout()
    return save_figure(fig, out, 'equilibria_two_module_poses')


def bearing_sweep(chain, distance, bearings_deg):
    """How the collinear candidates move with the goal bearing b (Fig. 4's translation).

    Returns per bearing the candidates' angles and kinds, and the worst deviation of
    ``theta_1 - b`` from {0, 180} deg and of ``theta_2`` from {0, 180} deg.
    """
    rows, worst_first, worst_rest, kinds_change = [], 0.0, 0.0, False
    reference = None
    for bearing_deg in bearings_deg:
        b = np.radians(bearing_deg)
        goal = distance * np.array([np.sin(b), np.cos(b)])
        points = collinear(chain, goal)
        relative = np.array([wrap_angle(p.theta - np.r_[b, np.zeros(chain.n - 1)])
                             for p in points])
        worst_first = max(worst_first, float(np.max(np.abs(np.sin(relative[:, 0])))))
        worst_rest = max(worst_rest, float(np.max(np.abs(np.sin(relative[:, 1:])))))
        signature = sorted((tuple(np.round(degrees(r), 6)), p.kind, p.type)
                           for r, p in zip(relative, points, strict=True))
        reference = signature if reference is None else reference
        kinds_change |= signature != reference
        rows.append({'bearing_deg': bearing_deg,
                     'theta_deg': [degrees(p.theta).round(6) for p in points],
                     'kinds': [p.kind for p in points],
                     'box_count': len(collinear(chain, goal, box=True))})
    return {
        'distance_mm': distance,
        'rows': rows,
        'max_sin_theta1_minus_bearing': worst_first,
        'max_sin_other_angles': worst_rest,
        'classification_invariant': not kinds_change,
    }


def _plot_bearing_sweep(sweep, out):
    fig, ax = plt.subplots(figsize=(7.5, 5.0))
    seen = set()
    for row in sweep['rows']:
        for theta, kind in zip(row['theta_deg'], row['kinds'], strict=True):
            folded = abs(theta[1]) > 90.0
            style = {k: v for k, v in KIND_STYLE[kind].items() if k != 'label'}
            key = (kind, folded)
            label = f'theta_2 = {180 if folded else 0} deg: {kind}' if key not in seen else None
            seen.add(key)
            ax.scatter(row['bearing_deg'], theta[0] + (8.0 if folded else 0.0), s=20,
                       facecolor='none' if folded else style['color'],
                       edgecolor=style['color'], marker=style['marker'], label=label)
    ax.set(xlabel='goal bearing b from base +y, clockwise (deg)',
           ylabel='theta_1 of the candidate (deg; theta_2 = 180 drawn 8 deg higher)',
           title=f'Candidates translate along theta_1 with the goal bearing '
                 f'(goal distance {sweep["distance_mm"]:g} mm)')
    ax.legend(loc='upper left', fontsize=8)
    return save_figure(fig, out, 'equilibria_bearing_sweep')


def _plot_cube(chain, goals, out):
    fig = plt.figure(figsize=(11.0, 5.6))
    for index, goal in enumerate(goals, 1):
        ax = fig.add_subplot(1, len(goals), index, projection='3d')
        for point in collinear(chain, goal, box=True):
            style = {k: v for k, v in KIND_STYLE[point.kind].items() if k != 'label'}
            ax.scatter(*degrees(point.theta), s=45, edgecolor='k', depthshade=False, **style)
        ticks = [-180, 0, 180]
        ax.set(xlabel='theta_1 (deg)', ylabel='theta_2 (deg)', zlabel='theta_3 (deg)',
               xticks=ticks, yticks=ticks, zticks=ticks,
               title=f'goal ({goal[0]:g}, {goal[1]:g}) mm')
    _kind_legend(fig)
    fig.suptitle('Three modules (l = 100 mm each): the 27 box points of the cube (Fig. 13)')
    return save_figure(fig, out, 'equilibria_three_module_cube')


def count_table(ns, distance_fraction=0.55, bearing_deg=30.0):
    """Equilibrium counts for n modules of 100 mm against eq. 10's ``u = 3^n``.

    The goal lies at ``distance_fraction`` of the reach, at bearing 0 and at ``bearing_deg``.
    """
    rows = []
    for n in ns:
        chain = Chain([100.0] * n)
        distance = distance_fraction * chain.reach
        for bearing_deg_value in (0.0, bearing_deg):
            b = np.radians(bearing_deg_value)
            goal = distance * np.array([np.sin(b), np.cos(b)])
            torus = count_points(collinear(chain, goal))
            box = count_points(collinear(chain, goal, box=True))
            rows.append({
                'n': n,
                'goal_bearing_deg': bearing_deg_value,
                'goal_distance_mm': distance,
                'paper_u_3_pow_n': 3**n,
                'torus_candidates': torus['collinear_candidates'],
                'box_candidates': box['collinear_candidates'],
                'torus_line': torus['by_kind'].get('line', 0),
                'torus_wrap': torus['by_kind'].get('wrap', 0),
                'torus_degenerate': torus['by_kind'].get('degenerate', 0),
                'torus_collinear_on_goal': torus['by_kind'].get('goal', 0),
                'torus_unstable_equilibria': torus['unstable_equilibria'],
                'box_unstable_equilibria': box['unstable_equilibria'],
            })
    return rows


def run(out, quick=False):
    """Compute and draw the equilibrium maps and counts; see the module docstring."""
    chain2, chain3 = Chain(LINKS), Chain([100.0] * 3)
    goals = [(0.0, d) for d in GOAL_DISTANCES]
    ns = range(2, 5) if quick else range(2, 7)
    progress = Progress('equilibria', 5)
    two_module = {
        f'{g[1]:g}': {'points': [describe(p) for p in equilibria(chain2, g, box=True)],
                      'box': count_points(collinear(chain2, g, box=True)),
                      'solutions': [describe(p) for p in equilibria(chain2, g)
                                    if p.kind == 'goal']}
        for g in goals
    }
    figures = {'two_module_map': _plot_two_module_map(chain2, goals, out, 31 if quick else 81)}
    progress.step()
    figures['two_module_poses'] = _plot_square_poses(chain2, goals, out)
    progress.step()
    sweep = bearing_sweep(chain2, 150.0, np.arange(-180.0, 181.0, 45.0 if quick else 5.0))
    figures['bearing_sweep'] = _plot_bearing_sweep(sweep, out)
    progress.step()
    cube_goals = [GOAL, (0.0, 150.0)]
    three_module = {
        f'{g[1]:g}': {'points': [describe(p) for p in equilibria(chain3, g, box=True)],
                      'box': count_points(collinear(chain3, g, box=True))}
        for g in cube_goals
    }
    figures['three_module_cube'] = _plot_cube(chain3, cube_goals, out)
    progress.step()
    counts = count_table(ns)
    write_csv(out, 'equilibria_counts', counts)
    progress.step()
    results = {
        'settings': {'quick': quick, 'links_mm': LINKS, 'goals_mm': goals,
                     'count_goal': 'distance 0.55 * reach, bearing 0 and 30 deg',
                     'zero_error_rad': 1e-9, 'eigenvalue_tol': 1e-6},
        'two_module': two_module,
        'bearing_sweep': sweep,
        'three_module': three_module,
        'counts': counts,
        'figures': figures,
    }
    write_json(out, 'equilibria', results)
    return results
