"""Dead modules in the neighbour topology (the default): the live ones route around any set of
them, the ends and adjacent pairs included, reach the goal when it is reachable with those
joints locked, and route through a restarted module again. 6-module arm, lockstep, so every
run is checked against eq. 1 with the physics' logged brakes (exact).

Each module's log says whom it routes around ("routed around") and when it hears a module again
("heard again"); the physics' log, which joints it braked.
"""

import re

import numpy as np
import pytest
from fault_helpers import brakes, kills, log_events, read_record, releases, replay, restarts
from ros_helpers import Launch, free_domain_id

from mdc_ros.core import Chain, simulate
from mdc_ros.core.reach import reachable_with_locked

pytestmark = pytest.mark.ros

N = 6
CHAIN = Chain([50.0] * N)
GOAL = np.array([60.0, 200.0])
GAIN, DT, TOL = 2.0, 0.01, 0.05
THETA0 = np.radians([-1.0] + [0.0] * (N - 1))
ARM = ('--modules', N, '--lengths', *CHAIN.lengths, '--gain', GAIN, '--tolerance', TOL,
       '--goal', *GOAL, '--quiet')
KILL_AT = 0.5


def run(tmp_path, dead, *args, timeout=150):
    kill = [arg for k in dead for arg in ('--kill-module', k, '--at', KILL_AT)]
    launch = Launch(tmp_path, free_domain_id(), *ARM, '--record', tmp_path / 'run.csv', *kill,
                    '--duration', 100, *args)
    try:
        code = launch.wait(timeout)
    finally:
        launch.stop()
    return launch, code


def routing(launch, module):
    """``[(epoch, 'lost' | 'back', k)]`` of one module's log."""
    found = []
    for t, _, text in log_events(launch.log_dir / f'module_{module}.log', r'module_\d+ '):
        lost = re.match(r'module_(\d+) (?:silent|never heard) for [\d.]+ s: routed around', text)
        back = re.match(r'module_(\d+) heard again', text)
        if lost or back:
            found.append((t, 'lost' if lost else 'back', int((lost or back)[1])))
    return found


def expected_routes(dead):
    """Who routes around whom: the live module on each side of every run of dead modules, each
    dead one it meets on the way to the next live module (or to the base / beyond the tip)."""
    routes = set()
    for module in set(range(1, N + 1)) - set(dead):
        for step in (-1, 1):
            j = module + step
            while 1 <= j <= N and j in dead:
                routes.add((module, j))
                j += step
    return routes


def check_exact(launch, tmp_path, dead):
    t, theta, _ = read_record(tmp_path / 'run.csv', N)
    steps = np.round(t / DT).astype(int)
    exact = replay(CHAIN, GOAL, GAIN, DT, THETA0, int(steps.max()), launch.log_dir / 'physics.log')
    deviation = max(np.max(np.abs(theta[r] - exact[s])) for r, s in enumerate(steps))
    assert deviation <= 1e-6
    return t, theta, steps


@pytest.mark.parametrize('dead', [(1,), (N,), (3, 4), (1, N), (2, 3, 4)],
                         ids=['first', 'last', 'adjacent', 'both-ends', 'three-adjacent'])
def test_dead_modules_are_routed_around_and_the_rest_reach_the_goal(dead, tmp_path):
    launch, code = run(tmp_path, dead)
    out, err = launch.stdout(), launch.stderr()
    assert sorted(k for k, *_ in kills(err)) == sorted(dead)
    t, theta, steps = check_exact(launch, tmp_path, dead)
    events = brakes(launch.log_dir / 'physics.log')
    held = {k for _, k, _ in events}
    assert set(dead) <= held
    spurious = sorted(joint for _, joint, _ in events if joint not in dead)
    print(f'dead {dead}: live joints braked for a while (then released): {spurious}')
    for epoch, joint, _ in events:  # a live module braked for a while was released again
        if joint not in dead:
            assert any(k == joint and e > epoch for e, k, _ in releases(
                launch.log_dir / 'physics.log')), f'live joint_{joint} braked for good'
    found = {(module, k) for module in range(1, N + 1) if module not in dead
             for _, kind, k in routing(launch, module) if kind == 'lost'}
    assert found == expected_routes(dead), found
    braked_at = max(step for _, k, step in events if k in dead)
    start = theta[steps == braked_at][0]
    locked = [k - 1 for k in dead]
    core = simulate(CHAIN, start, GOAL, GAIN, DT, tol=TOL, locked=locked, max_steps=6000,
                    record_eigs=False)
    if core.converged:
        assert code == 0, out[-3000:] + err[-3000:]
        assert 'mdc-launch: goal reached' in out
    else:
        assert reachable_with_locked(CHAIN, start, GOAL, locked, tol=TOL) is False
        assert code == 1 and 'unreachable' in out
    for k in dead:  # a dead module's joint held exactly from its brake on
        step = max(s for _, j, s in events if j == k)
        assert np.ptp(theta[steps >= step, k - 1]) == 0.0


@pytest.mark.parametrize('dead', [(1,), (N,), (3,), (3, 4)],
                         ids=['first', 'last', 'middle', 'adjacent'])
def test_a_restarted_module_is_routed_through_again(dead, tmp_path):
    # the run's window: a restarted module 6 was active 1.2-1.5 s after its restart here, had
    # the latched goal 3.7-4.0 s after it and was heard again 6.4-6.9 s after it (2026-12-24,
    # alone on this machine; discovery of a new participant); 12 s left the arm 0.06 mm short
    # of TOL, or module_6 unheard, in two of two full suites
    launch, code = run(tmp_path, dead, '--respawn', '--respawn-delay', 1.0, '--keep-running',
                       '--duration', 18)
    out, err = launch.stdout(), launch.stderr()
    assert sorted(name for name, *_ in restarts(err)) == sorted(f'module_{k}' for k in dead)
    check_exact(launch, tmp_path, dead)
    for module, k in expected_routes(dead):  # routed around each, heard the neighbour again
        kinds = [kind for _, kind, j in routing(launch, module) if j == k]
        assert kinds[:1] == ['lost'], (module, k, kinds)
        if abs(module - k) == 1:  # (a farther one it stops reading once the nearer is back)
            assert kinds[-1] == 'back', (module, k, kinds)
    for k in dead:  # its joint released again once the restarted module answers
        assert any(j == k for _, j, _ in releases(launch.log_dir / 'physics.log'))
    t, theta, _ = read_record(tmp_path / 'run.csv', N)
    assert np.linalg.norm(CHAIN.effector(theta[-1]) - GOAL) <= TOL
    assert code == 0, out[-3000:] + err[-3000:]
