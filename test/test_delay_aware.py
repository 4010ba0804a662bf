"""The delay-aware law on the running system: with every module holding its relay values 20 ms
(``relay_hold``, fault injection: a slow bus), the paper's law at gain 30 swings away from the
goal, and the default law, which bounds each module's gain by the age of its own view
(``delay_margin``, core.delay.delay_safe_gain), reaches it.

The arm: six 50 mm modules stretched towards (20, 290) mm, where the fast effector mode is about
-5.8 gain (the aligned case the bound is made for). With 20 ms a hop the far end of each view is
about 100 ms (10 periods) old; the hop model (core.delay.entry_delays) puts the paper's law past
its limit from about gain 19 there, the row-wise model from 3.4, and the aware modules command
with about 1.2 /s.
"""

import numpy as np
import pytest
from fault_helpers import read_record
from ros_helpers import launch_to_end

from mdc_ros.core import Chain

pytestmark = pytest.mark.ros

N, GOAL = 6, (20.0, 290.0)
ARM = ('--modules', N, '--lengths', *[50.0] * N, '--goal', *GOAL, '--mode', 'realtime',
       '--gain', 30, '--quiet')


START = float(np.linalg.norm(Chain([50.0] * N).effector(np.radians([-1.0] + [0.0] * (N - 1)))
                             - np.array(GOAL)))
"""The effector's distance to the goal at the default start (-1 deg at the base), mm."""


def params_file(tmp_path, margin):
    path = tmp_path / f'hold-{margin}.yaml'
    path.write_text('/**:\n  ros__parameters:\n'
                    f'    delay_margin: {margin}\n    relay_hold: 0.02\n')
    return path


def distances(tmp_path, name):
    t, theta, _ = read_record(tmp_path / name, N)
    return t, np.linalg.norm(Chain([50.0] * N).effector(theta) - np.array(GOAL), axis=-1)


def test_a_slow_bus_makes_the_papers_law_swing_and_the_delay_aware_one_converge(tmp_path):
    unaware, code = launch_to_end(
        tmp_path, *ARM, '--params-file', params_file(tmp_path, 0.0), '--keep-running',
        '--duration', 15, '--record', tmp_path / 'unaware.csv', timeout=90)
    assert 'fault injection: each relay value held 0.02 s' in unaware.log('module_3')
    t, distance = distances(tmp_path, 'unaware.csv')
    start = START  # not distance[0]: in realtime the physics does not wait for the launcher's
    # recorder, whose first state can come after the arm moved (seen: 46.7 mm instead of 27.1)
    # on the servo plant (docs/design-decisions.md) it swings out to 4.7-5.8 times its start
    # distance and goes on swinging: its median distance over the last 5 s was 3.0-3.1 times
    # the start in the runs measured (a single closest approach came to within 1.6 mm)
    assert distance[t > t[0] + 1.0].max() > 3.0 * start  # it swings away
    assert np.median(distance[t > t[-1] - 5.0]) > 2.0 * start  # and stays away

    aware, code = launch_to_end(
        tmp_path, *ARM, '--params-file', params_file(tmp_path, 0.5), '--tolerance', 0.2,
        '--duration', 80, '--record', tmp_path / 'aware.csv', timeout=150)
    assert code == 0, aware.stdout()[-3000:] + aware.stderr()[-2000:]
    assert 'mdc-launch: goal reached' in aware.stdout()
    t, distance = distances(tmp_path, 'aware.csv')
    assert distance.max() <= 1.5 * START  # no swing on the way
