"""The ROS-free protocol core, driven by scripted event sequences and a fake clock.

No DDS, no sleeps: every scenario of docs/reliability.md is a list of events (answers, ticks,
states, summaries, faults, restarts) at chosen times, and the test reads the decisions.
"""

import ast
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mdc_ros.protocol import (
    ALL_BRAKED,
    REACHED,
    RUNNING,
    SETTLED_FOR,
    UNREACHABLE,
    RunVerdict,
    Summary,
)
from mdc_ros.protocol.clock import ns, seconds
from mdc_ros.protocol.report import Window
from mdc_ros.protocol.verdict import Fault, Hold, Pending, Resolve

ROOT = Path(__file__).resolve().parents[1]
N, TIMEOUT = 4, 0.25


# the run's verdict -------------------------------------------------------------------------------
def summary(key, now, live=N, reachable=True, settled=False):
    return Summary(key, live=live, reachable=reachable, settled=settled, arrived=ns(now))


def decide_over(verdict, start, end, feed=None, step=0.05, **kwargs):
    """Decide every ``step`` s from ``start`` to ``end`` (s, told to the verdict in ns),
    ``feed(now)`` first; the decisions."""
    out = []
    now = start
    while now <= end + 1e-9:
        if feed:
            feed(now)
        out.append((now, verdict.decide(ns(now), **kwargs)))
        now = round(now + step, 9)
    return out


def test_reached_counts_after_the_last_fault_and_its_grace_only():
    verdict = RunVerdict(TIMEOUT)
    verdict.on_state(10, at_goal=False)
    verdict.apply(Fault(ns(1.0)), latest_key=10)
    verdict.on_state(9, at_goal=True)  # a state from before the fault, delivered late
    assert verdict.reached is None
    verdict.on_state(11, at_goal=True)
    assert verdict.decide(ns(1.2)).verdict == RUNNING  # the watchdog's grace
    assert verdict.decide(ns(1.0 + 2 * TIMEOUT)).verdict == REACHED


def test_the_physics_restart_of_issue_11_is_never_called_unreachable():
    # replayed from the failed run: after the physics restart the monitor said live 0/4,
    # settled, unreachable, while the modules were joining the new physics
    verdict = RunVerdict(TIMEOUT)
    verdict.on_state(500, at_goal=False)
    verdict.apply(Fault(0), latest_key=500)
    verdict.apply(Hold('physics', Pending.QUEUED))
    verdict.apply(Resolve('physics', ns(2.0)))  # (the launcher holds it until the new one steps)
    verdict.on_physics_restart(first_key=501)
    for name in ('module_1', 'module_2', 'module_3', 'module_4'):
        verdict.apply(Hold(name, Pending.JOINING_PHYSICS))

    def monitor(now):  # an all-braked, settled, unreachable analysis, over and over
        verdict.on_summary(summary(501 + int(now * 10), now, live=0, reachable=False,
                                   settled=True))

    joining = decide_over(verdict, 2.0, 8.0, monitor)
    assert {d.verdict for _, d in joining} == {RUNNING}
    assert all(d.pending for _, d in joining)
    # the modules rejoin one by one; then the arm reaches the goal
    for k, name in enumerate(('module_1', 'module_2', 'module_3', 'module_4')):
        verdict.apply(Resolve(name, ns(8.0 + k)))
    verdict.on_summary(summary(700, 11.5))
    verdict.on_state(701, at_goal=True)
    assert verdict.decide(ns(11.6)).verdict == REACHED


def test_no_verdict_from_an_analysis_older_than_the_last_physics_restart():
    verdict = RunVerdict(TIMEOUT)
    verdict.on_physics_restart(first_key=1000)
    verdict.on_summary(summary(990, 5.0, live=2, reachable=False, settled=True))
    decisions = decide_over(verdict, 5.0, 5.0 + 3 * seconds(SETTLED_FOR))
    assert {d.verdict for _, d in decisions} == {RUNNING}
    verdict.on_state(995, at_goal=True)  # the old physics' last states, delivered late
    assert verdict.reached is None


def test_no_verdict_from_an_analysis_that_arrived_before_a_restart_was_resolved():
    verdict = RunVerdict(TIMEOUT)
    verdict.apply(Hold('module_2', Pending.RESTARTED))
    verdict.on_summary(summary(50, 1.0, live=3, reachable=False, settled=True))
    verdict.apply(Resolve('module_2', ns(1.5)))
    decisions = decide_over(verdict, 1.5, 1.5 + 3 * seconds(SETTLED_FOR), step=0.1)
    assert {d.verdict for _, d in decisions} == {RUNNING}  # the summary is too old anyway
    verdict2 = RunVerdict(TIMEOUT, summary_max_age=ns(100.0))  # even when age alone would allow it
    verdict2.apply(Hold('module_2', Pending.RESTARTED))
    verdict2.on_summary(summary(50, 1.0, live=3, reachable=False, settled=True))
    verdict2.apply(Resolve('module_2', ns(1.5)))
    assert {d.verdict for _, d in decide_over(verdict2, 1.5, 6.0)} == {RUNNING}


def test_unreachable_after_settling_for_settled_for_with_nothing_pending():
    verdict = RunVerdict(TIMEOUT)
    key = iter(range(100, 10_000))
    decisions = decide_over(verdict, 0.0, 3.0, lambda now: verdict.on_summary(
        summary(next(key), now, live=3, reachable=False, settled=True)))
    first = next(t for t, d in decisions if d.verdict == UNREACHABLE)
    assert first == pytest.approx(seconds(SETTLED_FOR))


def test_a_dead_monitor_supports_no_verdict_but_an_observed_goal_still_counts():
    verdict = RunVerdict(TIMEOUT)
    verdict.on_summary(summary(100, 0.0, live=3, reachable=False, settled=True))
    decisions = decide_over(verdict, 0.0, 10.0)  # the monitor died: no summary after t = 0
    assert {d.verdict for _, d in decisions} == {RUNNING}
    verdict.on_state(200, at_goal=True)
    assert verdict.decide(ns(10.1)).verdict == REACHED


def test_every_module_dead_is_its_own_fault_state_not_settled():
    verdict = RunVerdict(TIMEOUT)
    verdict.apply(Fault(0), latest_key=10)
    key = iter(range(11, 10_000))
    decisions = decide_over(verdict, 0.0, 4.0, lambda now: verdict.on_summary(
        summary(next(key), now, live=0, reachable=False, settled=False)))
    done = [(t, d) for t, d in decisions if d.verdict != RUNNING]
    assert done[0][1].verdict == ALL_BRAKED
    assert done[0][0] == pytest.approx(2 * TIMEOUT + seconds(SETTLED_FOR), abs=0.06)


def test_nothing_is_called_while_a_restart_is_pending_or_faults_are_to_come():
    verdict = RunVerdict(TIMEOUT)
    verdict.on_state(5, at_goal=True)
    assert verdict.decide(ns(1.0), faults_to_come=1).verdict == RUNNING
    verdict.apply(Hold('module_3', Pending.QUEUED))
    assert verdict.decide(ns(1.0)).pending == ('restart queued: module_3',)
    verdict.apply(Resolve('module_3', ns(1.0)))
    assert verdict.decide(ns(1.0)).verdict == REACHED


def test_a_new_goal_forgets_the_old_one_being_reached():
    verdict = RunVerdict(TIMEOUT)
    verdict.on_state(5, at_goal=True)
    verdict.on_goal()
    assert verdict.decide(ns(1.0)).verdict == RUNNING


# ROS-free ----------------------------------------------------------------------------------------
FORBIDDEN = ('rclpy', 'pybullet', 'rosidl', 'sensor_msgs', 'std_msgs', 'geometry_msgs',
             'diagnostic_msgs', 'visualization_msgs', 'builtin_interfaces', 'rcl_interfaces')


@pytest.mark.parametrize('package', ['core', 'protocol', 'interface'])
def test_core_protocol_and_interface_import_neither_ros_nor_pybullet(package):
    paths = sorted((ROOT / 'mdc_ros' / package).rglob('*.py'))
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ''] if isinstance(node, ast.ImportFrom) else [])
            bad = [name for name in names if name.split('.')[0] in FORBIDDEN]
            assert not bad, f'{path.relative_to(ROOT)} imports {bad}'
    modules = ', '.join('.'.join(p.relative_to(ROOT).with_suffix('').parts)
                        .removesuffix('.__init__') for p in paths)
    code = (f'import sys, {modules}; '
            f'bad = sorted(m for m in sys.modules if m.split(".")[0] in {FORBIDDEN!r}); '
            'print(bad); sys.exit(1 if bad else 0)')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            cwd=ROOT, timeout=60)
    assert result.returncode == 0, f'importing mdc_ros.{package} loads {result.stdout}'


def test_a_report_window_keeps_the_last_samples_and_their_percentiles():
    window = Window(2, 5)
    assert len(window) == 0 and not window
    for k in range(12):  # 12 samples into 5 rows: the last 5 count
        window.append((k, 100 * k))
    assert len(window) == 5
    kept = np.array([(k, 100 * k) for k in range(7, 12)])
    assert np.array_equal(window.percentiles([50, 99]), np.percentile(kept, [50, 99], axis=0))
