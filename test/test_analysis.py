"""Every ``mdc-analysis`` subcommand end to end at quick settings, checked for its science.

Each subcommand runs once per session (module-scoped fixtures) into a temporary directory; the
tests read the returned dicts and check the files they name.
"""

import json

import numpy as np
import pytest

from mdc_ros.analysis import (
    cli,
    compare,
    eigen_structure,
    equilibria,
    profile,
    report,
    solution_curve,
    trajectories,
)


@pytest.fixture(scope='module')
def out(tmp_path_factory):
    return tmp_path_factory.mktemp('analysis') / 'figures'


def _run(module, out):
    return module.run(out, quick=True)


@pytest.fixture(scope='module')
def results(out):
    return {
        'equilibria': _run(equilibria, out),
        'trajectories': _run(trajectories, out),
        'profile': _run(profile, out),
        'solution-curve': _run(solution_curve, out),
        'eigen-structure': _run(eigen_structure, out),
        'compare': _run(compare, out),
    }


def _files_exist(out, result, name):
    for figure in result['figures'].values():
        assert (out / figure).stat().st_size > 10_000, figure
    saved = json.loads((out / f'{name}.json').read_text())
    assert saved['settings']['quick'] is True


def test_equilibria_counts_and_classes(results, out):
    r = results['equilibria']
    _files_exist(out, r, 'equilibria')
    for row in r['counts']:
        n = row['n']
        assert row['torus_candidates'] == 2**n
        in_box = 3**n if row['goal_bearing_deg'] == 0 else 2 * 3 ** (n - 1)
        assert row['box_candidates'] == in_box
        assert row['torus_unstable_equilibria'] <= row['torus_line'] < 2**n
    # The paper's 3x3 square: 9 box points for each two-module goal on the +y axis.
    assert all(g['box']['collinear_candidates'] == 9 for g in r['two_module'].values())
    # Goal (0, 150): the straight arm is a true saddle with eigenvalues 0.225 and -2.225 /s.
    (straight,) = [p for p in r['two_module']['150']['points']
                   if np.allclose(p['theta_deg'], 0.0)]
    assert straight['kind'] == 'line' and straight['type'] == 'saddle'
    np.testing.assert_allclose(np.real(straight['eigenvalues']), [0.225, -2.225], atol=1e-3)
    # Both two-module goal solutions are stable.
    assert all(s['type'] == 'stable' for g in r['two_module'].values() for s in g['solutions'])
    sweep = r['bearing_sweep']
    assert sweep['max_sin_theta1_minus_bearing'] < 1e-9 and sweep['classification_invariant']
    assert r['three_module']['100']['box']['collinear_candidates'] == 27


def test_trajectories_reach_goals_and_find_the_critical_lines(results, out):
    r = results['trajectories']
    _files_exist(out, r, 'trajectories')
    for goal in r['goals'].values():
        assert goal['all_converged'] and goal['all_final_real_stable']
    critical = r['critical_lines']
    assert critical['reach_neither'] > 0
    # The starts that reach neither solution have link 2 pointing straight down ...
    assert critical['neither_median_abs_link2_offset_from_down_deg'] < 1e-6
    # ... and most end at the folded arm, points 2 / 8.
    assert critical['neither_end_within_2deg_of_folded'] >= 0.7 * critical['reach_neither']
    assert sum(critical['reach_solution']) + critical['reach_neither'] == critical['starts']
    assert r['periodic']['share_same_after_360_theta1'] >= 0.95


def test_profiles(results, out):
    r = results['profile']
    _files_exist(out, r, 'profile')
    two, three = r['two_module'], r['three_module']
    assert two['reason'] == three['reason'] == 'converged'
    assert three['steps'] == 807
    np.testing.assert_allclose(np.real(two['final_eigenvalues']), [-0.5, -1.5], atol=1e-3)
    assert three['final_stable_effector_modes'] == 2 and three['final_marginal_modes'] == 1
    assert three['share_steps_complex'] > 0.0  # the approach oscillates, the goal is reached


def test_solution_curve_tangency(results, out):
    r = results['solution-curve']
    _files_exist(out, r, 'solution_curve')
    for goal in ('100', '150'):
        tangency = r[goal]['tangency']
        assert tangency['share_tangent'] >= 0.98
        assert tangency['max_effector_motion_of_marginal_mode'] < 1e-9
        assert tangency['median_relative_miss_along_marginal'] < 1e-2
        assert tangency['median_relative_miss_along_random'] > 0.1
        assert r[goal]['push']['share_of_push_undone'] < 0.05
        assert r[goal]['settling']['distinct_final_configurations_1deg'] > 1
    # l = 100 mm and |goal| = 100 mm: the goal set is straight lines on the torus.
    assert r['100']['straight_lines']['share_samples_on_lines_ABC'] == 1.0


def test_eigen_structure_two_effector_modes_at_the_goal(results, out):
    r = results['eigen-structure']
    _files_exist(out, r, 'eigen_structure')
    by_n = {row['n']: row for row in r['at_goal']}
    for n in range(3, 7):
        row = by_n[n]
        assert row['moving_min_max'] == (2, 2)
        assert row['marginal_min_max'] == (n - 2, n - 2)
        assert row['share_exactly_2_stable_moving_and_n_minus_2_marginal'] == 1.0
        assert row['unstable_max'] == 0 and row['oscillatory_max'] == 0
        assert row['most_negative_eigenvalue'] >= -n - 1e-9
        assert row['marginal_eigenvalue_max'] < 1e-12
        assert row['effector_matrix_error_max'] < 1e-12
    approach = {row['n']: row for row in r['approach']}
    assert approach[6]['runs_ever_complex_or_positive_and_converged'] > 0


def test_compare_rows(results, out):
    r = results['compare']
    _files_exist(out, r, 'compare')
    methods = {row['method'] for row in r['rows']}
    assert methods == {'MDC', 'MDC dt=1/n', 'CCD', 'Jacobian transpose', 'DLS', 'FABRIK'}
    for row in r['rows']:
        if row['n'] == 2 and row['variant'] == 'locked':
            # One joint left: a generic goal is out of reach for every method.
            assert row['success_rate'] == 0.0
        if row['variant'] == 'free' and row['method'] in ('MDC', 'DLS', 'FABRIK'):
            assert row['success_rate'] == 1.0
    # Same law, larger period: MDC at dt = 1/n needs fewer steps than at dt = 0.01 s.
    free2 = {row['method']: row for row in r['rows'] if row['n'] == 2 and row['variant'] == 'free'}
    assert free2['MDC dt=1/n']['median_iterations'] < free2['MDC']['median_iterations']


def test_report_table(results, tmp_path):
    written = report.run(tmp_path, quick=True, results=results)
    verdicts = {claim['claim']: claim['verdict'] for claim in written['claims']}
    allowed = {report.HOLDS, report.CAVEAT, report.FAILS, report.UNTESTED}
    assert set(verdicts.values()) <= allowed and len(verdicts) == len(report.CLAIMS)
    assert verdicts['u = 3^n unstable equilibrium points for all n'] == report.FAILS
    assert verdicts['The marginal eigenvector is tangent to the solution curve'] == report.HOLDS
    text = (tmp_path / 'paper-reproduction.md').read_text()
    assert text.count('| **') == len(report.CLAIMS)
    for claim in written['claims']:
        assert claim['number'] in text


def test_cli_runs_a_subcommand(tmp_path, capsys):
    assert cli.main(['profile', '--out', str(tmp_path), '--quick']) == 0
    assert (tmp_path / 'profile.json').exists()
    assert (tmp_path / 'profile_three_module.png').exists()
    assert 'profile' in capsys.readouterr().out
    with pytest.raises(SystemExit):
        cli.main(['no-such-subcommand', '--out', str(tmp_path)])


def test_laws_tunes_compares_and_judges_every_law(tmp_path):
    from mdc_ros.analysis import laws

    r = laws.run(tmp_path, quick=True)
    figures = tmp_path / 'figures'
    for figure in r['figures'].values():
        assert (figures / figure).stat().st_size > 10_000, figure
    assert json.loads((figures / 'laws.json').read_text())['settings']['quick'] is True
    text = (tmp_path / 'laws.md').read_text()
    assert 'quick settings: not the real numbers' in text and '![trajectory]' in text
    # one pick per law, by the stated rule: the demo kept first, then success
    picked = [t for t in r['tuning'] if t['picked']]
    assert [t['law'] for t in picked] == list(laws.LAWS)
    for t in picked:
        rivals = [u for u in r['tuning'] if u['law'] == t['law']]
        if any(u['keeps_demo'] for u in rivals):
            assert t['keeps_demo']
            assert t['success'] == max(u['success'] for u in rivals if u['keeps_demo'])
    # every method on every n and variant, on the same problems
    methods = {(row['n'], row['variant']): set() for row in r['rows']}
    for row in r['rows']:
        methods[(row['n'], row['variant'])].add(row['method'])
    assert all(m == set(laws.LAWS) | set(laws.SOLVERS) for m in methods.values())
    # the structure at the goal: p and boost keep "2 effector modes, n - 2 marginal"
    for row in r['structure']:
        if row['law'] in ('p', 'boost'):
            assert row['moving'] == [2] and row['marginal'] == [row['n'] - 2]
            assert row['defective'] == [0]
        else:
            assert row['marginal'] == [2 * (row['n'] - 2)]
            assert row['defective'] == [row['n'] - 2]
    verdicts = {v['claim'].split(' ')[0]: v['verdict'] for v in r['verdicts']}
    assert verdicts['p:'] == 'survives' and verdicts['pi:'] == 'changes'
    # the second report set: every law read at every horizon, its misses accounted for
    for row in (x for x in r['second'] if x['method'] in laws.LAWS):
        by = row['reached_by']
        assert by == sorted(by) and row['reached'] == by[1] <= row['trials']
        assert row['misses'] == row['trials'] - by[1]
        assert row['misses_reached_later'] == by[-1] - by[1]
        assert row['misses_reached_later'] + row['misses_still_closing_in'] + row[
            'misses_settled'] <= row['misses']
        assert len(r['first_times_s'][f'{row["n"]} {row["method"]}']) == by[-1]
    assert {x['method'] for x in r['near']} == set(laws.LAWS) | set(laws.SOLVERS)
    for x in r['rows'] + r['second'] + r['near'] + r['robustness']:
        assert 0 <= x['reached'] <= x['within_1mm'] <= x['trials']
    assert '95 % CI' in text and 'laws_horizon.png' in text


def test_the_runtime_defaults_are_the_laws_the_published_tuning_picked():
    # docs/laws.md comes from `mdc-analysis laws --out docs`; what it tuned is what runs
    from pathlib import Path

    from mdc_ros.core.laws import LAWS, Law

    saved = json.loads((Path(__file__).parents[1] / 'docs' / 'figures' / 'laws.json')
                       .read_text())
    assert saved['settings']['quick'] is False
    assert saved['law_parameters'] == {name: Law(name).parameters() for name in LAWS}


def test_wilson_interval_has_the_textbook_values_and_the_rate_text_shows_it():
    from mdc_ros.analysis.common import rate_text, wilson_interval

    # closed form (Wilson 1927, z = 1.959964): 5/10 -> 0.2366-0.7634, 0/10 -> 0-0.2775
    assert np.allclose(wilson_interval(5, 10), (0.236593, 0.763407), atol=1e-6)
    assert np.allclose(wilson_interval(0, 10), (0.0, 0.277533), atol=1e-6)
    assert np.allclose(wilson_interval(26, 40), (0.495059, 0.778655), atol=1e-6)
    low, high = wilson_interval(110, 200)
    assert low < 0.55 < high and 0.13 < high - low < 0.14  # 200 problems: about +-7 %
    assert rate_text(26, 40) == '65 % (26/40, 95 % CI 49-78 %)'
    assert rate_text(40, 40) == '100 % (40/40, 95 % CI 91-100 %)'
    with pytest.raises(ValueError, match='successes'):
        wilson_interval(3, 2)


def test_the_share_reached_by_each_horizon_is_read_off_one_long_run():
    from mdc_ros.analysis import laws
    from mdc_ros.core.laws import Law

    # a run that gets there on the horizon's own step counts (100 steps of 0.01 s = 1 s)
    assert laws.reached_within([5, 120, np.inf, 100], 0.01, (0.5, 1.0, 2.0)).tolist() == [1, 2, 3]
    chain, goals, starts, _ = compare.problems(4, 8, np.random.default_rng(3))
    limits = (2.0, 6.0, 12.0)
    for name in ('p', 'boost'):
        run, first, distance, _ = laws.long_run(Law(name), chain, starts, goals, limits)
        by = laws.reached_within(first, run.dt, limits)
        assert np.all(np.diff(by) >= 0) and by[-1] == run.converged.sum()
        for k, limit in enumerate(limits):  # the same count as a run cut at that horizon
            short = laws.run_law(Law(name), chain, starts, goals, record=False, seconds=limit)
            assert short.converged.sum() == by[k]
            sample = int(round(limit / limits[0]))
            assert np.allclose(distance[sample], short.distance)
    assert by[0] < by[1] < by[2]  # boost: each horizon counts more of these problems
