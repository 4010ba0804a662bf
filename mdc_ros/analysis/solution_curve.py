"""``mdc-analysis solution-curve``: the three-module goal set for (0, 100) mm (Fig. 14).

The configurations that put the effector of three 100 mm modules on (0, 100) mm form a curve
on the torus. It is sampled exactly (``goal_configurations``); at every sample the marginal
mode of A is compared with the curve's own direction, taken from the chord to the nearest other
sample, and with the second-order test that moving along it leaves the effector where it is.
Runs from random starts show where on the curve the arm settles, and a final configuration
pushed along its marginal mode shows whether the arm stays where it was put (sec. 4.2).
"""

import matplotlib.pyplot as plt
import numpy as np

from ..core import Chain, goal_configurations, modes, simulate, wrap_angle
from ..core.batch import simulate_batch
from .common import GOAL, Progress, degrees, save_figure, wrapped_distance, write_json

GOALS = (GOAL, (0.0, 150.0))
"""The paper's goal, where |goal| equals every link, and a generic one, mm."""

STOP = {'tol_mm': 1e-3, 'max_steps': 20000, 'gain': 1.0}

CHORD_MAX_DEG = 3.0
"""A nearest-neighbour chord estimates the tangent only when shorter than this, deg."""

TANGENT_COS = 0.999
"""The marginal eigenvector counts as tangent when |cos(angle to the chord)| exceeds this."""

STEP_RAD = 1e-3
"""Size of the step along a direction in the second-order test, rad."""

PUSH_RAD = 0.2
"""How far a settled configuration is pushed along its marginal mode, rad."""


def marginal_direction(chain, theta, goal):
    """Unit real eigenvector of the marginal mode of A at a goal configuration, (3,)."""
    found = modes(chain, theta, goal)
    index = int(np.argmin(np.abs(found.eigenvalues)))
    vector = found.eigenvectors[:, index]
    vector = np.real(vector * np.exp(-1j * np.angle(vector[np.argmax(np.abs(vector))])))
    return vector / np.linalg.norm(vector), found, index


def tangency(chain, samples, goal):
    """Compare the marginal eigenvector with the curve's chords at every sample."""
    cosines, second_order, random_order, motions, marginal_counts = [], [], [], [], []
    rng = np.random.default_rng(1)
    distances = wrapped_distance(samples[:, None, :], samples[None, :, :])
    np.fill_diagonal(distances, np.inf)
    for k, theta in enumerate(samples):
        vector, found, index = marginal_direction(chain, theta, goal)
        marginal_counts.append(found.count('marginal'))
        motions.append(found.effector_motion[index])
        scale = np.linalg.norm(chain.jacobian(theta), 2) * STEP_RAD
        second_order.append(np.linalg.norm(chain.effector(theta + STEP_RAD * vector) - goal)
                            / scale)
        other = rng.normal(size=3)
        other /= np.linalg.norm(other)
        random_order.append(np.linalg.norm(chain.effector(theta + STEP_RAD * other) - goal)
                            / scale)
        nearest = int(np.argmin(distances[k]))
        if distances[k, nearest] <= np.radians(CHORD_MAX_DEG):
            chord = np.angle(np.exp(1j * (samples[nearest] - theta)))
            cosines.append(abs(chord @ vector) / np.linalg.norm(chord))
    cosines = np.array(cosines)
    return {
        'samples': int(samples.shape[0]),
        'chords_used': int(cosines.size),
        'chord_max_deg': CHORD_MAX_DEG,
        'min_abs_cos_marginal_vs_chord': float(cosines.min()) if cosines.size else None,
        'median_abs_cos_marginal_vs_chord': float(np.median(cosines)) if cosines.size else None,
        'share_tangent': float(np.mean(cosines > TANGENT_COS)) if cosines.size else None,
        'tangent_cos_threshold': TANGENT_COS,
        'max_effector_motion_of_marginal_mode': float(np.max(motions)),
        'samples_with_exactly_one_marginal_mode': int(np.sum(np.array(marginal_counts) == 1)),
        'step_rad': STEP_RAD,
        'median_relative_miss_along_marginal': float(np.median(second_order)),
        'median_relative_miss_along_random': float(np.median(random_order)),
    }


def settle(chain, goal, starts, progress):
    """Run the law from every start; return the batch run and how spread the ends are."""
    run = simulate_batch(chain, starts, goal, STOP['gain'], tol=STOP['tol_mm'],
                         max_steps=STOP['max_steps'], progress=progress.runs_going)
    progress.step(progress.total - progress.done, 'done')
    ends = np.angle(np.exp(1j * run.theta[run.converged]))
    pairwise = wrapped_distance(ends[:, None, :], ends[None, :, :])
    distinct = int(np.sum(np.all(np.tril(pairwise > np.radians(1.0), -1)
                                 | np.triu(np.ones_like(pairwise, bool)), axis=1)))
    return run, {
        'starts': int(starts.shape[0]),
        'converged': int(run.converged.sum()),
        'max_final_distance_mm': float(run.distance[run.converged].max()),
        'distinct_final_configurations_1deg': distinct,
        'final_theta3_range_deg': [float(degrees(ends[:, 2]).min()),
                                   float(degrees(ends[:, 2]).max())],
        'median_steps': float(np.median(run.steps[run.converged])),
    }


def push_test(chain, goal, theta):
    """Push a goal configuration by ``PUSH_RAD`` along its marginal mode and let the law act."""
    vector, _, _ = marginal_direction(chain, theta, goal)
    pushed = theta + PUSH_RAD * vector
    after = simulate(chain, pushed, goal, STOP['gain'], tol=STOP['tol_mm'],
                     max_steps=STOP['max_steps'], record_eigs=False)
    return {
        'push_rad': PUSH_RAD,
        'effector_miss_after_push_mm': float(np.linalg.norm(chain.effector(pushed) - goal)),
        'moved_back_towards_start_rad': float(wrapped_distance(after.final, pushed)),
        'share_of_push_undone': float(wrapped_distance(after.final, pushed) / PUSH_RAD),
        'reason': after.reason,
    }


def equal_link_lines(theta):
    """Distance (rad) of each (..., 3) configuration from the three lines of the goal set.

    For l = (100, 100, 100) mm and |goal| = 100 mm the goal set is three straight lines on the
    torus: A, joint 3 back on the base (theta_2 = pi, link 3 on the goal: sum theta = 0);
    B, link 2 on the goal (theta_1 + theta_2 = 0) and link 3 folded back along link 1
    (theta_2 + theta_3 = pi); C, joint 2 on the goal (theta_1 = 0, theta_3 = pi). Returns
    (..., 3): the residual to A, B and C.
    """
    t1, t2, t3 = np.moveaxis(np.asarray(theta), -1, 0)
    residual = [
        np.abs(wrap_angle(t2 - np.pi)) + np.abs(wrap_angle(t1 + t2 + t3)),
        np.abs(wrap_angle(t1 + t2)) + np.abs(wrap_angle(t2 + t3 - np.pi)),
        np.abs(wrap_angle(t1)) + np.abs(wrap_angle(t3 - np.pi)),
    ]
    return np.stack(residual, axis=-1)


def _plot(chain, cases, out):
    fig = plt.figure(figsize=(15.5, 7.0))
    for index, (goal, samples, run) in enumerate(cases, 1):
        ax = fig.add_subplot(1, len(cases), index, projection='3d')
        _draw_curve(ax, chain, goal, samples, run)
    fig.suptitle('Three modules (100 mm each): the configurations that reach the goal '
                 '(Fig. 14)', y=0.98)
    fig.subplots_adjust(top=0.9, left=0.0, right=0.95, wspace=0.2)
    return save_figure(fig, out, 'solution_curve')


def _draw_curve(ax, chain, goal, samples, run):
    curve = degrees(samples)
    ax.scatter(*curve.T, s=3, c=curve[:, 2], cmap='viridis', label='goal set (exact samples)')
    ends = degrees(np.angle(np.exp(1j * run.theta[run.converged])))
    ax.scatter(*ends.T, s=28, color='tab:red', edgecolor='k', depthshade=False,
               label='where runs from random starts settle')
    for theta in samples[:: max(1, samples.shape[0] // 24)]:
        vector, _, _ = marginal_direction(chain, theta, goal)
        ax.quiver(*degrees(theta), *(25.0 * vector), color='k', lw=1.0)
    ax.plot([], [], color='k', label='marginal eigenvector (25 deg long)')
    ax.set(xlabel='theta_1 (deg)', ylabel='theta_2 (deg)', zlabel='theta_3 (deg)',
           xlim=(-180, 180), ylim=(-180, 180), zlim=(-180, 180),
           title=f'goal ({goal[0]:g}, {goal[1]:g}) mm')
    ax.legend(loc='upper left', fontsize=8)


def run(out, quick=False):
    """Sample the goal sets, test tangency and settling; see the module docstring."""
    chain = Chain([100.0] * 3)
    results = {'settings': {'quick': quick, 'goals_mm': GOALS, 'links_mm': chain.lengths,
                            **STOP, 'seed_starts': 0, 'seed_samples': 0}}
    cases = []
    for goal in GOALS:
        goal = np.array(goal)
        samples = goal_configurations(chain, goal, samples=300 if quick else 2000, seed=0)
        starts = np.random.default_rng(0).uniform(-np.pi, np.pi, (12 if quick else 200, 3))
        progress = Progress(f'solution-curve: runs to (0, {goal[1]:g})', STOP['max_steps'])
        batch, spread = settle(chain, goal, starts, progress)
        case = {
            'tangency': tangency(chain, samples, goal),
            'settling': spread,
            'push': push_test(chain, goal, batch.theta[np.flatnonzero(batch.converged)[0]]),
        }
        if np.isclose(np.hypot(*goal), 100.0):
            ends = np.angle(np.exp(1j * batch.theta[batch.converged]))
            on_lines = np.min(equal_link_lines(samples), axis=-1) < 1e-6
            end_lines = np.argmin(equal_link_lines(ends), axis=-1)
            case['straight_lines'] = {
                'share_samples_on_lines_ABC': float(np.mean(on_lines)),
                'samples_per_line': np.bincount(
                    np.argmin(equal_link_lines(samples), axis=-1), minlength=3),
                'ends_per_line': np.bincount(end_lines, minlength=3),
                'max_end_residual_rad': float(np.max(np.min(equal_link_lines(ends), -1))),
            }
        results[f'{goal[1]:g}'] = case
        cases.append((goal, samples, batch))
    results['dt_s'] = batch.dt
    results['figures'] = {'curve': _plot(chain, cases, out)}
    write_json(out, 'solution_curve', results)
    return results
