"""``mdc-analysis spatial``: the spatial arm (``core.spatial``) at the goal, on its singular sets
and from random starts, against damped least squares.

At the goal (n = 1..12): the modes of A on seeded random exact goal configurations against the
planar bound ``-gain n``. Singular sets: one constructed configuration each. Runs (n in
``RUN_NS``): seeded random starts to seeded reachable goals, eq. 1 at ``default_dt`` through
``core.batch.simulate_batch``, and ``baselines.damped_least_squares`` on the same problems.
``run`` writes ``OUT/spatial-results.md`` and ``OUT/figures/spatial*``; the verdicts are computed
from the numbers by the ``verdict_*`` functions.
"""

import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import MaxNLocator

from ..core.batch import simulate_batch
from ..core.simulate import default_dt
from ..core.spatial import (
    SpatialChain,
    boost_goal_matrix,
    closing_rotation,
    eigenvalues,
    goal_configurations,
    modes_batch,
    simulate,
    spatial_error,
    spatial_field,
    spatial_law_matrix,
    spatial_matrix,
)
from .baselines import CLAMP, DAMPING, STALL, damped_least_squares
from .common import (
    Progress,
    degrees,
    markdown_table,
    rate_text,
    save_figure,
    wrapped_distance,
    write_csv,
    write_json,
)
from .compare import NEAR_MM
from .eigen_structure import GOAL_TOL, LINK_MM

SEED = 2024
ABOVE_LIMIT_SEED = 2124
"""Seeds of the runs above the limit: this + n (their goal configurations and start noise)."""
STRUCTURE_NS, STRUCTURE_SAMPLES = tuple(range(1, 13)), 40
RUN_NS, TRIALS = (2, 3, 4, 6, 8, 12), 30
QUICK = {'structure_ns': (1, 2, 3, 5), 'structure_samples': 8, 'run_ns': (2, 4), 'trials': 4,
         'horizon_s': 10.0, 'above_limit': {'ns': (2, 3), 'samples': 4, 'factors': (1.2,),
                                            'steps': 400}}
"""The settings of ``--quick`` (the tests): not the published numbers."""

STOP = {'gain': 1.0, 'tol_mm': 1e-3, 'horizon_s': 100.0, 'settle_speed_rad_s': 1e-9,
        'dls_max_iterations': 1000}
START_LIMIT_DEG = 60.0
"""Random starts: every yaw and pitch uniform in +- this."""

GOAL_CLEARANCE = 0.05
"""Random goals nearer the base than this share of the reach are drawn again."""

TRAJECTORY_N = 6
"""The figure trajectory is the first run problem at this n."""

ALIGNED_RAD = 1e-3
"""A module whose closing angle alpha is below this sees the goal on its effector ray."""

IDLE_RAD = 1e-6
"""A module whose two joint errors are below this (rad) commands nothing."""

SPATIAL_LAWS = ('pi', 'pid', 'boost')
"""The laws of ``core.laws`` run beside ``p`` on the run problems (their default parameters)."""

ABOVE_LIMIT = {'ns': (2, 3, 6), 'samples': 12, 'factors': (1.05, 1.2, 1.5), 'steps': 3000}
"""Runs above a goal configuration's own sampled limit: per n, ``samples`` configurations, each
run at ``factor`` times its limit for ``steps`` steps."""

ABOVE_LIMIT_STAYED_DEG = 0.1
"""A run above the limit that ends on the goal within this joint distance (deg) of its start
configuration stayed there."""

FAR_TOL = 1e-3
"""Classification tolerance (1/s, gain 1) of A away from exact goal configurations (the
monitor's): the self-motion modes drift by about distance / reach."""


def expected_modes(n):
    """``(stable effector modes, marginal self-motions)`` at a generic goal configuration:
    ``rank J = min(2n, 3)`` and ``2n - rank J``."""
    rank = min(2 * n, 3)
    return rank, 2 * n - rank


def straight_arm(n, gain=STOP['gain']):
    """The modes of the straight arm (every joint 0) on its own effector."""
    chain = SpatialChain([LINK_MM] * n)
    q = np.zeros((1, chain.joints))
    [found] = modes_batch(chain, q, chain.effector(q), gain, tol=GOAL_TOL)
    stable = found.eigenvalues.real[found.stability == 'stable']
    return {'rank_j': int(np.linalg.matrix_rank(chain.jacobian(q[0]))),
            'stable': found.count('stable'), 'marginal': found.count('marginal'),
            'stable_over_gain_n': np.sort(stable / (gain * n)).tolist()}


def at_goal(n, samples, seed, gain=STOP['gain']):
    """Mode counts and eigenvalue spread on ``samples`` random exact goal configurations."""
    chain = SpatialChain([LINK_MM] * n)
    qs = goal_configurations(chain, samples, seed=seed)
    dt = default_dt(n, gain)
    found = modes_batch(chain, qs, chain.effector(qs), gain, dt=dt, tol=GOAL_TOL)
    if any(m is None for m in found):
        raise RuntimeError(f'A undefined at a sampled goal configuration, n = {n}')
    stable = [m.stability == 'stable' for m in found]
    marginal = [m.stability == 'marginal' for m in found]
    counts = {
        'stable': [int(s.sum()) for s in stable],
        'marginal': [int(s.sum()) for s in marginal],
        'unstable': [m.count('unstable') for m in found],
        'stable_moving': [int(np.sum(m.moves_effector & s)) for m, s in zip(found, stable,
                                                                              strict=True)],
        'marginal_moving': [int(np.sum(m.moves_effector & s)) for m, s in zip(found, marginal,
                                                                                strict=True)],
        'oscillatory': [int(m.oscillatory.sum()) for m in found],
    }
    lowest = np.array([m.eigenvalues.real.min() for m in found])
    slowest = np.array([-m.eigenvalues.real[s].max() for m, s in zip(found, stable,
                                                                       strict=True)])
    limit = 2.0 * gain / np.abs(lowest)  # largest stable gain * dt at each configuration
    stable_modes, self_motions = expected_modes(n)
    straight = straight_arm(n, gain)
    return {
        'n': n,
        'joints': chain.joints,
        'configurations': samples,
        **{f'{name}_{end}': f(v) for name, v in counts.items()
           for end, f in (('min', min), ('max', max))},
        'expected_stable_moving': stable_modes,
        'expected_marginal': self_motions,
        'share_expected': float(np.mean([
            s == t == stable_modes and m == self_motions
            for s, t, m in zip(counts['stable_moving'], counts['stable'], counts['marginal'],
                               strict=True)])),
        'max_effector_motion_of_marginal': max(
            (float(m.effector_motion[s].max()) for m, s in zip(found, marginal, strict=True)
             if s.any()), default=0.0),
        'max_abs_imag': float(max(np.abs(m.eigenvalues.imag).max() for m in found)),
        'lambda_min': float(lowest.min()),
        'lambda_min_over_gain_n_min': float(lowest.min() / (gain * n)),
        'lambda_min_over_gain_n_median': float(np.median(lowest) / (gain * n)),
        'slowest_stable_median': float(np.median(slowest)),
        'slowest_stable_min': float(slowest.min()),
        'stable_gain_dt_median': float(np.median(limit)),
        'stable_gain_dt_min': float(limit.min()),
        'planar_gain_dt_limit': 2.0 / n,
        'default_gain_dt': gain * dt,
        'max_multiplier_at_default_dt': float(max(m.max_multiplier for m in found)),
        'straight_rank_j': straight['rank_j'],
        'straight_stable': straight['stable'],
        'straight_marginal': straight['marginal'],
        'straight_stable_over_gain_n': straight['stable_over_gain_n'],
        'lambda_min_over_gain_n_all': (lowest / (gain * n)).tolist(),
        'slowest_stable_all': slowest.tolist(),
    }


def _turned(vector, axis, angle):
    """``vector`` turned by ``angle`` about the unit ``axis`` (Rodrigues)."""
    return (vector * np.cos(angle) + np.cross(axis, vector) * np.sin(angle)
            + axis * np.dot(axis, vector) * (1.0 - np.cos(angle)))


def roll_axis_goal(chain, q, module, angle):
    """A goal that module ``module`` (0-based) cannot turn towards: its effector view turned by
    ``angle`` about the module's roll axis (normal to its yaw and pitch axes) through its
    joint. For the last module the roll axis is its own link unless the link lies along its
    yaw axis (pitch +-90 deg): pass such a ``q``, or the turn does not move the effector."""
    points, axes = chain.frames(q)
    roll = np.cross(axes[2 * module], axes[2 * module + 1])
    joint = points[module]
    return joint + _turned(points[-1] - joint, roll / np.linalg.norm(roll), angle)


def singular_case(name, chain, q, goal, gain=STOP['gain'], horizon_s=STOP['horizon_s']):
    """One singular configuration: rank J, each module's closing angle and errors, A there
    and the run of eq. 1 from it (and from it nudged by 1e-3 rad per joint)."""
    q, goal = np.asarray(q, float), np.asarray(goal, float)
    errors = spatial_error(chain, q, goal).reshape(chain.n, 2)
    a = spatial_matrix(chain, q, goal, gain)
    finite_rows = np.all(np.isfinite(a), axis=-1)
    values = eigenvalues(chain, q, goal, gain)
    dt = default_dt(chain.n, gain)
    steps = int(round(horizon_s / dt))
    runs = {}
    for label, start in (('from it', q), ('nudged 1e-3 rad', q + 1e-3)):
        run = simulate(chain, start, goal, gain, dt, tol=STOP['tol_mm'], max_steps=steps,
                       record_eigs=False, settle_speed=STOP['settle_speed_rad_s'])
        runs[label] = {'reason': run.reason, 'time_s': float(run.t[-1]),
                       'distance_mm': float(run.distance[-1])}
    return {
        'case': name, 'n': chain.n, 'q_deg': np.round(degrees(q), 3).tolist(),
        'goal_mm': np.round(goal, 3).tolist(),
        'distance_mm': float(np.linalg.norm(chain.effector(q) - goal)),
        'rank_j': int(np.linalg.matrix_rank(chain.jacobian(q))),
        'alpha_deg': degrees(np.linalg.norm(closing_rotation(chain, q, goal), axis=-1)).tolist(),
        'errors_deg': (np.round(degrees(errors), 6) + 0.0).tolist(),
        'field_finite': bool(np.all(np.isfinite(spatial_field(chain, q, goal, gain)))),
        'nan_rows_of_a': int(np.sum(~finite_rows)),
        'eigenvalues': None if not np.all(finite_rows) else (
            np.round(values.real, 6) + 0.0).tolist(),
        'max_abs_imag': None if not np.all(finite_rows) else float(np.abs(values.imag).max()),
        'runs': runs,
    }


def singular_sets(horizon_s):
    """The three singular sets, each constructed, as rows of ``singular_case``."""
    three, one = SpatialChain([LINK_MM] * 3), SpatialChain([LINK_MM])
    straight = np.zeros(6)
    upright = np.radians([0.0, 90.0])  # pitch 90 deg: the link along the yaw axis
    bent = np.radians([20.0, 10.0, -25.0, 5.0, 0.0, 90.0])
    angle = np.radians(30.0)
    two = SpatialChain([LINK_MM] * 2)
    return [
        singular_case('straight arm on its effector', three, straight,
                      three.effector(straight), horizon_s=horizon_s),
        singular_case('closing axis = roll axis (one module, pitch 90 deg, goal turned 30 deg '
                      'about the roll axis)', one, upright,
                      roll_axis_goal(one, upright, 0, angle), horizon_s=horizon_s),
        singular_case('closing axis = roll axis of module 3 only', three, bent,
                      roll_axis_goal(three, bent, 2, angle), horizon_s=horizon_s),
        singular_case('goal exactly behind (straight arm, goal at -50 mm on its line)', two,
                      np.zeros(4), [0.0, -50.0, 0.0], horizon_s=horizon_s),
    ]


def problems(n, trials, rng):
    """``trials`` seeded problems: ``(chain, starts (trials, 2n) rad, goals (trials, 3) mm)``."""
    chain = SpatialChain([LINK_MM] * n)
    limit = np.radians(START_LIMIT_DEG)
    starts = rng.uniform(-limit, limit, (trials, chain.joints))
    goals = np.empty((0, 3))
    while len(goals) < trials:
        drawn = chain.effector(goal_configurations(chain, 2 * trials,
                                                   seed=int(rng.integers(2**31))))
        far = np.linalg.norm(drawn, axis=-1) >= GOAL_CLEARANCE * chain.reach
        goals = np.concatenate([goals, drawn[far]])
    return chain, starts, goals[:trials]


def diagnose(chain, q, goal, reason, gain=STOP['gain']):
    """Why a run that did not converge stopped where it did (``q`` its final joints)."""
    alpha = np.linalg.norm(closing_rotation(chain, q, goal), axis=-1)
    idle = np.all(np.abs(spatial_error(chain, q, goal).reshape(chain.n, 2)) < IDLE_RAD,
                  axis=-1)
    [found] = modes_batch(chain, q[None], goal, gain, tol=FAR_TOL)
    distance = float(np.linalg.norm(chain.effector(q) - goal))
    rate = unstable = None
    if found is not None:  # A exists (no module sees the goal exactly behind)
        # near the goal the effector modes are the rank J ones that move the effector most
        effector = np.argsort(found.effector_motion)[-expected_modes(chain.n)[0]:]
        slowest = -found.eigenvalues.real[effector].max()
        rate = float(slowest) if slowest > FAR_TOL * gain else None
        unstable = found.count('unstable')
    if reason == 'settled':
        kind = 'settled off the goal (a spurious equilibrium)'
    elif distance <= NEAR_MM:
        kind = f'horizon within {NEAR_MM:g} mm (slow final approach)'
    else:
        kind = f'horizon farther than {NEAR_MM:g} mm (still on the way)'
    return {
        'reason': reason,
        'kind': kind,
        'distance_mm': distance,
        'modules_aligned': int(np.sum(alpha < ALIGNED_RAD)),
        'modules_roll_stalled': int(np.sum(idle & (alpha >= ALIGNED_RAD)
                                           & (alpha < np.pi - ALIGNED_RAD))),
        'modules_behind': int(np.sum(alpha >= np.pi - ALIGNED_RAD)),
        'unstable_modes': unstable,
        'slowest_effector_rate': rate,
        # the time the slowest mode alone would still need from here to the tolerance
        'more_time_needed_s': float(np.log(distance / STOP['tol_mm']) / rate)
        if rate and distance > STOP['tol_mm'] else None,
    }


def _median(values):
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    return float(np.median(values)) if values.size else None


def runs_n(chain, starts, goals, horizon_s, progress=None):
    """MDC and DLS on one problem set: ``(row, per-run records)``."""
    gain = STOP['gain']
    dt = default_dt(chain.n, gain)
    began = time.perf_counter()
    mdc = simulate_batch(chain, starts, goals, gain, dt, tol=STOP['tol_mm'],
                         max_steps=int(round(horizon_s / dt)),
                         settle_speed=STOP['settle_speed_rad_s'], progress=progress)
    mdc_seconds = time.perf_counter() - began
    mdc_path = degrees(mdc.path_length)
    began = time.perf_counter()
    dls = [damped_least_squares(chain, start, goal, tol=STOP['tol_mm'],
                                max_iterations=STOP['dls_max_iterations'])
           for start, goal in zip(starts, goals, strict=True)]
    dls_seconds = time.perf_counter() - began
    dls_q = np.array([r.theta for r in dls])
    dls_iterations = np.array([r.iterations for r in dls])
    dls_ok = np.array([r.converged for r in dls])
    dls_distance = np.array([r.distance for r in dls])
    dls_path = degrees(np.array([r.path_length for r in dls]))
    ok = mdc.converged
    travel = degrees(wrapped_distance(mdc.theta, starts))
    dls_travel = degrees(wrapped_distance(dls_q, starts))
    both = ok & dls_ok
    failures = [{'problem': int(k), **diagnose(chain, mdc.theta[k], goals[k], mdc.reason[k])}
                for k in np.flatnonzero(~ok)]
    horizon = [f for f in failures if f['reason'] == 'horizon']
    row = {
        'n': chain.n,
        'trials': len(starts),
        'dt_s': dt,
        'mdc_success': float(ok.mean()),
        'mdc_within_1mm': float(np.mean(mdc.distance <= NEAR_MM)),
        'mdc_converged': int(ok.sum()),
        'mdc_settled': int(np.sum(mdc.reason == 'settled')),
        'mdc_horizon': int(np.sum(mdc.reason == 'horizon')),
        'mdc_median_time_s': _median(mdc.steps[ok] * dt),
        'mdc_max_time_s': float(np.max(mdc.steps[ok] * dt)) if ok.any() else None,
        'mdc_median_travel_deg': _median(travel[ok]),
        'mdc_median_path_deg': _median(mdc_path[ok]),
        'mdc_median_distance_at_horizon_mm': _median([f['distance_mm'] for f in horizon]),
        'mdc_median_slowest_effector_rate_at_horizon': _median(
            [f['slowest_effector_rate'] or np.nan for f in horizon]),
        'mdc_wall_s': mdc_seconds,
        'dls_success': float(dls_ok.mean()),
        'dls_within_1mm': float(np.mean(dls_distance <= NEAR_MM)),
        'dls_median_iterations': _median(dls_iterations[dls_ok]),
        'dls_median_travel_deg': _median(dls_travel[dls_ok]),
        'dls_median_path_deg': _median(dls_path[dls_ok]),
        'dls_wall_s': dls_seconds,
        'both_solved': int(both.sum()),
        'only_mdc_solved': int(np.sum(ok & ~dls_ok)),
        'only_dls_solved': int(np.sum(~ok & dls_ok)),
        'travel_mdc_over_dls_median': _median(travel[both] / dls_travel[both]),
        'path_mdc_over_dls_median': _median(mdc_path[both] / dls_path[both]),
    }
    records = {'reason': mdc.reason.tolist(), 'mdc_time_s': (mdc.steps * dt).tolist(),
               'mdc_distance_mm': mdc.distance.tolist(), 'mdc_travel_deg': travel.tolist(),
               'dls_converged': dls_ok.tolist(), 'dls_iterations': dls_iterations.tolist(),
               'dls_travel_deg': dls_travel.tolist(), 'failures': failures}
    return row, records


# Rates with their conditions

# Above the sampled limit: the limit is local

def above_limit(n, samples, seed, factors, steps, gain=STOP['gain']):
    """Eq. 1 started next to random exact goal configurations ``q*`` (``goal_configurations``,
    1e-4 rad normal noise on every joint) at ``gain dt = factor * 2 / |lambda_min(q*)|``, above
    that configuration's own sampled limit, for a fixed ``steps`` (no stop at the goal): where
    each run is at the end. One row per factor."""
    chain = SpatialChain([LINK_MM] * n)
    qs = goal_configurations(chain, samples, seed=seed)
    goals = chain.effector(qs)
    own = 2.0 / np.abs(eigenvalues(chain, qs, goals, gain).real.min(axis=-1))  # gain*dt limit
    rows = []
    for factor in factors:
        rng = np.random.default_rng(seed)
        gain_dt = factor * own
        q = qs + 1e-4 * rng.standard_normal(qs.shape)
        excursion = np.zeros(samples)
        for _ in range(steps):
            q = q + gain_dt[:, None] / gain * spatial_field(chain, q, goals, gain)
            excursion = np.maximum(excursion, np.linalg.norm(chain.effector(q) - goals, axis=-1))
        distance = np.linalg.norm(chain.effector(q) - goals, axis=-1)
        moved = degrees(wrapped_distance(q, qs))
        speed = np.abs(spatial_field(chain, q, goals, gain)).max(axis=-1)
        lowest = eigenvalues(chain, q, goals, gain).real.min(axis=-1)
        with np.errstate(divide='ignore', invalid='ignore'):
            margin = 2.0 / np.abs(lowest) / gain_dt  # > 1: the end configuration is stable
        on_goal = distance <= STOP['tol_mm']
        stayed = on_goal & (moved < ABOVE_LIMIT_STAYED_DEG)
        elsewhere = on_goal & ~stayed
        rows.append({
            'n': n, 'factor': factor, 'runs': samples, 'steps': steps,
            'gain_dt_over_planar_limit_min': float((gain_dt / (2.0 / n)).min()),
            'stayed': int(stayed.sum()), 'elsewhere': int(elsewhere.sum()),
            'off_goal': int((~on_goal).sum()),
            'elsewhere_moved_deg_median': _median(moved[elsewhere]),
            'elsewhere_margin_min': float(np.nanmin(margin[elsewhere])) if elsewhere.any()
            else None,
            'elsewhere_speed_max': float(speed[elsewhere].max()) if elsewhere.any() else None,
            'excursion_mm_median': float(np.median(excursion)),
            'off_goal_distance_mm_median': _median(distance[~on_goal]),
        })
    return rows


# The laws of core.laws on the spatial arm

def laws_n(chain, starts, goals, horizon_s, progress=None):
    """``pi``, ``pid`` and ``boost`` (their default parameters) on one problem set, as
    ``runs_n`` runs ``p``: one row per law."""
    gain = STOP['gain']
    dt = default_dt(chain.n, gain)
    rows = []
    for law in SPATIAL_LAWS:
        run = simulate_batch(chain, starts, goals, gain, dt, tol=STOP['tol_mm'],
                             max_steps=int(round(horizon_s / dt)),
                             settle_speed=STOP['settle_speed_rad_s'], law=law,
                             progress=progress)
        ok = run.converged
        rows.append({
            'n': chain.n, 'law': law, 'trials': len(starts), 'converged': int(ok.sum()),
            'settled': int(np.sum(run.reason == 'settled')),
            'horizon': int(np.sum(run.reason == 'horizon')),
            'within_1mm': int(np.sum(run.distance <= NEAR_MM)),
            'median_time_s': _median(run.steps[ok] * dt),
            'max_time_s': float(np.max(run.steps[ok] * dt)) if ok.any() else None,
            'median_travel_deg': _median(degrees(wrapped_distance(run.theta, starts))[ok]),
        })
    return rows


def law_goal_multipliers(n, samples, seed, gain=STOP['gain']):
    """The largest sampled multiplier ``|1 + dt lambda|`` at ``default_dt`` of each law's
    system matrix over random exact goal configurations, the marginal modes left out."""
    chain = SpatialChain([LINK_MM] * n)
    qs = goal_configurations(chain, samples, seed=seed)
    goals = chain.effector(qs)
    dt = default_dt(n, gain)
    worst = {}
    for law in ('p', *SPATIAL_LAWS):
        if law == 'boost':
            a = boost_goal_matrix(chain, qs, goals, gain)
        else:
            a = spatial_law_matrix(chain, qs, goals, gain, law)
        values = np.linalg.eigvals(a)
        moving = np.abs(values) > GOAL_TOL * gain
        worst[law] = float(np.max(np.where(moving, np.abs(1.0 + dt * values), 0.0)))
    return {'n': n, **{f'max_multiplier_{law}': v for law, v in worst.items()}}


# Verdicts: each takes the result rows and returns {claim, number, verdict}.

def _verdict(claim, number, holds):
    return {'claim': claim, 'number': number, 'verdict': 'holds' if holds else 'does not hold'}


def verdict_effector_modes(rows):
    """Exactly 3 stable modes, all moving the effector, at every goal configuration, n >= 2
    (2 for n = 1)."""
    spread = {r['n']: sorted({r['stable_min'], r['stable_max'], r['stable_moving_min'],
                              r['stable_moving_max']}) for r in rows}
    holds = all(values == [r['expected_stable_moving']] for r, values in
                zip(rows, spread.values(), strict=True))
    return _verdict('3 stable effector modes at the goal for n >= 2 (2 for n = 1)',
                    'stable / stable effector-moving modes per configuration: ' + ', '.join(
                        f'n = {n}: {"-".join(map(str, v))}' for n, v in spread.items()), holds)


def verdict_self_motions(rows, motion_tol=GOAL_TOL):
    """2n - 3 marginal modes (0 for n = 1), none of which moves the effector."""
    holds = all(r['marginal_min'] == r['marginal_max'] == r['expected_marginal']
                and r['marginal_moving_max'] == 0
                and r['max_effector_motion_of_marginal'] <= motion_tol for r in rows)
    worst = max(r['max_effector_motion_of_marginal'] for r in rows)
    return _verdict(
        '2n - 3 marginal self-motions that do not move the effector',
        'marginal modes per configuration: ' + ', '.join(
            f'n = {r["n"]}: {r["marginal_min"]}' + (f'-{r["marginal_max"]}'
                                                    if r['marginal_max'] != r['marginal_min']
                                                    else '') for r in rows)
        + f'; largest |J v| / ||J|| of a marginal eigenvector {worst:.2g} (tolerance '
          f'{motion_tol:g})', holds)


def verdict_real(rows, tol=GOAL_TOL):
    """Every eigenvalue real (|Im| <= tol * gain) at every goal configuration."""
    worst = max(r['max_abs_imag'] for r in rows)
    holds = worst <= tol * STOP['gain'] and all(r['oscillatory_max'] == 0 for r in rows)
    return _verdict('eigenvalues real at the goal',
                    f'largest |Im lambda| {worst:.2g} /s over '
                    f'{sum(r["configurations"] for r in rows)} configurations (tolerance '
                    f'{tol:g} /s)', holds)


def verdict_sampled_limit(rows, slack=1e-9):
    """``lambda_min >= -gain n`` everywhere: then ``gain * dt < 2 / n`` keeps every goal
    configuration stable as sampled."""
    straight = [r['straight_stable_over_gain_n'][0] for r in rows]
    holds = all(r['lambda_min_over_gain_n_min'] >= -1.0 - slack
                and r['stable_gain_dt_min'] >= r['planar_gain_dt_limit'] * (1.0 - slack)
                for r in rows)
    return _verdict(
        'sampled limit at the goal: gain*dt < 2/n keeps every goal configuration stable (a '
        'local statement: see the runs above the limit)',
        'min over configurations of lambda_min / (gain n): ' + ', '.join(
            f'n = {r["n"]}: {r["lambda_min_over_gain_n_min"]:.3f}' for r in rows)
        + '; smallest 2 / |lambda_min| over 2 / n: '
        f'{min(r["stable_gain_dt_min"] / r["planar_gain_dt_limit"] for r in rows):.4f}; the '
        f'straight arm reaches the bound: lambda / (gain n) = {min(straight):.6f} to '
        f'{max(straight):.6f}', holds)


def verdict_above_limit(rows):
    """Above a goal configuration's own sampled limit the arm leaves it (no run stays)."""
    runs = sum(r['runs'] for r in rows)
    stayed = sum(r['stayed'] for r in rows)
    return _verdict(
        "above a goal configuration's own sampled limit 2/|lambda_min| the arm leaves it",
        f'stayed: {rate_text(stayed, runs)} ' + _above_text(rows), stayed == 0)


def verdict_limit_guarantees_the_run(rows):
    """The limit as a statement about the run: a run above it never ends on the goal."""
    runs = sum(r['runs'] for r in rows)
    elsewhere = sum(r['elsewhere'] for r in rows)
    margins = [r['elsewhere_margin_min'] for r in rows if r['elsewhere_margin_min'] is not None]
    return _verdict(
        'a run above the sampled limit does not end on the goal (the limit guarantees the run)',
        f'on the goal at another configuration: {rate_text(elsewhere, runs)} '
        + _above_text(rows) + ("; each end configuration is stable at the run's gain*dt: its "
                               f'own limit over gain*dt at least {min(margins):.3f}'
                               if margins else ''), elsewhere == 0)


def _above_text(rows):
    return ('(' + ', '.join(f'n = {r["n"]}, {r["factor"]:g} x the limit: {r["stayed"]} / '
                            f'{r["elsewhere"]} / {r["off_goal"]} of {r["runs"]}' for r in rows)
            + '; stayed / on the goal elsewhere / off the goal after '
            f'{rows[0]["steps"]} steps)')


def verdict_success(rows):
    """MDC reaches the goal in every run."""
    converged = sum(r['mdc_converged'] for r in rows)
    total = sum(r['trials'] for r in rows)
    return _verdict(
        'MDC reaches the goal from the random starts',
        f'{rate_text(converged, total)}; ' + ', '.join(
            f'n = {r["n"]}: {rate_text(r["mdc_converged"], r["trials"])}' for r in rows)
        + f'; the others: {sum(r["mdc_settled"] for r in rows)} settled away from the goal, '
          f'{sum(r["mdc_horizon"] for r in rows)} at the horizon, of them '
          f'{sum(round(r["mdc_within_1mm"] * r["trials"]) - r["mdc_converged"] for r in rows)}'
          f' within {NEAR_MM:g} mm', converged == total)


def verdict_dls_success(rows):
    """MDC reaches the goal at least as often as DLS at every n."""
    return _verdict(
        'MDC succeeds at least as often as DLS at every n',
        ', '.join(f'n = {r["n"]}: MDC {rate_text(r["mdc_converged"], r["trials"])} / DLS '
                  f'{rate_text(round(r["dls_success"] * r["trials"]), r["trials"])}'
                  for r in rows),
        all(r['mdc_success'] >= r['dls_success'] for r in rows))


def verdict_dls_travel(rows):
    """MDC's joint travel is no more than DLS's (paired median over runs both solve)."""
    ratios = [r['travel_mdc_over_dls_median'] for r in rows]
    known = [v for v in ratios if v is not None]
    return _verdict(
        "MDC's joint travel is no more than DLS's (paired median, runs both solve)",
        'MDC / DLS travel: ' + ', '.join(
            f'n = {r["n"]}: {_fmt(v)}' for r, v in zip(rows, ratios, strict=True))
        + ('' if len(known) == len(ratios) else ' (-: no run both solve)'),
        bool(known) and all(v <= 1.0 for v in known))


def verdict_boost(run_rows, law_rows):
    """``boost`` reaches the goal at least as often as ``p`` at every n."""
    boost = {r['n']: r for r in law_rows if r['law'] == 'boost'}
    return _verdict(
        'boost reaches the goal at least as often as p at every n (the same problems)',
        ', '.join(f'n = {r["n"]}: p {rate_text(r["mdc_converged"], r["trials"])}, boost '
                  f'{rate_text(boost[r["n"]]["converged"], r["trials"])}' for r in run_rows),
        all(boost[r['n']]['converged'] >= r['mdc_converged'] for r in run_rows))


def verdict_law_multipliers(rows):
    """At ``default_dt`` every law's goal configurations are stable as sampled."""
    laws = ('p', *SPATIAL_LAWS)
    worst = {law: max(r[f'max_multiplier_{law}'] for r in rows) for law in laws}
    return _verdict(
        "default_dt keeps every law's goal configurations stable as sampled",
        'largest |1 + dt lambda| (marginal modes aside) over '
        f'{len(rows)} values of n: ' + ', '.join(f'{law} {v:.6f}' for law, v in worst.items()),
        all(v < 1.0 for v in worst.values()))


def verdicts(structure, run_rows, above=None, law_rows=None, multipliers=None):
    """Every verdict of the report, computed from the rows."""
    found = [verdict_effector_modes(structure), verdict_self_motions(structure),
             verdict_real(structure), verdict_sampled_limit(structure)]
    if above:
        found += [verdict_above_limit(above), verdict_limit_guarantees_the_run(above)]
    found += [verdict_success(run_rows), verdict_dls_success(run_rows),
              verdict_dls_travel(run_rows)]
    if law_rows:
        found.append(verdict_boost(run_rows, law_rows))
    if multipliers:
        found.append(verdict_law_multipliers(multipliers))
    return found


def csv_rows(structure, rows):
    """One flat row per n: the at-goal numbers and the run numbers (blank where not run)."""
    def flat(row):
        return {k: v for k, v in (row or {}).items() if not isinstance(v, list)}

    by_n = {r['n']: r for r in rows}
    at = {r['n']: r for r in structure}
    keys = {**dict.fromkeys(flat(structure[0])), **dict.fromkeys(flat(rows[0]))}
    return [{**keys, **flat(at.get(n)), **flat(by_n.get(n))} for n in sorted({*at, *by_n})]


# Figures

def _draw_arm3(ax, chain, q, **style):
    points = chain.points(q)
    ax.plot(points[:, 0], points[:, 1], points[:, 2], '-o', ms=2.5, **style)


def trajectory_run(chain, start, goal, horizon_s):
    """The figure run: ``core.spatial.simulate`` with the eigenvalues recorded."""
    dt = default_dt(chain.n, STOP['gain'])
    return simulate(chain, start, goal, STOP['gain'], dt, tol=STOP['tol_mm'],
                    max_steps=int(round(horizon_s / dt)),
                    settle_speed=STOP['settle_speed_rad_s'])


def _trajectory_figures(chain, run, out):
    start_distance = run.distance[0]
    instants = sorted({0, run.t.size - 1, *(
        int(np.argmax(run.distance <= share * start_distance)) for share in (0.5, 0.2, 0.05)
        if np.any(run.distance <= share * start_distance))})
    fig = plt.figure(figsize=(7.0, 6.5), layout='constrained')
    ax = fig.add_subplot(projection='3d')
    colours = plt.cm.viridis(np.linspace(0.0, 0.85, len(instants)))
    for index, colour in zip(instants, colours, strict=True):
        _draw_arm3(ax, chain, run.theta[index], color=colour, lw=1.5,
                   label=f't = {run.t[index]:.2f} s')
    ax.plot(*run.effector.T, 'r-', lw=1.0, label='effector path')
    ax.plot(*run.goal, '*', ms=14, color='gold', mec='k', label='goal')
    ax.plot(0.0, 0.0, 0.0, 'ks', ms=5)
    drawn = np.concatenate([chain.points(run.theta[instants]).reshape(-1, 3), run.effector,
                            run.goal[None]])
    middle = (drawn.max(axis=0) + drawn.min(axis=0)) / 2.0
    half = 0.55 * np.max(drawn.max(axis=0) - drawn.min(axis=0))
    ax.set(xlim=middle[0] + (-half, half), ylim=middle[1] + (-half, half),
           zlim=middle[2] + (-half, half), xlabel='x (mm)', ylabel='y (mm)', zlabel='z (mm)')
    ax.set_box_aspect((1.0, 1.0, 1.0))
    ax.legend(loc='upper left')
    ax.set_title(f'n = {chain.n} spatial arm, eq. 1 at dt = {run.dt:g} s: {run.reason} after '
                 f'{run.t[-1]:.2f} s')
    trajectory = save_figure(fig, out, 'spatial_trajectory')

    fig, axes = plt.subplots(3, 1, figsize=(8.0, 9.0), sharex=True, layout='constrained')
    theta = degrees(run.theta)
    for j in range(chain.joints):
        axes[0].plot(run.t, theta[:, j], '-' if j % 2 == 0 else '--', lw=1.0,
                     color=f'C{j // 2}', label=f'{"yaw" if j % 2 == 0 else "pitch"} {j // 2 + 1}')
    axes[0].set(ylabel='joint angle (deg)', title='Joint angles (solid: yaw, dashed: pitch)')
    axes[0].legend(ncol=2, fontsize=7, loc='upper left', bbox_to_anchor=(1.01, 1.0))
    axes[1].plot(run.t, run.eigenvalues.real, lw=1.0)
    axes[1].set(ylabel='Re lambda (1/s)',
                title=f'Real parts of the {chain.joints} eigenvalues of A along the run')
    axes[2].semilogy(run.t, np.maximum(run.distance, 1e-6), 'k-')
    axes[2].axhline(STOP['tol_mm'], color='0.5', ls=':', lw=0.8)
    axes[2].set(xlabel='t (s)', ylabel='effector to goal (mm)', title='Distance to the goal')
    fig.suptitle(f"Motion profile of the n = {chain.n} spatial arm (cf. the paper's Fig. 15)")
    return trajectory, save_figure(fig, out, 'spatial_eigenvalues')


def _runs_figure(rows, out):
    fig, axes = plt.subplots(1, 3, figsize=(16.0, 4.6), layout='constrained')
    ns = [r['n'] for r in rows]
    ax = axes[0]
    ax.plot(ns, [r['mdc_success'] for r in rows], 'ko-', label='MDC')
    ax.plot(ns, [r['mdc_within_1mm'] for r in rows], 'k^:', mfc='none',
            label=f'MDC within {NEAR_MM:g} mm at the stop')
    ax.plot(ns, [r['dls_success'] for r in rows], 'C4v-', label='DLS')
    ax.set(xlabel='modules n', ylabel='share of runs', ylim=(-0.02, 1.05),
           title=f'Goal reached within {STOP["tol_mm"]:g} mm')
    ax.legend()
    ax = axes[1]
    ax.plot(ns, [r['mdc_median_time_s'] for r in rows], 'ko-', label='MDC median time (s)')
    ax.plot(ns, [r['mdc_max_time_s'] for r in rows], 'k^:', mfc='none',
            label='MDC longest solved run (s)')
    ax.set(xlabel='modules n', ylabel='simulated time to the goal (s)', yscale='log',
           title='Time to the goal (solved runs)')
    twin = ax.twinx()
    twin.plot(ns, [r['dls_median_iterations'] for r in rows], 'C4v-',
              label='DLS median iterations')
    twin.set(ylabel='DLS iterations', ylim=(0.0, None))
    twin.grid(False)
    handles = ax.get_legend_handles_labels()[0] + twin.get_legend_handles_labels()[0]
    ax.legend(handles, [h.get_label() for h in handles])
    ax = axes[2]
    ax.plot(ns, [r['mdc_median_travel_deg'] for r in rows], 'ko-', label='MDC')
    ax.plot(ns, [r['dls_median_travel_deg'] for r in rows], 'C4v-', label='DLS')
    ax.set(xlabel='modules n', ylabel='joint travel, start to end (deg)',
           title='Joint travel (median, solved runs)')
    ax.legend()
    for ax in axes:
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    fig.suptitle('Spatial arm from random starts: MDC (eq. 1, default dt) against DLS')
    return save_figure(fig, out, 'spatial_success')


def _structure_figure(rows, out):
    fig, axes = plt.subplots(1, 3, figsize=(18.0, 4.8), layout='constrained')
    ns = [r['n'] for r in rows]
    ax = axes[0]
    ax.boxplot([r['lambda_min_over_gain_n_all'] for r in rows], positions=ns, widths=0.5,
               patch_artist=True, boxprops={'facecolor': 'C0', 'alpha': 0.4})
    ax.plot(ns, [r['straight_stable_over_gain_n'][0] for r in rows], 'kx', ms=8,
            label='straight arm (double)')
    ax.axhline(-1.0, color='r', lw=1.0, ls='--', label='bound -gain n (sampled: 2/n)')
    ax.set(xlabel='modules n', ylabel='lambda_min / (gain n)', ylim=(-1.05, 0.0),
           title='At the goal: the most negative eigenvalue over gain n')
    ax.legend(loc='upper right')
    ax = axes[1]
    ax.boxplot([r['slowest_stable_all'] for r in rows],
               positions=ns, widths=0.5, patch_artist=True,
               boxprops={'facecolor': 'C1', 'alpha': 0.4})
    ax.set(xlabel='modules n', ylabel='rate (1/s, gain 1)', yscale='log',
           title='At the goal: the slowest stable (effector) mode')
    ax = axes[2]
    ax.plot(ns, [r['stable_max'] for r in rows], 'o-', ms=9, mfc='none', label='stable (max)')
    ax.plot(ns, [r['stable_moving_min'] for r in rows], 's--', ms=4,
            label='stable, move the effector (min)')
    ax.plot(ns, [r['marginal_min'] for r in rows], '^-', label='marginal (min)')
    ax.plot(ns, [r['unstable_max'] for r in rows], 'x:', label='unstable (max)')
    ax.plot(ns, [r['expected_marginal'] for r in rows], color='0.6', lw=4, alpha=0.4,
            zorder=0, label='2n - 3')
    ax.set(xlabel='modules n', ylabel='modes of A per goal configuration',
           title='At the goal: modes of A')
    ax.legend()
    for ax in axes:
        ax.set(xticks=ns, xticklabels=[str(n) for n in ns], xlim=(min(ns) - 0.6,
                                                                  max(ns) + 0.6))
    return save_figure(fig, out, 'spatial_structure')


# Report

def _fmt(value, digits=3):
    if value is None:
        return '-'
    if isinstance(value, bool | np.bool_):
        return 'yes' if value else 'no'
    if isinstance(value, float):
        return f'{value:.{digits}g}'
    if isinstance(value, list) and value and isinstance(value[0], list):
        return '; '.join(f'({_fmt(v, digits)})' for v in value)
    if isinstance(value, list):
        return ', '.join(_fmt(v, digits) for v in value)
    return str(value)


def _table(head, rows):
    return markdown_table(head, rows, _fmt)


def failure_kinds(records):
    """How many MDC runs failed in each way, over every n: ``{kind: count}``."""
    kinds = [f['kind'] for record in records.values() for f in record['failures']]
    return {kind: kinds.count(kind) for kind in sorted(set(kinds))}


def _failures_text(records):
    lines = []
    for n, record in records.items():
        for f in record['failures']:
            rate = f['slowest_effector_rate']
            modules = (f'; modules aligned / roll-stalled / behind: {f["modules_aligned"]} / '
                       f'{f["modules_roll_stalled"]} / {f["modules_behind"]}'
                       if f['reason'] == 'settled' else '')
            lines.append(
                f'- n = {n}, problem {f["problem"]}: {f["kind"]}, {f["distance_mm"]:.3g} mm '
                f'from the goal{modules}; unstable modes of A there: {f["unstable_modes"]}; '
                'slowest effector mode ' + (
                    f'{rate:.3g} /s, which alone would need {f["more_time_needed_s"]:.3g} s more'
                    if rate and f['more_time_needed_s'] else '-'))
    if not lines:
        return 'Every run reached the goal.'
    kinds = failure_kinds(records)
    return ('In all: ' + '; '.join(f'{count} {kind}' for kind, count in kinds.items())
            + '.\n\n' + '\n'.join(lines))


def write_markdown(out, results):
    """``OUT/spatial-results.md`` from the results."""
    r, s = results, results['settings']
    structure = _table(
        ['n', 'joints', 'configs', 'stable', 'of them move the effector', 'marginal',
         'unstable', 'max marginal \\|Jv\\|/‖J‖', 'max \\|Im λ\\|', 'min λ_min/(gain n)',
         'median λ_min/(gain n)', 'slowest stable (median, min) 1/s',
         'stable gain·dt = 2/\\|λ_min\\| (median, min)', '2/n',
         'straight arm: rank J, λ/(gain n)'],
        [[x['n'], x['joints'], x['configurations'], _span(x, 'stable'),
          _span(x, 'stable_moving'), _span(x, 'marginal'), x['unstable_max'],
          f'{x["max_effector_motion_of_marginal"]:.1e}', f'{x["max_abs_imag"]:.1e}',
          f'{x["lambda_min_over_gain_n_min"]:.4f}', f'{x["lambda_min_over_gain_n_median"]:.3f}',
          f'{x["slowest_stable_median"]:.3g}, {x["slowest_stable_min"]:.3g}',
          f'{x["stable_gain_dt_median"]:.3g}, {x["stable_gain_dt_min"]:.4g}',
          x['planar_gain_dt_limit'],
          f'{x["straight_rank_j"]}; ' + ', '.join(f'{v:.6f}'
                                                  for v in x['straight_stable_over_gain_n'])]
         for x in r['structure']])
    singular = _table(
        ['case', 'n', 'q (deg)', 'goal (mm)', 'distance (mm)', 'rank J', 'α per module (deg)',
         'joint errors (deg)', 'NaN rows of A', 'Re λ of A', 'eq. 1 from it', 'nudged 1e-3 rad'],
        [[c['case'], c['n'], _fmt(c['q_deg']), _fmt(c['goal_mm'], 4), c['distance_mm'],
          c['rank_j'], _fmt(c['alpha_deg']), _fmt(c['errors_deg']),
          c['nan_rows_of_a'], _fmt(c['eigenvalues']), _run_text(c['runs']['from it']),
          _run_text(c['runs']['nudged 1e-3 rad'])] for c in r['singular']])
    runs = _table(
        ['n', 'runs', 'MDC reached', 'settled off goal', 'horizon', 'within 1 mm',
         'median time (s)', 'longest (s)', 'median travel (deg)', 'median path (deg)',
         'horizon: median distance (mm)', 'horizon: slowest effector mode (1/s)'],
        [[x['n'], x['trials'], rate_text(x['mdc_converged'], x['trials']), x['mdc_settled'],
          x['mdc_horizon'],
          f'{x["mdc_within_1mm"]:.0%}', x['mdc_median_time_s'], x['mdc_max_time_s'],
          x['mdc_median_travel_deg'], x['mdc_median_path_deg'],
          x['mdc_median_distance_at_horizon_mm'], x['mdc_median_slowest_effector_rate_at_horizon']]
         for x in r['runs']])
    dls = _table(
        ['n', 'MDC reached', 'DLS reached', 'both', 'only MDC', 'only DLS',
         'DLS median iterations', 'MDC median travel (deg)', 'DLS median travel (deg)',
         'travel MDC/DLS (paired median)', 'path MDC/DLS (paired median)'],
        [[x['n'], rate_text(x['mdc_converged'], x['trials']),
          rate_text(round(x['dls_success'] * x['trials']), x['trials']), x['both_solved'],
          x['only_mdc_solved'], x['only_dls_solved'], x['dls_median_iterations'],
          x['mdc_median_travel_deg'], x['dls_median_travel_deg'],
          x['travel_mdc_over_dls_median'], x['path_mdc_over_dls_median']] for x in r['runs']])
    order = ('p', *SPATIAL_LAWS)
    law_rows = [{'n': x['n'], 'law': 'p', 'trials': x['trials'], 'converged': x['mdc_converged'],
                 'settled': x['mdc_settled'], 'horizon': x['mdc_horizon'],
                 'within_1mm': round(x['mdc_within_1mm'] * x['trials']),
                 'median_time_s': x['mdc_median_time_s'], 'max_time_s': x['mdc_max_time_s'],
                 'median_travel_deg': x['mdc_median_travel_deg']} for x in r['runs']]
    laws = _table(
        ['n', 'law', 'reached', 'settled off goal', 'horizon', 'within 1 mm',
         'median time (s)', 'longest (s)', 'median travel (deg)'],
        [[x['n'], x['law'], rate_text(x['converged'], x['trials']), x['settled'], x['horizon'],
          x['within_1mm'], x['median_time_s'], x['max_time_s'], x['median_travel_deg']]
         for x in sorted(law_rows + r['laws'], key=lambda x: (x['n'], order.index(x['law'])))])
    multipliers = _table(
        ['n', *(f'max \\|1 + dt λ\\| {law}' for law in order)],
        [[x['n'], *(f'{x[f"max_multiplier_{law}"]:.6f}' for law in order)]
         for x in r['law_multipliers']])
    above = _table(
        ['n', 'gain·dt / own limit', 'min gain·dt / (2/n)', 'runs', 'stayed',
         'on the goal elsewhere', 'off the goal', 'elsewhere: median joint distance (deg)',
         'elsewhere: min own limit / gain·dt', 'median largest distance on the way (mm)',
         'off the goal: median distance (mm)'],
        [[x['n'], x['factor'], x['gain_dt_over_planar_limit_min'], x['runs'],
          rate_text(x['stayed'], x['runs']), rate_text(x['elsewhere'], x['runs']),
          rate_text(x['off_goal'], x['runs']), x['elsewhere_moved_deg_median'],
          x['elsewhere_margin_min'], x['excursion_mm_median'], x['off_goal_distance_mm_median']]
         for x in r['above_limit']])
    a = s['above_limit']
    found = _table(['claim', 'our number', 'verdict'],
                   [[v['claim'], v['number'], f'**{v["verdict"]}**'] for v in r['verdicts']])
    t = r['trajectory']
    text = TEMPLATE.format(
        quick=' (quick settings: not the published numbers)' if s['quick'] else '',
        command='mdc-analysis spatial --out docs' + (' --quick' if s['quick'] else ''),
        structure_ns=f'{s["structure_ns"][0]}..{s["structure_ns"][-1]}',
        samples=s['structure_samples'], seed=s['seed'], run_ns=', '.join(map(str, s['run_ns'])),
        trials=s['trials'], limit=START_LIMIT_DEG, clearance=GOAL_CLEARANCE,
        tol=s['tol_mm'], horizon=s['horizon_s'], gain=s['gain'], goal_tol=GOAL_TOL,
        damping=DAMPING, clamp=CLAMP, stall=STALL, iterations=s['dls_max_iterations'],
        found=found, **_slow_modes(r['structure'], s['run_ns']), laws=laws,
        multipliers=multipliers, above=above, above_ns=', '.join(map(str, a['ns'])),
        above_samples=a['samples'], above_steps=a['steps'], above_seed=s['above_limit_seed'],
        above_factors=', '.join(f'{f:g}' for f in a['factors']), stayed=ABOVE_LIMIT_STAYED_DEG,
        runs_total=sum(x['trials'] for x in r['runs']),
        structure=structure, singular=singular, runs=runs, dls=dls,
        failures=_failures_text(r['records']),
        trajectory_n=t['n'], trajectory=_trajectory_text(t),
        wall=', '.join(f'{k} {v:.1f} s' for k, v in r['timings_s'].items()),
        **{k: v for k, v in r['figures'].items()})
    path = Path(out) / 'spatial-results.md'
    path.write_text(text)
    return str(path)


def _trajectory_text(t):
    return (
        f'Run problem 0 at n = {t["n"]} through `core.spatial.simulate` (eigenvalues recorded): '
        f'{t["reason"]} after {t["time_s"]:.3g} s ({t["steps"]} steps); the batch loop of the '
        f'table gave {t["batch_reason"]} after {t["batch_steps"]} steps. Along the way the '
        f'largest |Im λ| was {t["max_abs_imag"]:.2g} /s and the largest Re λ '
        f'{t["max_real"]:.3g} /s ({t["samples_with_positive_real"]} of {t["steps"] + 1} samples '
        f'have Re λ > {FAR_TOL:g} /s: unstable in the classical sense on the way, as in the '
        f'planar arm); the most negative Re λ was {t["min_real"]:.3g} /s, against the '
        f'sampled limit -2/dt = {-2.0 / t["dt_s"]:.3g} /s.')


def _slow_modes(structure, run_ns):
    shown = [x for x in structure if x['n'] in run_ns] or structure
    return {'n_small': shown[0]['n'], 'slow_small': shown[0]['slowest_stable_median'],
            'n_large': shown[-1]['n'], 'slow_large': shown[-1]['slowest_stable_median']}


def _span(row, name):
    low, high = row[f'{name}_min'], row[f'{name}_max']
    return str(low) if low == high else f'{low}-{high}'


def _run_text(run):
    return f'{run["reason"]}, {run["time_s"]:.3g} s, {run["distance_mm"]:.3g} mm'


TEMPLATE = r"""# The spatial arm: structure, singular sets, runs against DLS{quick}

Generated by `{command}` (`mdc_ros/analysis/spatial.py`); every number
and every verdict below is computed by that run. The arm and its law are
`mdc_ros/core/spatial.py` (its module docstring states the law and the linearisation): module i
has a yaw and a pitch joint, q = [yaw_1, pitch_1, ..., yaw_n, pitch_n], 100 mm links, and each
joint's error is the component along its axis of the rotation vector that turns the module's
view of the effector onto its view of the goal; q̇ = gain · error, run as eq. 1 (Euler) at
`default_dt` = min(0.01, 1/(gain n)) s.

Settings:

- gain {gain} /s, seed {seed};
- at the goal: n = {structure_ns}, {samples} random exact goal configurations per n (yaw
  uniform in [-180, 180) deg, pitch in [-90, 90] deg, the goal the effector), classification
  tolerance {goal_tol:g} /s;
- runs: n = {run_ns}; {trials} problems per n; start joints uniform in ±{limit:g} deg; goal the
  effector of another random configuration, at least {clearance:.0%} of the reach from the
  base; stop within {tol:g} mm, when every joint is slower than 1e-9 rad/s ("settled"), or after
  {horizon:g} s ("horizon");
- DLS: dq = Jᵀ (J Jᵀ + λ² I)⁻¹ e with λ = {damping:g} mm, e clamped to {clamp:g} of the reach,
  at most {iterations} iterations, a stop when an iteration moves the effector less than
  {stall:g} of the reach;
- laws: p and `pi`, `pid`, `boost` of `core.laws` at their default parameters, joint by joint
  (`core.spatial.spatial_law_field`), on the same {runs_total} problems with the same stops;
- above the sampled limit: n = {above_ns}; {above_samples} random exact goal configurations
  q* per n (drawn as at the goal, seed {above_seed} + n), each run from q* + 1e-4 rad normal noise
  per joint at gain·dt = factor × 2/|λ_min(q*)|, factor {above_factors}, for {above_steps}
  steps without a stop at the goal;
- every rate is given as successes/runs with its Wilson 95 % interval;
- wall time of this run: {wall}.

## Verdicts

{found}

## At the goal

Near the goal A = -gain D Jᵀ J with D = diag(1/|w_i|²) (each module's entry twice) and J the
3 × 2n effector Jacobian: rank J stable modes that move the effector and 2n - rank J marginal
self-motions. The stable eigenvalues are those of gain · J D Jᵀ, a sum over the modules of
matrices each below the identity, so they lie in [-gain n, 0): the sampled loop is stable at
every goal configuration when gain·dt < 2/n, the planar limit. "Stable gain·dt" is
2/|λ_min| per configuration, the largest gain·dt that keeps that configuration stable as
sampled. The straight arm has rank J = 2 (every joint's effector velocity lies in the plane
normal to the arm), so it has only two stable modes, both at -gain n: it attains the bound.

{structure}

![structure](figures/{structure_png})

## Above the sampled limit: the limit is local

The limit above is a statement about one goal configuration: its sampled loop is stable when
gain·dt < 2/|λ_min| there, which gain·dt < 2/n ensures at every goal configuration. It says
nothing about a run above it. These runs start next to a goal configuration q* at gain·dt
above q*'s own limit (so also above 2/n): q* is unstable as sampled and the arm leaves it, its
effector swinging away from the goal; where the run ends is not decided by the limit. A run
"stayed" if it ends on the goal (within {tol:g} mm) within {stayed:g} deg (joint distance,
wrapped) of q*, is "on the goal elsewhere" if it ends on the goal farther from q*, and "off
the goal" otherwise; "own limit / gain·dt" of the end
configuration above 1 means the arm came to rest at a goal configuration that is stable at that
gain·dt. The self-motion manifold holds configurations whose own limit is larger than q*'s, and
the runs that end on the goal end on them: the sampled limit is local to a configuration, not a
guarantee for the run, in either direction.

{above}

## Singular sets

Each a constructed configuration. The roll-axis case: with pitch 90 deg the module's link lies
along its yaw axis, and a goal reached from the effector by a turn about the module's roll axis
(normal to both its joint axes) needs a rotation the module cannot make; both its joint errors
are 0 while its closing angle α is 30 deg. For one module that is an equilibrium of eq. 1 off
the goal (a saddle: one eigenvalue of A is positive), and the nudged start leaves it. In a
longer chain only that module is idle and the others carry the arm on. The goal exactly behind:
A does not exist there (NaN rows), while the law stays finite (it turns by π about the yaw axis,
the planar wrap) and reaches the goal.

{singular}

## Runs from random starts

Time to the goal is the simulated time (steps × dt) of the runs that reach it; travel is the
joint-space distance from the start to the end (wrapped per joint), path the length of the
joint path (the sum of |dq| over the steps), both in deg. For runs that stop away from the goal,
the slowest effector mode is the least negative of the 3 eigenvalues of A at the final
configuration whose eigenvectors move the effector most (the self-motions there drift by about
distance/reach). The last approach to the goal runs at the slowest effector mode of A at the
goal: its median over the sampled goal configurations (the table above) is {slow_small:.3g} /s at
n = {n_small} against {slow_large:.3g} /s at n = {n_large}, and it tends to 0 near the singular
sets (the straight arm and the workspace boundary, a link along its own yaw axis), so short
chains need far longer than the horizon on some goals.

{runs}

![success](figures/{success_png})

Why the runs that did not reach the goal stopped, read off A at the final configuration
("more time" is ln(distance / tol) over the slowest effector rate; for a run that settled off
the goal, how many modules see the goal on their effector ray (α < 0.06 deg), are idle with
α > 0 (closing axis on the roll axis) or see it behind):

{failures}

## MDC against DLS, the same problems

{dls}

## The laws pi, pid and boost

Each joint runs the law's filter on its own error (`pi`, `pid`: one and two states per joint,
so 4n and 6n states in all); `boost` lifts the weak directions of the 3 × 3 alignment matrix
S = (1/n) Σ_j u_j u_jᵀ, u_j = a_j × w_m / |w_m| (joint j's effector velocity per radian of its
error), with which p moves the effector near the goal as ė = gain n S (g − e). S's eigenvalues
lie in [0, 1] and add up to between 1 and 2 (each module adds 1 + (roll axis · ŵ)²); below
`floor` (0.5) boost lifts them to `floor`, so at the goal its effector modes are
−gain n max(σ_k, floor) (tested), never past −gain n: `default_dt` keeps it stable as sampled.
Same problems, horizon and stops as above:

{laws}

The largest sampled multiplier of each law's system matrix at `default_dt` over the random
exact goal configurations of the table "at the goal" (the marginal modes left out):

{multipliers}

## One run, n = {trajectory_n}

{trajectory}

![trajectory](figures/{trajectory_png})

![eigenvalues](figures/{eigenvalues_png})
"""


def run(out, quick=False):
    """At-goal structure, singular sets, runs and DLS; write ``OUT/spatial-results.md`` and
    ``OUT/figures/spatial*``; return the results."""
    out = Path(out)
    figures = out / 'figures'
    structure_ns = QUICK['structure_ns'] if quick else STRUCTURE_NS
    samples = QUICK['structure_samples'] if quick else STRUCTURE_SAMPLES
    run_ns = QUICK['run_ns'] if quick else RUN_NS
    trials = QUICK['trials'] if quick else TRIALS
    horizon_s = QUICK['horizon_s'] if quick else STOP['horizon_s']
    timings = {}
    progress = Progress('spatial: at the goal', len(structure_ns))
    began = time.perf_counter()
    structure = []
    for n in structure_ns:
        structure.append(at_goal(n, samples, seed=SEED + n))
        progress.step(note=f'n = {n}')
    timings['at the goal'] = time.perf_counter() - began
    began = time.perf_counter()
    singular = singular_sets(horizon_s)
    timings['singular sets'] = time.perf_counter() - began
    rng = np.random.default_rng(SEED)
    progress = Progress('spatial: runs', len(run_ns))
    began = time.perf_counter()
    rows, records, sets = [], {}, {}
    for n in run_ns:
        sets[n] = problems(n, trials, rng)

        def note(step, going, n=n):
            progress.bar.set_postfix_str(f'n = {n}, step {step}, {going} runs going')

        row, records[n] = runs_n(*sets[n], horizon_s, progress=note)
        rows.append(row)
        progress.step(note=f'n = {n}: {row["mdc_success"]:.0%} reached')
    timings['runs and DLS'] = time.perf_counter() - began
    progress = Progress('spatial: laws pi, pid, boost', len(run_ns))
    began = time.perf_counter()
    law_rows = []
    for n in run_ns:
        def note(step, going, n=n):
            progress.bar.set_postfix_str(f'n = {n}, step {step}, {going} runs going')

        law_rows += laws_n(*sets[n], horizon_s, progress=note)
        progress.step(note=f'n = {n}')
    multipliers = [law_goal_multipliers(n, samples, seed=SEED + n) for n in structure_ns]
    timings['laws'] = time.perf_counter() - began
    above_settings = QUICK['above_limit'] if quick else ABOVE_LIMIT
    progress = Progress('spatial: above the sampled limit', len(above_settings['ns']))
    began = time.perf_counter()
    above = []
    for n in above_settings['ns']:
        above += above_limit(n, above_settings['samples'], ABOVE_LIMIT_SEED + n,
                             above_settings['factors'], above_settings['steps'])
        progress.step(note=f'n = {n}')
    timings['above the limit'] = time.perf_counter() - began
    began = time.perf_counter()
    chain, starts, goals = sets[TRAJECTORY_N if TRAJECTORY_N in sets else max(sets)]
    shown = trajectory_run(chain, starts[0], goals[0], horizon_s)
    timings['figure run'] = time.perf_counter() - began
    batch = records[chain.n]
    trajectory_png, eigenvalues_png = _trajectory_figures(chain, shown, figures)
    trajectory = {
        'n': chain.n, 'dt_s': shown.dt, 'reason': shown.reason, 'time_s': float(shown.t[-1]),
        'steps': int(shown.steps), 'batch_reason': batch['reason'][0],
        'batch_steps': int(round(batch['mdc_time_s'][0] / shown.dt)),
        'max_abs_imag': float(np.nanmax(np.abs(shown.eigenvalues.imag))),
        'max_real': float(np.nanmax(shown.eigenvalues.real)),
        'min_real': float(np.nanmin(shown.eigenvalues.real)),
        'samples_with_positive_real': int(np.sum(np.nanmax(shown.eigenvalues.real, axis=-1)
                                                 > FAR_TOL * shown.gain)),
        'start_deg': degrees(starts[0]).tolist(), 'goal_mm': goals[0].tolist()}
    results = {
        'settings': {'quick': quick, 'seed': SEED, 'link_mm': LINK_MM,
                     'structure_ns': list(structure_ns), 'structure_samples': samples,
                     'run_ns': list(run_ns), 'trials': trials, **STOP, 'horizon_s': horizon_s,
                     'start_limit_deg': START_LIMIT_DEG, 'goal_clearance': GOAL_CLEARANCE,
                     'goal_tol': GOAL_TOL, 'far_tol': FAR_TOL, 'dls_damping_mm': DAMPING,
                     'dls_clamp_share_of_reach': CLAMP, 'stall_share_of_reach': STALL,
                     'dt': 'default_dt(n) = min(0.01, 1/(gain n)) s',
                     'laws': list(SPATIAL_LAWS), 'above_limit': above_settings,
                     'above_limit_seed': ABOVE_LIMIT_SEED},
        'structure': structure, 'singular': singular, 'runs': rows, 'records': records,
        'laws': law_rows, 'law_multipliers': multipliers, 'above_limit': above,
        'failure_kinds': failure_kinds(records), 'trajectory': trajectory,
        'timings_s': timings,
        'figures': {'trajectory_png': trajectory_png, 'eigenvalues_png': eigenvalues_png,
                    'success_png': _runs_figure(rows, figures),
                    'structure_png': _structure_figure(structure, figures)},
    }
    results['verdicts'] = verdicts(structure, rows, above, law_rows, multipliers)
    timings['total'] = sum(timings.values())
    write_csv(figures, 'spatial', csv_rows(structure, rows))
    write_json(figures, 'spatial', results)
    results['report'] = write_markdown(out, results)
    return results
