"""Obstacles in the physics (issue 34, part 3): the world's cylinders and its count of contact
onsets, its clearance against ``core.obstacles.link_clearance``, lockstep angles that no
obstacle changes, the physics' rules for a new set and for a goal inside one, its report and
summaries, the markers; and a lockstep system whose ``/mdc/obstacles`` a late reader gets, that
refuses a bad set at run time by name and keeps the old one, takes a good one, and counts the
contact it makes."""

import json
import math
import signal
from types import SimpleNamespace

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from ros_helpers import WHOLE_RUN, joint_angles, probed_launch, wait_until
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Header, String
from test_parameters import Params

from mdc_ros.core import Chain, mdc_field
from mdc_ros.core.obstacles import link_clearance
from mdc_ros.interface import params
from mdc_ros.launch.report import contact_line
from mdc_ros.nodes import qos
from mdc_ros.nodes.markers import OBSTACLES_NS, obstacle_markers
from mdc_ros.protocol import GoalRefused, GoalTaken, Log
from mdc_ros.protocol.clock import ns
from mdc_ros.protocol.physics import Physics
from mdc_ros.protocol.report import Severity
from mdc_ros.protocol.watchdog import Lockstep
from mdc_ros.sim.world import ChainWorld, Contacts
from mdc_ros.urdf import WIDTH_SHARE

LENGTHS = [100.0] * 3
CHAIN = Chain(LENGTHS)
HALF_WIDTH = WIDTH_SHARE * min(LENGTHS)
"""mm, a link's collision box half width (``urdf``): PyBullet's distance is the box's."""
IN_THE_WAY = [[100.0, 150.0, 30.0]]
"""180 mm from the base, 30 mm wide: links 2 and 3 of the straight arm sweep through it as
joint 1 turns it from +y to +x; link 1 (out to 100 mm) never comes near."""


def turn(world, speed, steps, dt=0.01):
    """Turn the rigid arm about joint 1 in lockstep: the onsets of each step, and how many
    steps some link touched an obstacle after."""
    onsets, touching = [], 0
    for _ in range(steps):
        world.step_exact([speed, 0.0, 0.0], dt)
        onsets.append(list(world.onsets))
        touching += bool(np.any(world.clearance <= 0.0))
    return onsets, touching


def test_a_link_passing_through_an_obstacle_is_one_contact_however_long_it_touches():
    with ChainWorld(LENGTHS, obstacles=IN_THE_WAY) as world:
        there, touching = turn(world, 1.0, 160)  # 0 to 1.6 rad: through the obstacle and out
        assert [onset for onsets in there for onset in onsets] == [(1, 0), (2, 0)]
        assert world.contacts.count == 2 and touching > 10 and not np.any(world.clearance <= 0)
        first_step = next(k for k, onsets in enumerate(there) if onsets)
        link, obstacle, t = world.contacts.first
        assert (link, obstacle) == (1, 0) and t == pytest.approx(0.01 * (first_step + 1))
        # the box touches first where the centre line is within its half width, and not before
        before, at = (link_clearance(CHAIN, np.array([a, 0.0, 0.0]), np.array(IN_THE_WAY))[0][1]
                      for a in (0.01 * first_step, 0.01 * (first_step + 1)))
        assert before > 0.0 and at <= HALF_WIDTH
        back, _ = turn(world, -1.0, 160)  # and back through it: two more, link 2 first again
        assert [onset for onsets in back for onset in onsets] == [(1, 0), (2, 0)]
        assert world.contacts.count == 4 and world.contacts.first == (link, obstacle, t)
        assert -30.0 - HALF_WIDTH < world.contacts.min_clearance < -HALF_WIDTH


def test_the_world_clearance_is_the_link_box_within_its_half_width_of_the_centre_line():
    circles = np.array([[150.0, 100.0, 25.0], [-120.0, 160.0, 40.0], [20.0, 260.0, 15.0]])
    rng = np.random.default_rng(34)
    with ChainWorld(LENGTHS, obstacles=circles) as world:
        for _ in range(20):
            theta = rng.uniform(-np.pi, np.pi, 3)
            world.reset(theta)
            world.step_exact(np.zeros(3), 0.01)  # pinned where it is, then measured
            centre_line = np.stack([link_clearance(CHAIN, theta, circle[None])[0]
                                    for circle in circles], axis=1)  # (links, obstacles)
            box = world.clearance
            assert np.all(box <= centre_line + 1e-6)  # the centre line is in the box
            assert np.all(box >= centre_line - HALF_WIDTH - 1e-6)  # the box is within hw of it


def test_obstacles_never_change_the_lockstep_angles():
    goal = np.array([150.0, 150.0])
    runs = {}
    for name, obstacles in (('none', None), ('far', [[2000.0, 2000.0, 50.0]]),
                            ('touched', [[100.0, 190.0, 30.0]])):
        with ChainWorld(LENGTHS, initial=np.radians([-1.0, 0.0, 0.0]),
                        obstacles=obstacles) as world:
            angles = []
            for _ in range(300):
                world.step_exact(mdc_field(CHAIN, world.theta, goal), 0.01)
                angles.append(world.theta.copy())
            runs[name] = np.array(angles), world.contacts.count
    assert np.array_equal(runs['none'][0], runs['far'][0]) and runs['far'][1] == 0
    assert np.array_equal(runs['none'][0], runs['touched'][0]) and runs['touched'][1] > 0


def test_a_new_set_replaces_the_bodies_and_the_count_goes_on():
    with ChainWorld(LENGTHS, obstacles=IN_THE_WAY) as world:
        bodies = world.client.getNumBodies()
        turn(world, 1.0, 80)
        assert world.contacts.count == 2
        world.set_obstacles([[-100.0, 150.0, 30.0], [0.0, 500.0, 10.0]])
        assert world.client.getNumBodies() == bodies + 1 and world.clearance.shape == (3, 2)
        turn(world, -1.0, 200)  # back through where the old one was, on into the new one
        assert world.contacts.count == 4 and world.contacts.first[:2] == (1, 0)
        world.set_obstacles(None)
        assert world.client.getNumBodies() == bodies - 1 and world.onsets == []


def test_a_realtime_arm_driven_into_an_obstacle_is_counted():
    with ChainWorld(LENGTHS, obstacles=IN_THE_WAY) as world:
        for _ in range(100):
            world.step_velocity([1.0, 0.0, 0.0], 0.01)
        assert world.contacts.count >= 1 and world.contacts.first[0] in (1, 2)
        assert world.contacts.min_clearance <= 0.0


def physics(obstacles, goal=(100.0, 150.0)):
    watchdog = Lockstep(3, ns(0.25), ns(10.0), ns(30.0), ns(0.005), 0)
    return Physics(watchdog, 10.0, CHAIN, goal, tol=1.0, obstacles=obstacles)


def test_a_goal_inside_an_obstacle_is_refused_naming_it():
    rules = physics([[150.0, -50.0, 30.0]])
    refused, said = rules.on_goal((160.0, -60.0), np.zeros(3))
    assert isinstance(refused, GoalRefused) and said.level == Severity.ERROR
    assert refused.reason == 'obstacle (150, -50, 30) covers the goal (160, -60)'
    assert dict(refused.answer.values)['answer'] == 'refused'
    assert rules.goal.tolist() == [100.0, 150.0]
    # within its radius plus the goal tolerance, not farther
    assert isinstance(rules.on_goal((150.0, -19.5), np.zeros(3))[0], GoalRefused)
    assert isinstance(rules.on_goal((150.0, -18.5), np.zeros(3))[0], GoalTaken)


def checked_at_run_time(rules, theta, obstacles):
    """The parameter checks of a run-time change of ``obstacles``, as the node runs them."""
    config = vars(params.check({**params.defaults(), 'lengths': LENGTHS,
                                'goal': [100.0, 150.0], 'initial': [0.0, 0.0, 0.0]}))
    return params.check({**config, **rules.parameter_context(theta), 'obstacles': obstacles})


@pytest.mark.parametrize('obstacles, message', [
    ([200.0, 0.0, 0.0], 'radius r > 0'),
    ([200.0, 0.0], '3 entries per circle'),
    ([0.0, 0.0, 50.0], r'obstacle \(0, 0, 50\) covers the base'),
    ([-80.0, 120.0, 20.0], r'covers the goal \(-80, 120\)'),  # the goal now, not the start's
    ([130.0, 75.0, 20.0], r'obstacle \(130, 75, 20\) touches the arm \(link 2\)'),  # the arm now
])
def test_a_new_set_is_checked_against_the_goal_and_the_angles_now(obstacles, message):
    rules = physics([], goal=(-80.0, 120.0))
    now = np.radians([60.0, 0.0, 0.0])  # the arm turned towards +x
    with pytest.raises(params.ConfigError, match=message):
        checked_at_run_time(rules, now, obstacles)


def test_a_set_over_the_start_goal_and_the_start_arm_is_taken_once_both_moved():
    rules = physics([], goal=(-80.0, 120.0))
    now = np.radians([60.0, 0.0, 0.0])
    taken = checked_at_run_time(rules, now, [100.0, 150.0, 20.0, 0.0, 250.0, 20.0])
    [derived] = rules.on_parameters(['obstacles'], taken)
    assert derived.obstacles and rules.obstacles.tolist() == [[100.0, 150.0, 20.0],
                                                              [0.0, 250.0, 20.0]]
    # another change later, with the arm (pushed, in realtime) through the first one: not
    # refused for the obstacles, which were checked when taken
    through = np.array([math.atan2(100.0, 150.0), 0.0, 0.0])
    config = {**vars(taken), 'initial': [0.0, 0.0, 0.0]}
    with pytest.raises(params.ConfigError, match='touches the arm'):
        params.check({**config, 'initial': through.tolist(), 'max_joint_speed': 5.0})
    assert params.check({**config, **rules.parameter_context(through),
                         'max_joint_speed': 5.0}).max_joint_speed == 5.0


def test_each_contact_is_said_once_per_link_and_obstacle_and_reported():
    rules = physics([[100.0, 150.0, 30.0], [0.0, 250.0, 10.0]])
    [said] = rules.on_contacts([(1, 0)])
    assert isinstance(said, Log) and said.level == Severity.WARN
    assert said.text.startswith('link_2 touches obstacle 1 (100, 150, 30) at state 0')
    assert rules.on_contacts([(1, 0)]) == [] and len(rules.on_contacts([(2, 0), (1, 1)])) == 2
    rules.on_parameters(['obstacles'], SimpleNamespace(obstacles=[50.0, 250.0, 10.0]))
    [again] = rules.on_contacts([(1, 0)])  # obstacle 1 of the new set is another circle
    assert again.text.startswith('link_2 touches obstacle 1 (50, 250, 10)')
    contacts = Contacts(count=4, first=(1, 0, 0.76), min_clearance=-22.16)
    values = dict(rules.report(contacts).values)
    assert values['contacts'] == 4 and values['min_clearance_mm'] == '-22.160'
    assert values['first_contact'] == 'link 2, obstacle 1 at t=0.760 s'
    assert rules.summary(ns(1.0), 10, 0.0, contacts).endswith(
        '; touched an obstacle 4 times (first: link 2, obstacle 1 at t=0.760 s), min clearance '
        '-22.2 mm')
    assert contact_line(values) == ('  touched an obstacle 4 times (first: link 2, obstacle 1 at '
                                    't=0.760 s), min clearance -22.2 mm')
    clear = dict(rules.report(Contacts(min_clearance=12.5)).values)
    assert contact_line(clear) == '  no contact with an obstacle, min clearance 12.5 mm'
    none = dict(rules.report(Contacts()).values)
    assert none['min_clearance_mm'] == 'none' and contact_line(none) == ''
    assert 'obstacle' not in rules.summary(ns(1.0), 10, 0.0, Contacts())


def test_the_obstacles_are_cylinder_markers_and_a_smaller_set_deletes_the_rest():
    from visualization_msgs.msg import Marker

    header = Header(frame_id='base_link')
    markers = obstacle_markers(header, np.array([[100.0, 150.0, 30.0], [0.0, 250.0, 10.0]]),
                               0.001, 0.03)
    assert [(m.ns, m.id, m.type, m.action) for m in markers] == [
        (OBSTACLES_NS, 0, Marker.CYLINDER, Marker.ADD), (OBSTACLES_NS, 1, Marker.CYLINDER,
                                                         Marker.ADD)]
    assert (markers[0].pose.position.x, markers[0].pose.position.y) == pytest.approx((0.1, 0.15))
    assert (markers[0].scale.x, markers[0].scale.y, markers[0].scale.z) == pytest.approx(
        (0.06, 0.06, 0.03))
    fewer = obstacle_markers(header, np.array([[0.0, 250.0, 10.0]]), 0.001, 0.03, drawn=2)
    assert [(m.id, m.action) for m in fewer] == [(0, Marker.ADD), (1, Marker.DELETE)]


# the runtime ------------------------------------------------------------------------------
START = [150.0, -50.0, 30.0]
"""Away from the arm, its start and its goal."""
GOAL = (100.0, 150.0)


@pytest.fixture(scope='module')
def system(tmp_path_factory):
    readers = [(JointState, '/joint_states', WHOLE_RUN),
               (DiagnosticArray, '/diagnostics', WHOLE_RUN)]
    with probed_launch(tmp_path_factory.mktemp('obstacles'), readers, '--modules', 3,
                       '--goal', *GOAL, '--obstacles', *START, '--keep-running',
                       '--duration', 200, '--wait-for', 'probe', '--quiet') as (probe, launch):
        wait_until(lambda: len(probe.received('/joint_states')) > 10, 60, 'the arm moving')
        yield probe, launch, Params(probe)


def latched(probe, topic, msg_type, key):
    """What a reader that joins now gets first on the latched ``topic``."""
    probe.subscribe(msg_type, topic, qos.LATCHED, key=key)
    return wait_until(lambda: probe.received(key), 20, f'{topic} for {key}')[0]


@pytest.mark.ros
def test_the_runtime_refuses_a_bad_set_keeps_the_old_one_and_takes_a_good_one(system):
    probe, launch, parameters = system
    assert list(latched(probe, '/mdc/obstacles', Float64MultiArray, 'late').data) == START
    for bad, reason in (([200.0, 0.0, -5.0], 'radius r > 0'),
                        ([0.0, 0.0, 50.0], 'covers the base'),
                        ([100.0, 150.0, 20.0], 'covers the goal (100, 150)')):
        result = parameters.set('physics', 'obstacles', bad)
        assert not result.successful and reason in result.reason, result.reason
    assert parameters.get('physics', 'obstacles') == START
    assert list(latched(probe, '/mdc/obstacles', Float64MultiArray, 'later').data) == START
    good = [-150.0, 50.0, 25.0]
    assert parameters.set('physics', 'obstacles', good).successful
    wait_until(lambda: list(probe.received('later')[-1].data) == good, 20, 'the new set')
    assert list(latched(probe, '/mdc/obstacles', Float64MultiArray, 'latest').data) == good
    assert json.loads(latched(probe, '/mdc/arm', String, 'arm').data)['obstacles'] == good


@pytest.mark.ros
def test_the_runtime_refuses_a_goal_inside_an_obstacle_and_counts_a_contact(system):
    probe, launch, parameters = system
    goal = probe.publisher(PointStamped, '/mdc/goal', qos.TOOLS_DEFAULT)
    inside = PointStamped(header=Header(frame_id='base_link'))
    inside.point.x, inside.point.y = -150.0, 60.0  # in the set the test before took

    def answer():
        goal.publish(inside)
        return [s for m in probe.received('/diagnostics') for s in m.status
                if s.name == 'mdc/goal' and dict((kv.key, kv.value) for kv in s.values).get(
                    'x') == repr(-150.0)]

    [status, *_] = wait_until(answer, 20, "the keeper's answer")
    values = {kv.key: kv.value for kv in status.values}
    assert values['answer'] == 'refused'
    assert values['reason'] == 'obstacle (-150, 50, 25) covers the goal (-150, 60)'
    # at rest at the goal, a new obstacle 4 mm off link 2's centre line: its box touches it
    def at_rest():
        theta = [joint_angles(m, 3) for m in probe.received('/joint_states')[-2:]]
        return (len(theta) == 2 and np.linalg.norm(CHAIN.effector(theta[-1]) - GOAL) < 1.0
                and np.allclose(*theta, atol=1e-9) and theta[-1].tolist())

    theta = np.array(wait_until(at_rest, 90, 'the arm at rest at the goal'))
    points, r = CHAIN.points(theta), 20.0
    along = (points[2] - points[1]) / LENGTHS[1]
    sides = [0.5 * (points[1] + points[2]) + sign * (r + HALF_WIDTH / 2)
             * np.array([along[1], -along[0]]) for sign in (1.0, -1.0)]
    # the side away from links 1 and 3
    centre = max(sides, key=lambda c: min(link_clearance(CHAIN, theta, [[*c, r]])[0][[0, 2]]))
    assert min(link_clearance(CHAIN, theta, [[*centre, r]])[0][[0, 2]]) > 2 * HALF_WIDTH
    touching = [*map(float, centre), r]
    result = parameters.set('physics', 'obstacles', touching)
    assert result.successful, result.reason

    def reported():
        return [dict((kv.key, kv.value) for kv in s.values)
                for m in probe.received('/diagnostics') for s in m.status
                if s.name == 'mdc/physics' and any(kv.key == 'contacts' and kv.value != '0'
                                                  for kv in s.values)]

    [report, *_] = wait_until(reported, 20, 'a report with the contact')
    assert report['contacts'] == '1' and report['first_contact'].startswith('link 2, obstacle 1')
    assert -HALF_WIDTH <= float(report['min_clearance_mm']) <= 0.0
    launch.process.send_signal(signal.SIGINT)
    launch.wait(30)
    assert 'touched an obstacle once (first: link 2, obstacle 1 at t=' in launch.stdout()
    assert 'link_2 touches obstacle 1' in launch.log('physics')
    assert math.isfinite(float(report['min_clearance_mm']))


def test_the_live_view_scene_draws_the_obstacles_as_cylinders_and_an_empty_set_clears_them():
    from foxglove_helpers import decoded, xyz

    from mdc_ros.interface import live_view

    points = CHAIN.points(np.zeros(3))
    scene = decoded(live_view.scene_update(points, CHAIN.reach, 0.001,
                                           obstacles=[[100.0, 150.0, 30.0], [0.0, 250.0, 10.0]]))
    arm, obstacles = scene.entities
    assert (arm.id, obstacles.id, obstacles.frame_id) == ('arm', 'obstacles', 'base_link')
    assert np.allclose([xyz(c.pose.position) for c in obstacles.cylinders],
                       [[0.1, 0.15, 0.0], [0.0, 0.25, 0.0]])
    assert [c.size.x for c in obstacles.cylinders] == pytest.approx([0.06, 0.02])
    [_, empty] = decoded(live_view.scene_update(points, CHAIN.reach, 0.001,
                                                obstacles=np.zeros((0, 3)))).entities
    assert empty.id == 'obstacles' and len(empty.cylinders) == 0
    assert len(decoded(live_view.scene_update(points, CHAIN.reach, 0.001)).entities) == 1


def test_a_set_taken_at_run_time_that_the_modules_do_not_follow_is_said():
    # modules started without joint limits and obstacles read no /mdc/obstacles
    watchdog = Lockstep(3, ns(0.25), ns(10.0), ns(30.0), ns(0.005), 0)
    rules = Physics(watchdog, 10.0, CHAIN, (100.0, 150.0), obstacles=None, followed=False)
    said = rules.on_parameters({'obstacles'}, SimpleNamespace(obstacles=[-150.0, 50.0, 25.0]))
    assert [d.text for d in said if isinstance(d, Log)] == [
        'obstacles taken, but the modules started without joint limits and obstacles (or with '
        'k_null 0): they read no /mdc/obstacles and do not steer clear of these; restart the '
        'run with obstacles to have them do so (contacts are counted all the same)']
    followed = physics([[-150.0, 50.0, 25.0]])
    assert not [d for d in followed.on_parameters({'obstacles'}, SimpleNamespace(
        obstacles=[-150.0, 60.0, 25.0])) if isinstance(d, Log)]
