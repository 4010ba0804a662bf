"""The module laws on the distributed runtime: lockstep equals the core, a kill is handled.

``mdc-launch --law pid`` in lockstep must be the core's Euler step of the PID law
(``core.laws``) to 1e-6 rad, with the joints held that the physics' log says it braked (a slow
module on a loaded machine included: its law still runs on every state it answers, see
``fault_helpers.replay``); so must ``--law boost`` in the neighbour topology, whose modules
relay the chain's alignment sum, one process per module or all in one container. Under every
law a killed module is braked once and for good, the others go on, and the monitor analyses the
reduced augmented system.
"""

import re

import numpy as np
import pytest
from fault_helpers import brakes, kills, read_record, replay
from ros_helpers import launch_to_end

from mdc_ros.core import Chain, simulate
from mdc_ros.core.laws import Law
from mdc_ros.core.reach import reachable_with_locked

pytestmark = pytest.mark.ros

DT = 0.01


def launch_and_wait(tmp_path, *args, timeout=150):
    return launch_to_end(tmp_path, '--record', tmp_path / 'run.csv', '--quiet', *args,
                         timeout=timeout)


def test_lockstep_pid_equals_the_cores_pid(tmp_path):
    chain, goal, theta0 = Chain([100.0] * 3), np.array([0.0, 100.0]), np.radians([-1.0, 0, 0])
    # command_timeout 2 s: a module descheduled for a while is waited for, not braked
    launch, code = launch_and_wait(tmp_path, '--law', 'pid', '--command-timeout', 2.0,
                                   '--duration', 120)
    out = launch.stdout()
    assert code == 0, launch.stderr()[-3000:]
    assert f'law {Law("pid").describe()}' in out
    t, theta, eigs = read_record(tmp_path / 'run.csv', 3)
    steps = np.round(t / DT).astype(int)
    exact = replay(chain, goal, 1.0, DT, theta0, int(steps.max()), launch.log_dir / 'physics.log',
                   law='pid')
    deviation = max(np.max(np.abs(theta[r] - exact[s])) for r, s in enumerate(steps))
    print(f'lockstep pid: max |theta_ros - theta_core| over {len(steps)} steps: '
          f'{deviation:.3g} rad')
    assert deviation <= 1e-6
    if not brakes(launch.log_dir / 'physics.log'):  # then it is simulate itself
        core = simulate(chain, theta0, goal, 1.0, DT, law='pid', record_eigs=False,
                        max_steps=20000)
        assert core.converged and core.steps <= steps.max()
        assert f'steps {core.steps}, ' in out  # the state the launcher saw reach the goal
    # the monitor analysed the augmented system: 3 n modes (angles, integrals, filters)
    assert eigs.max() == 9 and np.all(eigs[eigs > 0] == 9)


@pytest.mark.parametrize('isolation', ['process', 'threads'])
def test_lockstep_boost_in_the_neighbour_topology_equals_the_cores_boost(isolation, tmp_path):
    chain, goal, theta0 = Chain([100.0] * 3), np.array([0.0, 100.0]), np.radians([-1.0, 0, 0])
    launch, code = launch_and_wait(tmp_path, '--law', 'boost', '--topology', 'neighbour',
                                   '--isolation', isolation, '--command-timeout', 2.0,
                                   '--duration', 120)
    out = launch.stdout()
    assert code == 0, launch.stderr()[-3000:]
    assert 'mdc-launch: goal reached (lockstep, 3 modules, law boost' in out
    t, theta, _ = read_record(tmp_path / 'run.csv', 3)
    steps = np.round(t / DT).astype(int)
    exact = replay(chain, goal, 1.0, DT, theta0, int(steps.max()), launch.log_dir / 'physics.log',
                   law='boost')
    deviation = max(np.max(np.abs(theta[r] - exact[s])) for r, s in enumerate(steps))
    print(f'lockstep boost, neighbour, {isolation}: max |theta_ros - theta_core| over '
          f'{len(steps)} steps: {deviation:.3g} rad')
    assert deviation <= 1e-6
    core = simulate(chain, theta0, goal, 1.0, DT, law='boost', record_eigs=False)
    p = simulate(chain, theta0, goal, 1.0, DT, record_eigs=False)
    assert core.steps != p.steps  # boost is not p on this run
    if not brakes(launch.log_dir / 'physics.log'):
        assert f'steps {core.steps}, ' in out
    logs = '\n'.join(path.read_text() for path in launch.log_dir.glob('*.log'))
    assert 'running p' not in logs  # lockstep: every command had its state's sum


def test_realtime_boost_in_the_neighbour_topology_reaches_the_goal(tmp_path):
    launch, code = launch_and_wait(tmp_path, '--law', 'boost', '--mode', 'realtime',
                                   '--tolerance', 0.01, '--duration', 60)
    assert code == 0, launch.stderr()[-3000:]
    assert 'mdc-launch: goal reached (realtime, 3 modules, law boost' in launch.stdout()
    _, theta, _ = read_record(tmp_path / 'run.csv', 3)
    assert np.all(np.isfinite(theta))
    for i in (1, 2, 3):
        log = (launch.log_dir / f'module_{i}.log').read_text()
        assert 'non-finite' not in log and 'ignored' not in log
        assert log.count('running p until the first arrives') <= 1


@pytest.mark.parametrize(('law', 'topology'), [('pi', 'neighbour'), ('pid', 'neighbour'),
                                               ('boost', 'global'), ('boost', 'neighbour')])
def test_a_killed_module_under_each_law_is_handled_as_under_p(law, topology, tmp_path):
    n, killed, at = 4, 2, 0.5
    chain, goal = Chain([100.0] * n), np.array([0.0, 100.0])
    theta0 = np.radians([-1.0, 0.0, 0.0, 0.0])
    gain, tol = 2.0, 0.05
    launch, code = launch_and_wait(tmp_path, '--law', law, '--modules', n, '--gain', gain,
                                   '--tolerance', tol, '--kill-module', killed, '--at', at,
                                   '--duration', 100, '--topology', topology)
    out, err = launch.stdout(), launch.stderr()
    [(k, _, t_kill, kill_epoch)] = kills(err)
    events = brakes(launch.log_dir / 'physics.log')
    [(_, _, step)] = [b for b in events if b[1] == killed and b[0] >= kill_epoch]
    t, theta, eigs = read_record(tmp_path / 'run.csv', n)
    steps = np.round(t / DT).astype(int)
    assert step * DT >= t_kill - 1e-9
    assert np.ptp(theta[steps >= step, killed - 1]) == 0.0  # held from its brake on
    exact = replay(chain, goal, gain, DT, theta0, int(steps.max()), launch.log_dir / 'physics.log',
                   law=law)
    deviation = max(np.max(np.abs(theta[r] - exact[s])) for r, s in enumerate(steps))
    print(f'{law}: module_{killed} killed at t={t_kill} s, braked at state {step}; '
          f'max |ros - the law replayed with the logged brakes| {deviation:.3g} rad')
    assert deviation <= 1e-6
    start = theta[steps == step][0]
    if reachable_with_locked(chain, start, goal, [killed - 1], tol=tol):
        assert code == 0, err[-3000:]
        assert 'mdc-launch: goal reached' in out
        assert 'faults: 1 (1 scripted kill, 0 other exits), 1 survived' in out
    else:
        assert code == 1 and 'unreachable' in out
    # the monitor analyses the reduced augmented system once the brake is known
    rows = (n - 1) * (1 + Law(law).states)
    analysed = eigs[(steps >= step) & (eigs > 0)]
    assert analysed.size and analysed[-1] == rows
    for name in ['physics', 'monitor'] + [f'module_{i}' for i in range(1, n + 1) if i != k]:
        assert not re.search(rf'mdc-launch: {name} \(pid \d+\)', err), err[-3000:]


def test_realtime_pi_advances_its_integral_by_the_stamps_and_reaches_the_goal(tmp_path):
    # realtime: a module's integral steps by the time between the states it answers (at most
    # command_timeout), not by dt; the run must still reach the goal and stay finite
    launch, code = launch_and_wait(tmp_path, '--law', 'pi', '--mode', 'realtime',
                                   '--tolerance', 0.5, '--duration', 60)
    assert code == 0, launch.stderr()[-3000:]
    assert 'mdc-launch: goal reached' in launch.stdout()
    _, theta, eigs = read_record(tmp_path / 'run.csv', 3)
    assert np.all(np.isfinite(theta)) and eigs.max() == 6  # angles and integrals: 2 n modes
    for i in (1, 2, 3):
        assert 'non-finite' not in (launch.log_dir / f'module_{i}.log').read_text()
