"""Bad input at startup: a configuration the runtime refuses (non-zero exit, the reason on stderr,
nothing started), and a goal that starts exactly on a joint (that module holds and says so).
"""

import re

import numpy as np
import pytest
from fault_helpers import log_events
from ros_helpers import Launch, free_domain_id

from mdc_ros.core import Chain
from mdc_ros.launch import main as launch_main

N = 4
CHAIN = Chain([100.0] * N)
TOL = 0.05


@pytest.mark.parametrize(
    ('args', 'reason'),
    [
        (['--modules', '0'], 'n_modules must be in [1, 128], got 0'),
        (['--modules', '-2'], 'n_modules must be in [1, 128], got -2'),
        (['--modules', '4', '--lengths', '100', '-5', '100', '100'],
         'lengths must have entries in [1e-09, 1e+09], got [100.0, -5.0, 100.0, 100.0]'),
        (['--modules', '3', '--lengths', '100', '0', '100'],
         'lengths must have entries in [1e-09, 1e+09], got [100.0, 0.0, 100.0]'),
        (['--modules', '4', '--lengths', '100', '100'],
         'lengths must have n_modules = 4 entries, got 2: [100.0, 100.0]'),
        (['--gain', '0'], 'gain must be in [1e-06, 1000], got 0.0'),
        (['--gain', '-1'], 'gain must be in [1e-06, 1000], got -1.0'),
        (['--dt', '0'], 'dt must be in [0.0001, 1], got 0.0'),
        (['--dt', '-0.01'], 'dt must be in [0.0001, 1], got -0.01'),
        (['--kill-module', '5', '--at', '1'], '--kill-module must be in 1..3, got [5]'),
        (['--kill-module', '1'], 'every --kill-module needs its --at time'),
        # a goal no module can close (core.reach.goal_refusal), refused before any node starts
        (['--goal', '0', '0'], 'goal refused: goal (0, 0) is at the base: module 1 has no view '
                               'of it'),
        (['--goal', '1e-8', '0'], 'goal refused: goal (1e-08, 0) is at the base'),
        (['--goal', '500', '0'], 'goal refused: goal (500, 0) is beyond the reach of the live '
                                 'joints: 500 from (0, 0), outside the workspace: annulus around '
                                 '(0, 0), radii [0, 300]'),
        (['--modules', '2', '--lengths', '300', '100', '--goal', '0', '150'],
         'goal refused: goal (0, 150) is beyond the reach of the live joints: 150 from (0, 0), '
         'outside the workspace: annulus around (0, 0), radii [200, 400]'),
        (['--dof-per-module', '2', '--goal', '0', '0', '0'],
         'goal refused: goal (0, 0, 0) is at the base'),
        (['--joint-limits', '10', '-10'], 'joint_limits of every joint: lower '
                                          '0.17453292519943295 must be below upper '
                                          '-0.17453292519943295'),
        (['--joint-limits', '-30', '30', '--initial', '0', '45', '0'],
         'initial joint 2 = 0.7853981633974483 rad is outside its joint_limits '
         '[-0.5235987755982988, 0.5235987755982988]'),
        (['--joint-limits', '-30', '30', '10'], 'joint_limits must have 2 entries (every '
                                                'joint) or 2 per joint, 2 * 3 = 6, got 3'),
        (['--obstacles', '150', '50', '0'], 'obstacle 1 (150, 50, 0): it must be finite with a '
                                            'radius r > 0'),
        (['--obstacles', '150', '50', '-5'], 'obstacle 1 (150, 50, -5): it must be finite'),
        (['--obstacles', '150', '50', 'nan'], 'obstacles must have entries in [-1e+09, 1e+09]'),
        (['--obstacles', '150', '50'], 'obstacles must have 3 entries per circle (x, y, r), '
                                       'got 2'),
        (['--obstacles', '10', '10', '30'], 'obstacles refused: obstacle (10, 10, 30) covers '
                                            'the base'),
        (['--obstacles', '0', '110', '20'], 'obstacles refused: obstacle (0, 110, 20) covers '
                                            'the goal (0, 100)'),
        (['--obstacles', '0', '260', '20'], 'obstacles refused: obstacle (0, 260, 20) touches '
                                            'the arm (link 3)'),
        (['--dof-per-module', '2', '--goal', '0', '100', '50', '--obstacles', '150', '50', '20'],
         'obstacles are circles in the plane: the planar arm (dof_per_module 1) only'),
        (['--k-null', '-1'], 'k_null must be in [0, 1000], got -1.0'),
    ],
)
def test_the_launcher_refuses_a_bad_configuration_before_starting_anything(args, reason,
                                                                         tmp_path, capsys):
    logs = tmp_path / 'logs'
    assert launch_main(['--log-dir', str(logs), *args]) == 2
    assert f'mdc-launch: bad configuration: {reason}' in capsys.readouterr().err
    assert not logs.exists()  # nothing was started


@pytest.mark.ros
def test_a_goal_on_a_joint_makes_that_module_hold_and_say_so(tmp_path):
    # the goal exactly on joint 3 of the starting arm: module_3 has no view, modules 1 and 2 see
    # goal and effector ahead alike, module 4 sees the goal behind it and turns
    start = np.radians([-1.0, 0.0, 0.0, 0.0])
    joint = CHAIN.points(start)[2]
    launch = Launch(tmp_path, free_domain_id(), '--modules', N, '--gain', 2.0, '--tolerance',
                    TOL, '--goal', *map(repr, joint.tolist()), '--duration', 80, '--quiet')
    try:
        code = launch.wait(110)
    finally:
        launch.stop()
    [(_, level, text)] = log_events(launch.log_dir / 'module_3.log', r'lies on joint_3')
    assert level == 'WARN'
    assert text == (f'goal ({joint[0]:g}, {joint[1]:g}) lies on joint_3: module_3 has no view of '
                    'it and holds (command 0)')
    assert code == 0, launch.stderr()[-3000:]  # and once the arm moved, the goal was reached
    assert 'mdc-launch: goal reached' in launch.stdout()
    assert not re.search(r'mdc-launch: \S+ \(pid \d+\)', launch.stderr())  # nobody died
