"""The secondary term on the runtime (issue 34): each module adds its share of the joint-limit
and clearance descent, projected into the self-motion (``core.secondary``; the global topology
from every joint, the neighbour topology from the null relay), and takes the physics' obstacles
from ``/mdc/obstacles``; a lockstep run of the real system, in both topologies, is the core's
simulation to 1e-9 rad and stays clear of the obstacle that eq. 1 alone touches."""

import numpy as np
import pytest
from fault_helpers import read_record
from ros_helpers import Launch, free_domain_id

from mdc_ros.core import Chain, mdc_field
from mdc_ros.core.laws import Law
from mdc_ros.core.limits import limits_of
from mdc_ros.core.obstacles import link_clearance
from mdc_ros.core.secondary import Secondary, secondary_field, simulate_secondary
from mdc_ros.protocol import Log
from mdc_ros.protocol.clock import ns, seconds
from mdc_ros.protocol.module import module_protocol
from mdc_ros.protocol.network import Network

N = 12
LIMIT = np.radians(150.0)
START = np.radians(np.full(N, 12.0))
GOAL = np.array([-270.7, 645.9])
OBSTACLE = np.array([[-54.7, 205.0, 78.1]])  # eq. 1 alone touches it twice on the way


def protocol(topology, index, limits=None, k_null=2.0, obstacles=(), chain=None):
    return module_protocol(chain or Chain([100.0] * N), index, topology=topology, law=Law(),
                           realtime=False, dt=0.01, gain=1.0, command_timeout=ns(0.25),
                           join_timeout=ns(10.0), delay_margin=0.0, limits=limits,
                           k_null=k_null, obstacles=obstacles)


def answer_of(decisions):
    [answer] = [d for d in decisions if type(d).__name__ == 'Answer']
    return answer.commands[0]


def test_a_global_module_commands_its_component_of_the_cores_secondary_field():
    chain = Chain([100.0] * N)
    rule = Secondary(limits=[-LIMIT, LIMIT], obstacles=OBSTACLE, k_null=2.0, relayed=True)
    theta = START + np.radians(np.linspace(-3.0, 3.0, N))
    theta[4] = np.radians(140.0)  # in the barrier's band
    expected = secondary_field(chain, theta, GOAL, 1.0, rule)
    plain = mdc_field(chain, theta, GOAL, 1.0)
    for index in range(1, N + 1):
        module = protocol('global', index, limits_of([-LIMIT, LIMIT], N),
                          obstacles=OBSTACLE.ravel())
        module.on_goal(GOAL, 0, 0)
        assert answer_of(module.on_chain_state(0, list(theta), 0, 0)) == pytest.approx(
            expected[index - 1], rel=1e-12, abs=1e-12)
    assert np.abs(expected - plain).max() > 0.05  # the term is there


def test_without_limits_or_obstacles_or_with_k_null_0_the_command_is_eq1_exactly():
    chain = Chain([100.0] * N)
    plain = mdc_field(chain, START, GOAL, 1.0)
    for module in (protocol('global', 5), protocol('global', 5, limits_of([-LIMIT, LIMIT], N),
                                                   k_null=0.0, obstacles=OBSTACLE.ravel())):
        module.on_goal(GOAL, 0, 0)
        assert answer_of(module.on_chain_state(0, list(START), 0, 0)) == plain[4]


def test_obstacles_from_the_physics_are_taken_and_bad_ones_refused_by_name():
    module = protocol('global', 3, obstacles=OBSTACLE.ravel())
    said = module.on_obstacles([0.0, 300.0])
    assert [d.text for d in said if isinstance(d, Log)] == [
        'obstacles refused: obstacles must have 3 entries per circle (x, y, r), got 2: '
        '[0.0, 300.0]; keeping 1 obstacle(s)']
    assert module.obstacles.tolist() == OBSTACLE.tolist()
    assert 'refused' in module.on_obstacles([0.0, 300.0, -5.0])[0].text
    assert module.on_obstacles([100.0, 300.0, 20.0, -200.0, 300.0, 30.0])[0].text == (
        'obstacles: 2 circle(s) (x, y, r) [[100.0, 300.0, 20.0], [-200.0, 300.0, 30.0]]')
    assert module.on_obstacles([]) and module.obstacles.shape == (0, 3)


def test_the_core_problem_eq1_touches_and_the_secondary_term_clears():
    chain = Chain([100.0] * N)
    plain = simulate_secondary(chain, START, GOAL, dt=0.01, secondary=Secondary(
        limits=[-LIMIT, LIMIT], obstacles=OBSTACLE, k_null=0.0))
    assert plain.reason[0] == 'converged' and plain.contacts[0] == 2
    run = simulate_secondary(chain, START, GOAL, dt=0.01, secondary=Secondary(
        limits=[-LIMIT, LIMIT], obstacles=OBSTACLE, k_null=2.0, relayed=True))
    assert run.reason[0] == 'converged' and run.contacts[0] == 0
    assert run.min_clearance[0] > 5.0


@pytest.mark.ros
@pytest.mark.parametrize('topology, isolation', [
    ('global', ['--isolation', 'threads']),
    # two containers: the null relay within each on its bus, between them on DDS
    ('neighbour', ['--isolation', 'containers', '--containers', 2])])
def test_a_lockstep_arm_keeps_clear_of_the_obstacle_and_is_the_cores_secondary_law(
        tmp_path, topology, isolation):
    launch = Launch(tmp_path, free_domain_id(), '--modules', N, '--lengths', *[100.0] * N,
                    '--topology', topology, *isolation,
                    '--initial', *np.degrees(START), '--goal', *GOAL,
                    '--joint-limits', -150, 150, '--obstacles', *OBSTACLE.ravel(),
                    '--record', tmp_path / 'run.csv', '--duration', 150)
    try:
        assert launch.wait(200) == 0, launch.stderr()[-3000:]
    finally:
        launch.stop()
    out = launch.stdout()
    assert f'mdc-launch: goal reached (lockstep, {N} modules' in out, out
    assert 'no contact with an obstacle' in out, out  # the physics' PyBullet count
    t, theta, _ = read_record(tmp_path / 'run.csv', N)
    steps = np.rint(t / 0.01).astype(int)
    chain = Chain([100.0] * N)
    rule = Secondary(limits=[-LIMIT, LIMIT], obstacles=OBSTACLE, k_null=2.0, relayed=True)
    core = simulate_secondary(chain, START, GOAL, dt=0.01, secondary=rule)
    assert core.reason[0] == 'converged'
    past = simulate_secondary(chain, START, GOAL, dt=0.01, secondary=rule, record_every=1,
                              stop_at_goal=False, max_steps=steps.max())  # the launcher's end
    assert np.abs(theta - past.path[steps, 0]).max() <= 1e-9
    distance = np.linalg.norm(chain.effector(theta) - GOAL, axis=-1)
    assert steps[np.argmax(distance <= 1e-3)] == core.steps[0]  # the step the core arrives
    assert np.abs(theta).max() <= LIMIT + 1e-12
    clearance = link_clearance(chain, theta, OBSTACLE)[0]
    assert clearance.min() > 5.0


def test_the_neighbour_protocol_on_the_reference_bus_is_the_cores_secondary_law():
    # the real module protocol, neighbour topology, lockstep, on the reference bus: poses
    # down, partial sums up, w down, every state; the core's law with the exact gradient
    chain = Chain([100.0] * N)
    rule = Secondary(limits=[-LIMIT, LIMIT], obstacles=OBSTACLE, k_null=2.0, relayed=True)
    core = simulate_secondary(chain, START, GOAL, dt=0.01, secondary=rule, record_every=1)
    steps = int(core.steps[0])
    bus = Network([100.0] * N, START, GOAL, gain=1.0, dt=0.01, strict=True,
                  limits=limits_of([-LIMIT, LIMIT], N), k_null=2.0, obstacles=OBSTACLE)
    bus.run_lockstep(steps)
    path = np.array(bus.history)
    assert len(path) == steps + 1
    assert np.abs(path - core.path[:, 0]).max() <= 1e-9
    assert link_clearance(chain, path, OBSTACLE)[0].min() > 5.0
    sent = {decision.topic for _, _, decision in bus.decisions
            if type(decision).__name__ == 'Send'}
    assert sent == {'goal', 'effector', 'pose', 'null_up', 'null_down'}


def test_a_dead_module_next_to_the_obstacle_leaves_the_rest_clear_of_it():
    # module 3's link starts 39.1 mm from the obstacle; dead from the start, its joint held at
    # 12 deg and routed around: the others close the goal and keep clear, which eq. 1 with
    # the same dead module does not (it cuts 69 mm into the obstacle)
    chain, dead = Chain([100.0] * N), 3
    paths = {}
    for k_null in (0.0, 2.0):
        bus = Network([100.0] * N, START, GOAL, gain=1.0, dt=0.01, strict=True, dead=(dead,),
                      limits=limits_of([-LIMIT, LIMIT], N), k_null=k_null, obstacles=OBSTACLE)
        bus.run_lockstep(700)
        paths[k_null] = np.array(bus.history)
    for path in paths.values():
        assert np.all(path[:, dead - 1] == START[dead - 1])  # held
        assert np.linalg.norm(chain.effector(path[-1]) - GOAL) < 1e-3
    assert link_clearance(chain, paths[0.0], OBSTACLE)[0].min() < -30.0
    assert link_clearance(chain, paths[2.0], OBSTACLE)[0].min() > 2.0


def test_a_neighbour_module_without_limits_or_obstacles_sends_no_null_relay():
    bus = Network([100.0] * 4, np.radians([10.0] * 4), (150.0, 200.0), gain=1.0, dt=0.01,
                  strict=True, k_null=2.0)
    bus.run_lockstep(5)
    sent = {decision.topic for _, _, decision in bus.decisions
            if type(decision).__name__ == 'Send'}
    assert sent == {'goal', 'effector'}


def test_realtime_on_the_reference_bus_the_newest_w_keeps_the_arm_clear():
    # free running, 1 ms a hop: each command takes the newest w, up to 3 (n - 1) hops old
    # (eq. 1 alone cuts 56 mm into the obstacle on this bus)
    chain = Chain([100.0] * N)
    bus = Network([100.0] * N, START, GOAL, gain=1.0, dt=0.01, strict=False, hop=0.001,
                  limits=limits_of([-LIMIT, LIMIT], N), k_null=2.0, obstacles=OBSTACLE)
    bus.run_realtime(4.0)
    path = np.array(bus.history)
    assert np.linalg.norm(chain.effector(path[-1]) - GOAL) < 1e-3
    assert link_clearance(chain, path, OBSTACLE)[0].min() > 10.0
    ages = np.array([seconds(at - d.null_stamp) for at, _, d in bus.decisions
                     if type(d).__name__ == 'Command' and d.null_stamp is not None])
    assert ages.min() >= 0.0 and np.median(ages) >= 0.02  # w 28-42 ms old: 3-4 states


def test_a_null_relay_of_the_wrong_size_or_frame_or_not_finite_is_refused_by_name():
    module = protocol('neighbour', 2, limits_of([-LIMIT, LIMIT], N), obstacles=OBSTACLE.ravel())
    module.start()
    said = module.on_relay('null_up', 3, 'base_link', 0, (1.0, 2.0, 3.0), 0, 0)
    assert [d.text for d in said] == [
        'module_3 null_up relay has 3 values, expected 8: ignored']
    said = module.on_relay('null_up', 3, 'link_2_tip', 0, (0.0,) * 8, 0, 0)
    assert "expected 'base_link': ignored" in said[0].text
    said = module.on_relay('pose', 1, 'base_link', 0, (0.0, float('nan'), 0.0), 0, 0)
    assert 'is not finite: ignored' in said[0].text
