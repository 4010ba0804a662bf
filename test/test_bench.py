"""mdc-bench runs and writes well-formed output; timing thresholds live in the bench only."""

import json
import math
import signal
import subprocess
import sys

import numpy as np
import pytest

from mdc_ros.bench import cli, report
from mdc_ros.bench.harness import _event, python_module
from mdc_ros.bench.scenarios import SIM_TIME_SYSTEMS, Settings
from mdc_ros.launch.rosenv import free_domain, ros_env
from mdc_ros.nodes.common import watched_modules

TINY = {
    'realtime': [('baseline', 2), ('process', 2), ('process-global', 2), ('baseline-threads', 3),
                 ('threads', 3),
                 ('baseline-lockstep', 2), ('lockstep', 2), ('modules-physics-lockstep', 2)],
    'core': [3],
    'engine': [2],
    'startup': [2],
    'settings': Settings(warmup=0.5, window=1.5, ready_timeout=30.0),
    'core_seconds': 0.05,
}


def finite(value):
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def test_observed_modules_are_spread_over_the_chain():
    assert watched_modules(3) == [1, 2, 3]
    watched = watched_modules(128)
    assert watched[0] == 1 and watched[-1] == 128 and len(watched) == 4


def test_foreign_lines_on_the_observer_output_are_skipped():
    assert _event(b'[RTPS_TRANSPORT_SHM Error] Failed init_port fastrtps_port7413') is None
    assert _event(b'{truncated') is None
    assert _event(b'{"event": "start"}') == {'event': 'start'}


def test_targets_of_an_empty_run_are_not_measured():
    rows = report.evaluate_targets({'scenarios': [], 'core': []})
    assert len(rows) == len(report.TARGETS)
    assert all(row['holds'] is None and row['value'] is None for row in rows)


@pytest.mark.ros
@pytest.mark.timeout(150)
def test_a_plan_is_cut_to_the_systems_and_n_asked_for():
    full = cli.PLANS['full']
    both = cli.select(full, ['process', 'process-global'], [12, 24], window=4.0)
    assert both['realtime'] == [('process', 12), ('process-global', 12), ('process', 24),
                                ('process-global', 24)]
    assert both['settings'].window == 4.0 and both['core'] == [] and both['extend'] == {}
    only = cli.select(full, modules=[48])
    assert only['realtime'] and {n for _, n in only['realtime']} == {48}
    assert {s for s, _ in cli.select(full, ['threads'])['realtime']} == {'threads'}
    assert cli.select(full, window=3.0)['realtime'] == full['realtime']  # only the window
    for bad, match in (((['warp-drive'], None), 'unknown system'), ((None, [0]), 'positive'),
                       ((['threads'], [7]), None), ((None, [7]), 'nothing to run')):
        if match is None:  # a pair never planned is still run when both are given
            assert cli.select(full, *bad)['realtime'] == [('threads', 7)]
            continue
        with pytest.raises(ValueError, match=match):
            cli.select(full, *bad)
    result = subprocess.run([sys.executable, '-m', 'mdc_ros.bench.cli', '--systems', 'nope'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and 'unknown system(s) nope' in result.stderr
    assert 'pybullet' not in result.stdout + result.stderr  # no engine banner for a usage error


def test_a_tiny_bench_writes_well_formed_json_markdown_and_png(tmp_path):
    results = cli.run(TINY, tmp_path)
    document = json.loads((tmp_path / 'bench.json').read_text())
    assert document['scenarios'] == json.loads(json.dumps(results['scenarios']))
    assert {'machine', 'settings', 'scenarios', 'core', 'targets', 'concurrent_summary',
            'memory_floor', 'engine', 'wall_s', 'started', 'quick'} <= set(document)
    floors = document['memory_floor']
    assert set(floors) == {'python', 'idle_rclpy_node'}
    assert all(finite(v) and v > 0 for floor in floors.values() for v in floor.values())
    assert [(r['system'], r['n']) for r in document['scenarios']] == [
        tuple(entry) for entry in TINY['realtime']
    ]
    for record in document['scenarios']:
        where = f"{record['system']} n={record['n']}"
        assert 'error' not in record, f"{where}: {record['error']}"
        assert record['observed'] == watched_modules(record['n'])
        assert finite(record['window_s']) and record['window_s'] > 0.0, where
        rates = record['rate_hz']
        assert finite(rates['mean']) and finite(rates['min']), where
        assert sorted(map(int, rates['per_module'])) == record['observed'], where
        assert finite(record['state_rate_hz']), where
        assert all(finite(v) for v in record['cpu_percent'].values()), where
        assert all(finite(v) for v in record['rss_mb'].values()), where
        latency = record['latency_ms']
        for kind in ('publish', 'receive'):
            values = latency[kind].values()
            if record['system'] in SIM_TIME_SYSTEMS:  # sim-time stamps: no wall latency
                assert all(v is None for v in values), where
            else:
                assert all(finite(v) for v in values), where
        # every process of the run ended on SIGINT (none needed SIGTERM or SIGKILL, none
        # failed): a node with 0, mdc-launch with its documented 130, and -SIGINT for one that
        # was already finishing (the observer ends by itself after its result, and Python's
        # finalisation restores SIGINT's default action)
        assert set(record['exit_codes']) <= {0, 130, -2}, (where, record['exit_codes'])
    engine = document['engine']
    assert [(e['n'], e['substeps']) for e in engine] == [(2, 1), (2, 4)], engine
    assert all(finite(e['step_ms']) and e['step_ms'] > 0 for e in engine)
    tracking = document['engine_tracking']
    assert [(t['n'], t['substeps']) for t in tracking] == [(2, 1), (2, 4)], tracking
    for t in tracking:  # two links of 100 mm tracking eq. 1 closely: the arm reaches (0, 100)
        assert 0.0 <= t['gap_p50'] <= t['gap_p99'] < 1.0, t
        assert abs(t['distance_mm'] - t['eq1_distance_mm']) < 0.5, t
    # start and restart: every system came up, and module 2 (n // 2 + 1) was killed and
    # answered again, later than it was killed
    starts = document['startup']
    assert [r['system'] for r in starts] == ['baseline', 'process', 'threads'], starts
    for r in starts:
        assert 'error' not in r, r
        assert r['restarted'] == 2 and all(finite(r[k]) and r[k] > 0 for k in
                                           ('first_state_s', 'answered_s', 'restart_s')), r
        assert set(r['exit_codes']) <= {0, 130, -2, -9}, r  # -9: the baseline's killed echo
    [core] = document['core']
    assert core['n'] == 3 and all(finite(v) and v > 0 for v in core['per_s'].values())
    assert [row['target'] for row in document['targets']] == [t[0] for t in report.TARGETS]
    text = (tmp_path / 'bench.md').read_text()
    # the neighbour topology's information ages, as module 1 and module n report them
    [neighbour] = [r for r in document['scenarios'] if r['system'] == 'process']
    ages = neighbour['ages_ms']
    assert set(ages) == {'effector_at_1', 'goal_at_n'}, ages
    assert all(finite(v) and v >= 0.0 for age in ages.values() for v in age.values())
    [global_run] = [r for r in document['scenarios'] if r['system'] == 'process-global']
    assert global_run['ages_ms'] == {}  # no relay, no age
    for heading in ('## Targets', '## Process mode', '## Threads mode', '## Topology',
                    '## Lockstep', '## Core'):
        assert heading in text
    assert (tmp_path / 'bench.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


@pytest.mark.ros
@pytest.mark.timeout(60)
def test_a_killed_module_of_a_container_goes_silent_and_the_others_answer(tmp_path):
    env = ros_env(free_domain())
    n = 3
    shared = ['--ros-args', '-r', '__ns:=/mdc', '-p', f'n_modules:={n}',
              '-p', f'lengths:=[{",".join(["100.0"] * n)}]', '-p', 'mode:=realtime',
              '-p', 'topology:=global']  # the bare source publishes /joint_states only
    commands = [
        python_module('mdc_ros.bench.source', n),
        python_module('mdc_ros.nodes.container', *range(1, n + 1), *shared),
    ]
    log = open(tmp_path / 'log.txt', 'wb')
    procs = [subprocess.Popen(c, env=env, stdout=log, stderr=log) for c in commands]
    probe = subprocess.Popen(
        [sys.executable, '-c', KILL_PROBE], env=env, stdout=subprocess.PIPE, stderr=log, text=True,
    )
    try:
        out, _ = probe.communicate(timeout=45)
    finally:
        for proc in [probe, *procs]:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in [probe, *procs]:
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        log.close()
    assert probe.returncode == 0, (tmp_path / 'log.txt').read_text()[-3000:]
    counts = json.loads(out.strip().splitlines()[-1])
    assert counts['before']['2'] > 0 and counts['after']['2'] == 0
    assert counts['after']['1'] > 0 and counts['after']['3'] > 0


KILL_PROBE = """
import json, time
import rclpy
from sensor_msgs.msg import JointState
from std_msgs.msg import UInt32
rclpy.init()
node = rclpy.create_node('kill_probe', namespace='/mdc')
counts = {str(i): 0 for i in (1, 2, 3)}
for i in (1, 2, 3):
    node.create_subscription(JointState, f'module_{i}/command',
                             lambda m, i=i: counts.__setitem__(str(i), counts[str(i)] + 1), 10)
kill = node.create_publisher(UInt32, 'container/kill_module', 10)
def spin(seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
deadline = time.monotonic() + 30
while min(counts.values()) == 0 and time.monotonic() < deadline:
    spin(0.2)
while kill.get_subscription_count() == 0 and time.monotonic() < deadline:
    spin(0.1)
before = dict(counts)
kill.publish(UInt32(data=2))
spin(1.0)
counts.update({k: 0 for k in counts})
spin(1.5)
print(json.dumps({'before': before, 'after': counts}), flush=True)
node.destroy_node()
rclpy.try_shutdown()
"""


def test_the_path_comparison_against_eq_1_measures_what_it_says():
    from mdc_ros.bench.paths import compare, distance_to_polyline, eq1_path

    reference, seconds = eq1_path(6)
    assert seconds == pytest.approx(0.01 * (len(reference) - 1))
    t = 0.01 * np.arange(len(reference))
    assert compare(t, reference, reference) == (pytest.approx(0.0, abs=1e-9), 0.0, 0.0)
    # a path between eq. 1's steps is on it; one 2 mm beside it is 2 mm off
    middle = 0.5 * (reference[:-1] + reference[1:])
    assert distance_to_polyline(middle, reference).max() < 1e-9
    square = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    np.testing.assert_allclose(distance_to_polyline(np.array([[5.0, 2.0], [12.0, 5.0]]), square),
                               [2.0, 2.0])
    # standing still for three states first: the clock starts at the first motion
    held = np.vstack([reference[:1]] * 3 + [reference[1:]])
    same, off, start = compare(0.01 * np.arange(len(held)), held, reference)
    assert (same, off, start) == (pytest.approx(0.0, abs=1e-9), 0.0, pytest.approx(0.02))
