"""Bad input in the neighbour topology (the default), on a running 4-module arm in lockstep:
relays in the wrong frame or with non-finite values, and malformed joint states on a module's
own joint topic. Each is named once in the reading module's log and ignored; the run stays
eq. 1 exactly (nothing it ignored reached a joint) and the next goal is reached.
"""

import math

import numpy as np
import pytest
from fault_helpers import log_events
from geometry_msgs.msg import Point, PointStamped
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import Launch, Probe, alive, free_domain_id, wait_until
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from mdc_ros.core import Chain, simulate

pytestmark = pytest.mark.ros

N = 4
CHAIN = Chain([100.0] * N)
DT, GAIN, TOL = 0.01, 2.0, 0.05
GOAL = (50.0, 250.0)
RELIABLE = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


@pytest.fixture(scope='module')
def system(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('bad-neighbour')
    domain = free_domain_id()
    probe = Probe(domain)
    probe.subscribe(JointState, '/joint_states', RELIABLE)
    launch = Launch(tmp, domain, '--modules', N, '--gain', GAIN, '--goal', *GOAL, '--tolerance',
                    TOL, '--keep-running', '--duration', 200, '--wait-for', 'probe', '--quiet')
    try:
        yield probe, launch
    finally:
        launch.stop()
        probe.close()


def logged(launch, node, pattern, timeout=15):
    return wait_until(lambda: log_events(launch.log_dir / f'{node}.log', pattern), timeout,
                      f'{node} logging {pattern!r}')


@pytest.mark.parametrize(('topic', 'frame', 'point', 'reader', 'pattern'), [
    ('/mdc/module_2/relay/goal', 'base_link', (0.0, 100.0), 'module_3',
     r"module_2 goal relay in frame 'base_link', expected 'link_2_tip': ignored"),
    ('/mdc/module_3/relay/effector', 'link_2_tip', (math.nan, 1.0), 'module_2',
     r'module_3 effector relay \(nan, 1\.0\) is not finite: ignored'),
])
def test_a_bad_relay_is_named_and_ignored(system, topic, frame, point, reader, pattern):
    probe, launch = system
    publisher = probe.publisher(PointStamped, topic, LATCHED)
    wait_until(lambda: publisher.get_subscription_count() >= 1, 20, f'a reader of {topic}')
    publisher.publish(PointStamped(header=Header(frame_id=frame),
                                   point=Point(x=point[0], y=point[1])))
    logged(launch, reader, pattern)
    probe.destroy(publisher)


def test_a_malformed_own_joint_state_is_named_and_ignored(system):
    probe, launch = system
    publisher = probe.publisher(JointState, '/mdc/module_3/joint_state', LATCHED)
    wait_until(lambda: publisher.get_subscription_count() >= 1, 20, 'module_3 reading')
    # one at a time: the topic keeps one sample (a second one sent at once replaces the first)
    publisher.publish(JointState(header=Header(frame_id='base_link'),
                                 name=['joint_3', 'joint_4'], position=[0.0, 0.0]))
    logged(launch, 'module_3', r"expected one finite position of joint_3, got names "
                               r"\['joint_3', 'joint_4'\]")
    publisher.publish(JointState(header=Header(frame_id='base_link'), name=['joint_3'],
                                 position=[math.inf]))
    logged(launch, 'module_3', r"expected one finite position of joint_3, got names "
                               r"\['joint_3'\] and positions \[inf\]")
    probe.destroy(publisher)


def test_after_it_all_the_run_is_eq_1_and_reaches_the_goal(system):
    probe, launch = system

    def states():
        return {round((m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec) / DT):
                np.array(m.position) for m in probe.received('/joint_states')}

    def reached():
        seen = states()
        return seen and math.dist(CHAIN.effector(seen[max(seen)]), GOAL) <= TOL

    wait_until(reached, 60, 'the goal')
    seen = states()
    theta0 = np.radians([-1.0] + [0.0] * (N - 1))
    core = simulate(CHAIN, theta0, GOAL, GAIN, DT, tol=-1.0, max_steps=max(seen),
                    settle_speed=-1.0, record_eigs=False)
    deviation = max(np.max(np.abs(theta - core.theta[k])) for k, theta in seen.items())
    assert deviation <= 1e-6
    for name in ['physics', 'monitor'] + [f'module_{i}' for i in range(1, N + 1)]:
        assert alive(launch.child_pid(name)), name
