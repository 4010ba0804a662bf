"""``mdc-analysis nullspace``: joint limits and obstacle clearance through the self-motion.

Seeded problems (``draw``): ``LINK_MM`` modules at n = ``NS``; a goal at a uniform bearing and a
uniform ``GOAL_SHARE`` of the reach; a start uniform within the limits (+-``LIMIT_DEG`` per
joint); 0-3 circles (count uniform), each centred uniformly in the disc of ``OBSTACLE_SPAN`` of
the reach, radius uniform in ``RADIUS_SHARE`` of the reach, redrawn (up to ``TRIES`` times,
else left out) while it covers the base or comes within ``GOAL_MARGIN_MM`` of the goal, or while
the start arm touches it. A tuning set (seed ``TUNING_SEED``) picks the secondary gain and the
centralised step; the report set (seed ``REPORT_SEED``) is reported.

Each report problem runs five ways from the same start (``VARIANTS``): the paper's law without
limits; saturated at the limits; plus the decentralised secondary term (``core.secondary``,
link i's own clearance gradient); the same with the exact gradient (two more relayed sums); and
the centralised gradient projection (``baselines.gradient_projection``). A run succeeds when its
effector comes within ``TOL_MM`` of the goal within ``HORIZON_S`` (MDC, at ``default_dt``) or
``MAX_ITERATIONS`` (centralised). ``run`` writes ``OUT/nullspace.md``,
``OUT/figures/nullspace.json`` and the figure ``OUT/figures/nullspace.png``.
"""

import itertools
from dataclasses import replace
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from ..core import Chain, default_dt
from ..core.secondary import (
    NEEDS,
    Secondary,
    check_problem,
    command_matrix,
    link_clearance,
    simulate_secondary,
)
from .baselines import gradient_projection
from .common import (
    Progress,
    draw_arm,
    markdown_table,
    save_figure,
    template,
    wilson_interval,
    write_json,
)
from .compare import LINK_MM
from .eigen_structure import random_goals

NS = (6, 12, 24)
LIMIT_DEG = 150.0
GOAL_SHARE = (0.2, 0.8)
OBSTACLE_SPAN = 0.8
RADIUS_SHARE = (0.04, 0.1)
GOAL_MARGIN_MM = 50.0
TRIES = 100
INFLUENCE_MM = 100.0
"""The obstacles' influence distance D: one module."""
REPORT_SEED, TUNING_SEED = 34, 3401
REPORT_PROBLEMS, TUNING_PROBLEMS = 12, 4
"""Problems per n: the default run takes about 4 min of CPU on this 2-core machine (245 s)."""
HORIZON_S = 100.0
TOL_MM = 1e-3
MAX_ITERATIONS = 1000
K_NULL = (0.5, 2.0)
"""The secondary gains the tuning set chooses from, 1/s (the paper's gain is 1/s)."""
GP_STEPS = (0.05, 0.2)
"""The centralised null-space steps the tuning set chooses from, rad per iteration."""
CENTRING = 1.0
"""The centring weight of the eigen-structure's second case and of the figure's third panel."""
EIGEN_PROBLEMS = 3
"""Report problems per n (n = 6, 12) whose settled goal configuration is linearised."""
EIGEN_HORIZON_S = 400.0
MARGINAL = 1e-6
"""|Re lambda| below this (1/s) counts as marginal."""

QUICK = {'ns': (6,), 'report': 3, 'tuning': 2, 'horizon_s': 10.0, 'k_null': (1.0,),
         'gp_steps': (0.05,), 'eigen': 2, 'eigen_horizon_s': 30.0, 'starts': 3}

VARIANTS = ('p', 'p, saturated', 'p + secondary', 'p + secondary, relayed', 'centralised GP')
LIMITS = np.radians([-LIMIT_DEG, LIMIT_DEG])


def distribution():
    """How the study draws a problem, in words."""
    return (f'{LINK_MM:g} mm modules; goal at a uniform bearing, {GOAL_SHARE[0]:g}-'
            f'{GOAL_SHARE[1]:g} of the reach; start uniform in +-{LIMIT_DEG:g} deg per joint; '
            f'0-3 circles (uniform count), centre uniform in the disc of {OBSTACLE_SPAN:g} of '
            f'the reach, radius {RADIUS_SHARE[0]:g}-{RADIUS_SHARE[1]:g} of the reach, none over '
            f'the base, within {GOAL_MARGIN_MM:g} mm of the goal or touching the start arm')


def draw(n, count, rng):
    """``count`` problems with n modules: ``(chain, goals (count, 2), starts (count, n),
    obstacles (count, 3, 3) NaN-padded)``."""
    chain = Chain([LINK_MM] * n)
    goals = random_goals(rng, chain, count, GOAL_SHARE)
    starts = rng.uniform(*LIMITS, (count, n))
    obstacles = np.full((count, 3, 3), np.nan)
    for k in range(count):
        placed = 0
        for _ in range(rng.integers(0, 4)):
            for _ in range(TRIES):
                radius = rng.uniform(*RADIUS_SHARE) * chain.reach
                bearing, spread = rng.uniform(-np.pi, np.pi), np.sqrt(rng.uniform())
                centre = OBSTACLE_SPAN * chain.reach * spread * np.array([np.sin(bearing),
                                                                          np.cos(bearing)])
                circle = np.array([[*centre, radius]])
                rule = Secondary(limits=LIMITS, obstacles=circle)
                if (check_problem(chain, starts[k], goals[k], rule, GOAL_MARGIN_MM) is None
                        and link_clearance(chain, starts[k], circle)[0].min() > 0.0):
                    obstacles[k, placed] = circle[0]
                    placed += 1
                    break
    return chain, goals, starts, obstacles


def rules(k_null):
    """The secondary settings of the MDC variants, by name (``p + secondary`` at ``k_null``)."""
    limited = Secondary(limits=LIMITS, k_null=0.0, influence=INFLUENCE_MM)
    return {'p': Secondary(k_null=0.0), 'p, saturated': limited,
            'p + secondary': replace(limited, k_null=k_null),
            'p + secondary, relayed': replace(limited, k_null=k_null, relayed=True)}


def run_mdc(chain, goals, starts, obstacles, names, k_null, horizon_s, progress=None):
    """The MDC variants ``names`` on every problem, in one batch: ``{name: rows}``."""
    dt = default_dt(chain.n)
    count = len(goals)
    table = rules(k_null)
    batches = {}
    for name in names:
        rule = replace(table[name], obstacles=obstacles)
        batches[name] = simulate_secondary(
            chain, starts, goals, dt=dt, secondary=rule, tol=TOL_MM,
            max_steps=int(round(horizon_s / dt)), reference_limits=LIMITS)
        if progress is not None:
            progress.step(count, f'n = {chain.n}, {name}')
    return {name: [{'reached': bool(run.converged[k]), 'time': float(run.time_to_goal[k]),
                    'min_clearance': float(run.min_clearance[k]),
                    'contacts': int(run.contacts[k]), 'violations': int(run.violations[k]),
                    'final': run.theta[k]}
                   for k in range(count)] for name, run in batches.items()}


def run_gp(chain, goals, starts, obstacles, step, progress=None):
    """The centralised gradient projection on every problem: its rows."""
    rows = []
    for goal, start, circles in zip(goals, starts, obstacles, strict=True):
        rule = Secondary(limits=LIMITS, obstacles=circles[~np.isnan(circles[:, 0])],
                         influence=INFLUENCE_MM)
        result = gradient_projection(chain, start, goal, secondary=rule, step=step, tol=TOL_MM,
                                     max_iterations=MAX_ITERATIONS)
        rows.append({'reached': result.converged, 'time': float(result.iterations),
                     'min_clearance': result.min_clearance, 'contacts': result.contacts,
                     'violations': result.violations, 'final': result.theta})
        if progress is not None:
            progress.step(1, f'n = {chain.n}, centralised GP')
    return rows


def score(rows):
    """The tuning score: reached without a contact, then fewer contacts."""
    return (sum(r['reached'] and not r['contacts'] for r in rows),
            -sum(r['contacts'] for r in rows))


def tune(ns, count, horizon_s, k_choices, gp_choices, progress):
    """The secondary gain and the centralised step with the best ``score`` over every n."""
    rng = np.random.default_rng(TUNING_SEED)
    problems = {n: draw(n, count, rng) for n in ns}
    totals = {}
    for k_null in k_choices:
        rows = [r for n in ns for r in run_mdc(*problems[n], ['p + secondary'], k_null,
                                              horizon_s, progress)['p + secondary']]
        totals[('k_null', k_null)] = score(rows)
    for step in gp_choices:
        rows = [r for n in ns for r in run_gp(*problems[n], step, progress)]
        totals[('gp_step', step)] = score(rows)
    best = {kind: max((key for key in totals if key[0] == kind), key=lambda key: totals[key])[1]
            for kind in ('k_null', 'gp_step')}
    return best, {f'{kind} {value:g}': list(total) for (kind, value), total in totals.items()}


def counted(rows, test):
    """``[hits, trials, low, high]`` of ``test`` over ``rows`` (Wilson 95 %)."""
    hits = sum(bool(test(r)) for r in rows)
    return [hits, len(rows), *wilson_interval(hits, len(rows))]


def summary(rows, obstacle_rows):
    """One variant's numbers over ``rows`` (every problem) and ``obstacle_rows`` (those with
    an obstacle)."""
    clear = [r['min_clearance'] for r in obstacle_rows]
    times = [r['time'] for r in rows if r['reached']]
    return {'reached': counted(rows, lambda r: r['reached']),
            'reached_clean': counted(rows, lambda r: r['reached'] and not r['contacts']),
            'touched': counted(obstacle_rows, lambda r: r['contacts']) if obstacle_rows else None,
            'contacts': sum(r['contacts'] for r in rows),
            'median_min_clearance_mm': float(np.median(clear)) if clear else None,
            'min_clearance_mm': float(np.min(clear)) if clear else None,
            'violations': sum(r['violations'] for r in rows),
            'runs_violating': sum(bool(r['violations']) for r in rows),
            'median_time': float(np.median(times)) if times else None}


def eigen(ns, count, k_null, horizon_s, progress):
    """The settled goal configurations of the first ``count`` report problems per n, linearised
    (finite differences of the command field): marginal modes and the slowest stable rate,
    without and with the centring term."""
    rng = np.random.default_rng(REPORT_SEED)
    rows = []
    for n in ns:
        chain, goals, starts, obstacles = draw(n, count, rng)
        dt = 0.5 / n
        for centring in (0.0, CENTRING):
            rule = replace(rules(k_null)['p + secondary'], obstacles=obstacles,
                           centring=centring)
            run = simulate_secondary(chain, starts, goals, dt=dt, secondary=rule,
                                     stop_at_goal=False, settle_speed=1e-9,
                                     max_steps=int(round(horizon_s / dt)))
            for k in range(count):
                if run.distance[k] > 1e-6:
                    rows.append({'n': n, 'centring': centring, 'at_goal': False})
                    continue
                here = replace(rule, obstacles=obstacles[k])
                full = np.linalg.eigvals(command_matrix(chain, run.theta[k], goals[k], 1.0,
                                                        here))
                plain = np.linalg.eigvals(command_matrix(chain, run.theta[k], goals[k], 1.0,
                                                         replace(here, k_null=0.0)))
                values = full.real
                slow = np.sort(values)[-(n - 2):]
                rows.append({'n': n, 'centring': centring, 'at_goal': True,
                             'fastest': float(np.abs(full).max()),
                             'plain_fastest': float(np.abs(plain).max()),
                             'sampled_dt': sampled_limit(full),
                             'plain_sampled_dt': sampled_limit(plain),
                             'marginal': int(np.sum(np.abs(values) < MARGINAL)),
                             'unstable': int(np.sum(values >= MARGINAL)),
                             'slowest_stable_rate': float(-np.max(slow[slow < -MARGINAL]))
                             if np.any(slow < -MARGINAL) else None,
                             'settled': bool(run.reason[k] != 'horizon')})
            progress.step(count, f'eigen n = {n}, centring {centring:g}')
    return rows


def sampled_limit(values):
    """The largest dt (s) at which Euler steps of a loop with eigenvalues ``values`` (1/s)
    stay stable, ``|1 + dt lambda| < 1`` for each stable one: ``min -2 Re lambda / |lambda|^2``
    (the marginal ones are left out: they stay on the unit circle at any dt)."""
    stable = values[values.real < -MARGINAL]
    return float(np.min(-2.0 * stable.real / np.abs(stable) ** 2)) if stable.size else None


def spread(finals):
    """Median pairwise joint-space distance (rad) between final configurations."""
    pairs = [np.linalg.norm(a - b) for a, b in itertools.combinations(finals, 2)]
    return float(np.median(pairs))


def figure(out, k_null, starts_count, horizon_s, report):
    """Same goal from many starts (three rules), and one arm's path around obstacles."""
    rng = np.random.default_rng(REPORT_SEED + 1)
    chain = Chain([LINK_MM] * 12)
    goal = np.array([500.0, 400.0])
    starts = rng.uniform(*LIMITS, (starts_count, 12))
    panels = {'p (no limits)': Secondary(k_null=0.0),
              'p + secondary': rules(k_null)['p + secondary'],
              f'p + secondary, centring {CENTRING:g}': replace(rules(k_null)['p + secondary'],
                                                                centring=CENTRING)}
    fig, axes = plt.subplots(1, 4, figsize=(17, 4.6))
    spreads = {}
    for ax, (title, rule) in zip(axes, panels.items(), strict=False):
        run = simulate_secondary(chain, starts, goal, secondary=rule, stop_at_goal=False,
                                 dt=0.04, settle_speed=1e-6, max_steps=int(horizon_s / 0.04))
        for k, theta in enumerate(run.theta):
            draw_arm(ax, chain, theta, goal if k == 0 else None, lw=0.8, alpha=0.7)
        spreads[title] = spread(run.theta)
        ax.set_title(f'{title}\nspread {spreads[title]:.2f} rad, worst |theta| '
                     f'{np.degrees(np.abs(run.theta).max()):.0f} deg')
    path = report['path_example']
    ax = axes[3]
    if path is not None:
        chain = Chain([LINK_MM] * path['n'])
        for x, y, r in path['obstacles']:
            ax.add_patch(plt.Circle((x, y), r, color='tab:red', alpha=0.3))
        samples = np.asarray(path['path'])
        for k, theta in enumerate(samples[::max(1, len(samples) // 8)]):
            draw_arm(ax, chain, theta, path['goal'] if k == 0 else None, lw=0.8,
                     color=plt.cm.viridis(k / 8), alpha=0.8)
        ax.set_title(f'n = {path["n"]}, {path["variant"]}: path (dark to light),\nmin '
                     f'clearance {path["min_clearance"]:.0f} mm; p alone: '
                     f'{path["plain_contacts"]} contact(s)')
    else:
        ax.axis('off')
        ax.text(0.5, 0.5, 'no report problem where plain p touched\nan obstacle and the '
                'secondary term did not', ha='center', va='center', transform=ax.transAxes)
    name = save_figure(fig, Path(out) / 'figures', 'nullspace')
    return name, spreads


def path_example(table, k_null):
    """The first report problem with an obstacle that plain p touched and p + secondary did not
    (else the relayed variant), reaching the goal: its recorded path; None if there is none."""
    for variant, (n, (problems, rows)) in itertools.product(
            ('p + secondary', 'p + secondary, relayed'), table.items()):
        chain, goals, starts, obstacles = problems
        for k in range(len(goals)):
            if (rows['p'][k]['contacts'] and not rows[variant][k]['contacts']
                    and rows[variant][k]['reached']):
                rule = replace(rules(k_null)[variant], obstacles=obstacles[k])
                dt = default_dt(n)
                run = simulate_secondary(chain, starts[k], goals[k], dt=dt, secondary=rule,
                                         tol=TOL_MM, max_steps=int(HORIZON_S / dt),
                                         record_every=20)
                circles = obstacles[k][~np.isnan(obstacles[k][:, 0])]
                return {'n': n, 'problem': k, 'goal': goals[k], 'obstacles': circles,
                        'variant': variant,
                        'path': run.path[:, 0], 'min_clearance': float(run.min_clearance[0]),
                        'plain_contacts': rows['p'][k]['contacts']}
    return None


def cell(c):
    """``[hits, trials, low, high]`` as ``31/40 (62-88 %)``."""
    if c is None:
        return '-'
    return (f'{c[0]}/{c[1]} ({np.floor(100 * c[2] + 1e-9):.0f}-'
            f'{np.ceil(100 * c[3] - 1e-9):.0f} %)')


def number(value, digits=3):
    return '-' if value is None else f'{value:.{digits}g}'


def markdown(results):
    """The results tables with their Source lines."""
    s = results['settings']
    command = 'mdc-analysis nullspace --out docs' + (' --quick' if s['quick'] else '')
    head = ['n', 'variant', 'reached', 'reached, no contact', 'runs touching (of those with '
            'obstacles)', 'contacts', 'median / min clearance, mm', 'limit violations (runs)',
            'median time to goal']
    rows = []
    for n, by_variant in results['summary'].items():
        for name, v in by_variant.items():
            unit = 'it' if name == 'centralised GP' else 's'
            rows.append([n, name, cell(v['reached']), cell(v['reached_clean']),
                         cell(v['touched']), v['contacts'],
                         f"{number(v['median_min_clearance_mm'])} / "
                         f"{number(v['min_clearance_mm'])}",
                         f"{v['violations']} ({v['runs_violating']})",
                         f"{number(v['median_time'])} {unit}" if v['median_time'] else '-'])
    text = [markdown_table(head, rows, fmt=str), '',
            f'Source: `{command}` (`docs/figures/nullspace.json`; {s["distribution"]}; '
            f'{s["report_problems"]} report problems per n, seed {REPORT_SEED}; k_null '
            f'{s["k_null"]:g} 1/s and the centralised step {s["gp_step"]:g} rad per iteration '
            f'from {s["tuning_problems"]} tuning problems per n, seed {TUNING_SEED}; reached: '
            f'within {TOL_MM:g} mm in {s["horizon_s"]:g} s at default_dt (MDC) or '
            f'{MAX_ITERATIONS} iterations (centralised, time in iterations); limit violations '
            f'against +-{LIMIT_DEG:g} deg, samples; 95 % Wilson intervals).', '']
    head = ['n', 'centring c', 'at the goal', 'marginal modes (median, max)', 'unstable',
            'slowest stable rate, 1/s (median)', 'predicted k_null c / h']
    rows = []
    for n in s['eigen_ns']:
        for centring in (0.0, CENTRING):
            mine = [r for r in results['eigen'] if r['n'] == n and r['centring'] == centring]
            at = [r for r in mine if r['at_goal']]
            rates = [r['slowest_stable_rate'] for r in at if r['slowest_stable_rate']]
            marginal = [r['marginal'] for r in at]
            rows.append([n, f'{centring:g}', f'{len(at)}/{len(mine)}',
                         f'{np.median(marginal):g}, {max(marginal)} (n - 2 = {n - 2})'
                         if at else '-', sum(r['unstable'] for r in at),
                         number(float(np.median(rates))) if rates else '-',
                         number(s['k_null'] * centring / np.radians(LIMIT_DEG))])
    text += [markdown_table(head, rows, fmt=str), '',
             f'Source: `{command}` (the first {s["eigen_problems"]} report problems per n, run '
             f'with p + secondary past the goal until settled or {s["eigen_horizon_s"]:g} s at '
             f'dt = 0.5/n; the command field differentiated numerically there; marginal: |Re '
             f'lambda| < {MARGINAL:g} 1/s).', '']
    head = ['n', 'centring c', 'fastest abs(lambda), 1/s: eq. 1 / with the term (median, max)',
            'sampled-loop dt limit, s: eq. 1 / with the term (median, min)',
            'abs(lambda) <= n gain (the delay-aware gain assumes it)']
    rows = []
    for n in s['eigen_ns']:
        for centring in (0.0, CENTRING):
            at = [r for r in results['eigen'] if r['n'] == n and r['centring'] == centring
                  and r['at_goal'] and 'fastest' in r]
            if not at:
                continue
            fastest = [r['fastest'] for r in at]
            plain = [r['plain_fastest'] for r in at]
            limit = [r['sampled_dt'] for r in at if r['sampled_dt']]
            plain_limit = [r['plain_sampled_dt'] for r in at if r['plain_sampled_dt']]
            rows.append([n, f'{centring:g}',
                         f'{number(np.median(plain))}, {number(max(plain))} / '
                         f'{number(np.median(fastest))}, {number(max(fastest))}',
                         f'{number(np.median(plain_limit))}, {number(min(plain_limit))} / '
                         f'{number(np.median(limit))}, {number(min(limit))}',
                         f'{sum(f <= n * (1 + 1e-9) for f in fastest)} of {len(at)}'])
    text += [markdown_table(head, rows, fmt=str), '',
             f'Source: `{command}` (the configurations of the table above, gain 1 1/s, k_null '
             f'{s["k_null"]:g} 1/s; eq. 1: the same configuration with k_null 0; the limit at '
             'gain r and k_null scaled together is this one over r).', '']
    head = ['rule (n = 12, one goal, many starts)', 'median pairwise distance of the finals, rad']
    text += [markdown_table(head, [[k, f'{v:.3g}'] for k, v in results['spread'].items()],
                            fmt=str), '',
             f'Source: `{command}` ({s["starts"]} starts uniform in +-{LIMIT_DEG:g} deg, goal '
             '(500, 400) mm; figures/nullspace.png).', '']
    return '\n'.join(text)


def run(out, quick=False):
    """The study: tuning, the report set, the eigen-structure and the figure."""
    ns = QUICK['ns'] if quick else NS
    report_count = QUICK['report'] if quick else REPORT_PROBLEMS
    tuning_count = QUICK['tuning'] if quick else TUNING_PROBLEMS
    horizon_s = QUICK['horizon_s'] if quick else HORIZON_S
    k_choices = QUICK['k_null'] if quick else K_NULL
    gp_choices = QUICK['gp_steps'] if quick else GP_STEPS
    eigen_count = QUICK['eigen'] if quick else EIGEN_PROBLEMS
    eigen_horizon = QUICK['eigen_horizon_s'] if quick else EIGEN_HORIZON_S
    starts = QUICK['starts'] if quick else 12
    eigen_ns = tuple(n for n in ns if n <= 12)
    total = (len(ns) * tuning_count * (len(k_choices) + len(gp_choices))
             + len(ns) * report_count * len(VARIANTS) + 2 * eigen_count * len(eigen_ns))
    progress = Progress('nullspace: problem runs', total)
    best, tuning = tune(ns, tuning_count, horizon_s, k_choices, gp_choices, progress)
    rng = np.random.default_rng(REPORT_SEED)
    table, results_summary, per_problem = {}, {}, []
    for n in ns:
        problems = draw(n, report_count, rng)
        rows = run_mdc(*problems, VARIANTS[:-1], best['k_null'], horizon_s, progress)
        rows['centralised GP'] = run_gp(*problems, best['gp_step'], progress)
        table[n] = (problems, rows)
        with_obstacles = [k for k in range(report_count) if not np.all(np.isnan(problems[3][k]))]
        results_summary[str(n)] = {name: summary(rows[name], [rows[name][k]
                                                               for k in with_obstacles])
                                   for name in VARIANTS}
        per_problem += [{'n': n, 'problem': k, 'obstacles': int(np.sum(~np.isnan(
            problems[3][k][:, 0]))), **{name: {key: value for key, value in rows[name][k].items()
                                               if key != 'final'} for name in VARIANTS}}
            for k in range(report_count)]
    eigen_rows = eigen(eigen_ns, eigen_count, best['k_null'], eigen_horizon, progress)
    example = path_example(table, best['k_null'])
    name, spreads = figure(out, best['k_null'], starts, 200.0 if not quick else 20.0,
                           {'path_example': example})
    results = {
        'settings': {'quick': quick, 'ns': list(ns), 'report_problems': report_count,
                     'tuning_problems': tuning_count, 'horizon_s': horizon_s,
                     'distribution': distribution(), 'k_null': best['k_null'],
                     'gp_step': best['gp_step'], 'tuning_scores': tuning,
                     'eigen_ns': list(eigen_ns), 'eigen_problems': eigen_count,
                     'eigen_horizon_s': eigen_horizon, 'starts': starts,
                     'influence_mm': INFLUENCE_MM, 'limit_deg': LIMIT_DEG},
        'summary': results_summary, 'eigen': eigen_rows, 'spread': spreads, 'figure': name,
        'rows': per_problem,
    }
    write_json(Path(out) / 'figures', 'nullspace', results)
    results['markdown'] = write_markdown(out, results)
    return results


def overlap(first, second):
    """Whether two ``[hits, trials, low, high]`` intervals overlap."""
    return first[2] <= second[3] and second[2] <= first[3]


def findings(results):
    """The findings, in words, from the numbers."""
    lines = []
    for n, v in results['summary'].items():
        mine, central = v['p + secondary'], v['centralised GP']
        plain = v['p']
        said = [f'n = {n}: p + secondary reached {cell(mine["reached"])}, the centralised '
                f'projection {cell(central["reached"])} ('
                + ('intervals overlap' if overlap(mine['reached'], central['reached'])
                   else 'intervals apart') + ')']
        if mine['touched'] and central['touched']:
            said.append(f'runs touching an obstacle {cell(mine["touched"])} against '
                        f'{cell(central["touched"])} ('
                        + ('overlap' if overlap(mine['touched'], central['touched'])
                           else 'apart') + f'), p alone {cell(plain["touched"])}')
        said.append(f'plain p turned past +-{LIMIT_DEG:g} deg in {plain["runs_violating"]} of '
                    f'{plain["reached"][1]} runs; every limited run had '
                    f'{max(v[k]["violations"] for k in VARIANTS[1:])} violations')
        said.append(f'saturation alone reached {cell(v["p, saturated"]["reached"])} against the '
                    f'unlimited {cell(plain["reached"])}')
        lines.append('- ' + '; '.join(said) + '.')
    for centring in (0.0, CENTRING):
        at = [r for r in results['eigen'] if r['centring'] == centring and r['at_goal']]
        if at:
            marginal = [r['marginal'] for r in at]
            lines.append(f'- Eigen-structure, centring {centring:g}: at {len(at)} settled goal '
                         f'configurations the median number of marginal modes is '
                         f'{np.median(marginal):g} (of n - 2 = '
                         f'{", ".join(str(n - 2) for n in results["settings"]["eigen_ns"])}).')
    rated = [r for r in results['eigen'] if r['at_goal'] and 'fastest' in r]
    if rated:
        ratio = [r['fastest'] / r['plain_fastest'] for r in rated]
        held = sum(r['fastest'] <= r['n'] * (1 + 1e-9) for r in rated)
        same = max(abs(v - 1.0) for v in ratio) < 1e-3
        verdict = ("the fast modes are the effector's, which the term leaves alone: the "
                   'sampled-loop limit and the bound the delay-aware gain rests on stay those of '
                   'eq. 1 there' if same else
                   'the term changes the fast modes: the sampled-loop limit and the delay-aware '
                   "gain's bound must be taken from the table above, not from eq. 1")
        lines.append(f'- Rates at the goal: the fastest |lambda| with the term is '
                     f"{min(ratio):.4g} to {max(ratio):.4g} times eq. 1's at the same "
                     f'configuration, and within n gain at {held} of {len(rated)}: {verdict}.')
    return '\n'.join(lines)


def needs_table(command):
    """The what-each-module-must-know table with its Source line."""
    return (markdown_table(['module i needs', 'from'], NEEDS, fmt=str)
            + f'\n\nSource: `mdc_ros/core/secondary.py` (its NEEDS; page by `{command}`).')


def write_markdown(out, results):
    """Render ``OUT/nullspace.md`` from ``results`` (``run``'s, or its saved JSON); return the
    text."""
    command = 'mdc-analysis nullspace --out docs' + (' --quick' if results['settings']['quick']
                                                      else '')
    text = template('nullspace.md').format(
        needs=needs_table(command), results=markdown(results), figure=results['figure'],
        starts=results['settings']['starts'], findings=findings(results),
        scope=('**This page is the `--quick` run** (n = 6, a handful of problems): its intervals '
               'are too wide to judge anything; the default run was not made yet.'
               if results['settings']['quick'] else
               'The default run: see the settings in each Source line.'))
    (Path(out) / 'nullspace.md').write_text(text)
    return text
