"""The spatial arm on the distributed runtime (``mdc-launch --dof-per-module 2``).

Lockstep must be the spatial core's eq. 1 (``core.spatial.simulate``) to 1e-6 rad, with the
joints held that the physics' log says it braked (``fault_helpers.replay``, as for the planar
runs); a killed module is braked with both of its joints and the others reach the goal; the
monitor analyses the 2n x 2n A (2(n - 1) modes once a module is braked); what the spatial arm
does not run yet is refused at start-up, by name.
"""

import re

import numpy as np
import pytest
from fault_helpers import brakes, kills, read_record, replay
from ros_helpers import launch_to_end

from mdc_ros.core.spatial import SpatialChain
from mdc_ros.nodes import params

pytestmark = pytest.mark.ros

DT = 0.01


def launch_and_wait(tmp_path, *args, timeout=150):
    return launch_to_end(tmp_path, '--dof-per-module', 2, '--record', tmp_path / 'run.csv',
                         '--quiet', *args, timeout=timeout)


def test_lockstep_spatial_run_equals_the_spatial_core(tmp_path):
    goal = np.array([0.0, 100.0, 100.0])
    launch, code = launch_and_wait(tmp_path, '--goal', *goal)
    out = launch.stdout()
    assert code == 0, launch.stderr()[-3000:]
    assert 'goal reached (lockstep, 3 spatial modules, law p' in out
    t, q, eigs = read_record(tmp_path / 'run.csv', 3)
    assert q.shape[1] == 6
    chain = SpatialChain([100.0] * 3)
    steps = np.round(t / DT).astype(int)
    q0 = np.radians([-1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert np.array_equal(q[0], q0)
    exact = replay(chain, goal, 1.0, DT, q0, int(steps.max()), launch.log_dir / 'physics.log')
    deviation = max(np.max(np.abs(q[r] - exact[s])) for r, s in enumerate(steps))
    print(f'spatial lockstep: {steps.max()} steps, max |ros - core| {deviation:.3g} rad')
    assert deviation <= 1e-6
    assert np.ptp(q[:, 1::2]) > 0.5  # the pitches move: the run leaves the plane
    assert np.all(eigs[eigs > 0] == 6)  # the monitor's /mdc/eigs: 2n modes
    final = re.search(r'final eigenvalues \(1/s\): (.*)', out)[1]
    assert final.count('stable-real') == 3 and final.count('marginal-real') == 3


def test_a_killed_spatial_module_holds_both_joints_and_the_rest_reach_the_goal(tmp_path):
    n, killed, at = 3, 2, 1.0
    goal = np.array([50.0, 100.0, 100.0])
    launch, code = launch_and_wait(tmp_path, '--goal', *goal, '--kill-module', killed, '--at',
                                   at, '--duration', 100)
    out, err = launch.stdout(), launch.stderr()
    assert code == 0, err[-3000:]
    assert 'faults: 1 (1 scripted kills, 0 other exits), 1 survived' in out
    assert f'locked joints: joint_{killed}_yaw,joint_{killed}_pitch' in out
    [(_, _, t_kill, kill_epoch)] = kills(err)
    [(_, _, step)] = [b for b in brakes(launch.log_dir / 'physics.log')
                      if b[1] == killed and b[0] >= kill_epoch]
    t, q, eigs = read_record(tmp_path / 'run.csv', n)
    steps = np.round(t / DT).astype(int)
    assert step * DT >= t_kill - 1e-9
    held = q[steps >= step][:, 2 * killed - 2:2 * killed]
    assert np.ptp(held, axis=0).max() == 0.0  # both joints held from the brake on
    exact = replay(SpatialChain([100.0] * n), goal, 1.0, DT, q[0], int(steps.max()),
                   launch.log_dir / 'physics.log')
    deviation = max(np.max(np.abs(q[r] - exact[s])) for r, s in enumerate(steps))
    print(f'module_{killed} killed at t={t_kill} s, braked at state {step}; max |ros - core '
          f'with the logged brakes| {deviation:.3g} rad')
    assert deviation <= 1e-6
    analysed = eigs[(steps >= step) & (eigs > 0)]
    assert analysed.size and analysed[-1] == 2 * (n - 1)


@pytest.mark.parametrize('values, match', [
    ({'topology': 'neighbour'}, 'runs in topology global'),
    ({'topology': 'global', 'law': 'pi'}, 'runs law p'),
    ({'topology': 'global', 'initial': [0.0] * 3}, r'initial must have 2 n_modules = 6'),
    ({'topology': 'global', 'goal': [1.0, 2.0, 3.0, 4.0]}, r'goal must be \(x, y\) or'),
])
def test_what_the_spatial_arm_does_not_run_is_refused_by_name(values, match):
    config = {**params.defaults(), 'dof_per_module': 2, 'initial': [0.0] * 6, **values}
    with pytest.raises(params.ConfigError, match=match):
        params.check(config)


def test_the_launcher_picks_the_global_topology_and_says_why_it_refuses(tmp_path):
    launch, code = launch_to_end(tmp_path, '--dof-per-module', 2, '--topology', 'neighbour',
                                 timeout=30)
    assert code == params.EXIT_BAD_CONFIG
    assert 'runs in topology global' in launch.stderr()
