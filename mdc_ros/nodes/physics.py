"""Physics node ``/mdc/physics``: the PyBullet chain, the clock of the run, and the watchdog.

Messages in: each module's command on ``/mdc/module_<i>/command`` (a sensor_msgs/JointState of
its joints' velocities, stamped with the state it answers), goals on ``/mdc/goal``
(PointStamped) and ``/goal_pose`` (PoseStamped in metres, RViz's "2D Goal Pose"), with the
standard tools' default QoS. Messages out: ``/joint_states`` (``joint_1``..``joint_n``, or
``joint_<i>_yaw``/``joint_<i>_pitch`` for the spatial arm; one message per state, from which
each module takes its own joint), ``/mdc/effector``,
``/mdc/markers``, ``/mdc/braked``, in lockstep ``/clock``, ``/mdc/current_goal`` and
``/robot_description`` (both latched), and on ``/diagnostics`` the physics' report
(``mdc/physics``) and its answer to each goal sent (``mdc/goal``: taken, or refused with the
reason, ``core.reach.goal_refusal``, decided with the angles and the braked joints now).

Every rule is the protocol's (``protocol.physics.Physics`` around ``protocol.watchdog``'s
``Lockstep`` or ``Realtime``): this node converts messages and times (integer ns) into its
calls and carries out what it returns. Lockstep steps the world by eq. 1 exactly
(``ChainWorld.step_exact``) and stamps state k ``k * dt``; realtime drives the velocity motors by
the wall time elapsed and stamps states with the wall clock. The spatial world runs with
gravity off (docs/spatial.md).
"""

import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, PoseStamped
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Header, String
from visualization_msgs.msg import Marker, MarkerArray

from ..interface import params, topics
from ..interface.params import Mode, Topology
from ..protocol import (
    Advance,
    BadCommand,
    Brake,
    BrakedNow,
    Clamped,
    Drive,
    GoalRefused,
    GoalTaken,
    Held,
    Late,
    Lockstep,
    Paced,
    Physics,
    Publish,
    Realtime,
    Refused,
    Release,
    Stalled,
    UnknownTopic,
    stall_text,
)
from ..protocol.clock import ns, seconds
from ..sim import ChainWorld
from . import qos
from .common import (
    DIAGNOSTIC_LEVELS,
    command_of,
    frame_refusal,
    goal_point,
    module_lifecycle,
    ns_of,
    point_msg,
    point_text,
    time_of,
)
from .executors import ends_quietly_at_shutdown, run_nodes
from .params import declare, follow
from .schedstat import ThreadClock

ROGUE_CHECK_PERIOD = 1.0
"""s between two looks at the graph for command topics of joints that do not exist."""
WATCHDOG_PERIOD = 0.005
"""s between two lockstep watchdog ticks."""
DIAGNOSTICS_PERIOD = 1.0
"""s between two reports of the physics on /diagnostics (``mdc/physics``)."""


class PhysicsNode(Node):
    """The world, stepped in lockstep with the modules or free running."""

    def __init__(self):
        super().__init__('physics')
        self.config = c = declare(self, params.PHYSICS, params.PHYSICS_DYNAMIC)
        self.n, self.dof = c.n_modules, c.dof_per_module
        self.chain = params.chain_of(c)
        self.names = topics.joint_names(self.n, self.dof)
        self.own = [topics.module_joints(self.names, i + 1, self.dof) for i in range(self.n)]
        try:
            self.world = ChainWorld(
                c.lengths, c.link_mass, length_scale=c.length_scale, gui=c.gui,
                substeps=c.substeps, max_acceleration=c.max_joint_acceleration,
                servo_time_constant=c.servo_time_constant,
                gravity=c.gravity if self.dof == 1 else 0.0,  # spatial: off (docs/spatial.md)
                initial=c.initial, max_speed=c.max_joint_speed, dof_per_module=self.dof,
            )
        except ValueError as error:  # e.g. more links than the engine builds
            raise params.ConfigError(f'n_modules: {error}') from None
        self.lockstep = c.mode is Mode.LOCKSTEP
        now = time.monotonic_ns()
        if self.lockstep:
            watchdog = Lockstep(self.n, ns(c.command_timeout), ns(c.join_timeout),
                                ns(c.startup_timeout), ns(WATCHDOG_PERIOD), now,
                                self.state_label, self.dof)
        else:
            watchdog = Realtime(self.n, ns(c.command_timeout), ns(1.0 / c.state_rate), self.dof,
                                min_rate=c.min_state_rate, now=now)
        self.rules = Physics(watchdog, c.max_joint_speed, self.chain, params.goal_vector(c),
                             c.goal_tolerance)
        self.created, self.started = now, None
        self.clock, self.sched = ThreadClock(), None  # the ticking thread's, for a stall
        self.step = self.ticks = 0
        self.max_gap = 0.0
        self.state_pub = self.create_publisher(
            JointState, topics.JOINT_STATES, qos.EVERY_SAMPLE,
            event_callbacks=PublisherEventCallbacks(matched=self.on_state_reader))
        self.neighbour = c.topology is Topology.NEIGHBOUR
        self.effector_pub = self.create_publisher(PointStamped, topics.EFFECTOR_TOPIC,
                                                  qos.EVERY_SAMPLE)
        self.marker_pub = self.create_publisher(MarkerArray, topics.MARKERS_TOPIC,
                                                qos.EVERY_SAMPLE)
        self.braked_pub = self.create_publisher(JointState, topics.BRAKED_TOPIC, qos.LATCHED)
        self.goal_pub = self.create_publisher(PointStamped, topics.CURRENT_GOAL_TOPIC, qos.LATCHED)
        self.clock_pub = self.create_publisher(Clock, topics.CLOCK_TOPIC, qos.NEWEST_ONLY)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS_TOPIC,
                                                     qos.TOOLS_DEFAULT)
        self.description_pub = self.create_publisher(String, topics.DESCRIPTION_TOPIC,
                                                     qos.LATCHED)
        self.publish_description()
        self.marker_every = self.markers_every()
        self.world.brake(self.joints_of(self.rules.held))  # realtime: held until answered
        self.command_subs = [
            self.create_subscription(
                JointState, topics.command_topic(i + 1), lambda m, i=i: self.on_command(i, m),
                qos.EVERY_SAMPLE if self.lockstep else qos.NEWEST_ONLY,
            )
            for i in range(self.n)
        ]
        self.create_subscription(PointStamped, topics.GOAL_TOPIC, self.on_goal, qos.TOOLS_DEFAULT)
        self.create_subscription(PoseStamped, topics.GOAL_POSE_TOPIC, self.on_goal_pose,
                                 qos.TOOLS_DEFAULT)
        self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS_TOPIC, self.on_diagnostics,
                                 qos.TOOLS_DEFAULT)
        self.last_key = 0  # stamp of the newest state out, ns
        self.create_timer(ROGUE_CHECK_PERIOD, self.check_command_topics)
        self.create_timer(DIAGNOSTICS_PERIOD, self.report)
        self.publish_goal()
        self.publish_braked(self.rules.braked)
        self.tick_timer = self.create_timer(
            WATCHDOG_PERIOD if self.lockstep else 1.0 / c.state_rate, self.tick)
        follow(self, self.config, self.on_parameters,
                      lambda name, _value: self.rules.refuse(name))
        arm = '' if self.dof == 1 else ', spatial (yaw and pitch per module, gravity off)'
        self.get_logger().info(
            f'{self.n} links {c.lengths} (x {c.length_scale} m){arm}, {c.mode}, dt {c.dt} s, '
            f'goal {point_text(self.rules.goal)}'
        )

    # messages in ----------------------------------------------------------------------------
    @ends_quietly_at_shutdown
    def on_command(self, i, msg):
        values, reason = command_of(msg, self.own[i])
        if reason:
            self.carry_out(self.rules.on_bad_command(i, reason))
            return
        stamp, age = ns_of(msg.header.stamp), None
        if not self.lockstep:
            age = self.get_clock().now().nanoseconds - stamp
        self.carry_out(self.rules.on_command(i, values, stamp, time.monotonic_ns(), age))

    def on_state_reader(self, info):
        """A reader of ``/joint_states`` matched (``Physics.on_state_reader``)."""
        if info.current_count_change > 0:
            self.carry_out(self.rules.on_state_reader())

    @ends_quietly_at_shutdown
    def on_goal_pose(self, msg):
        """RViz's "2D Goal Pose": a PoseStamped in metres (REP 103), taken in the chain unit."""
        self.on_goal(msg, 1.0 / self.config.length_scale)

    @ends_quietly_at_shutdown
    def on_goal(self, msg, scale=1.0):
        """A goal, decided with the angles and the braked joints now (the keeper's rule)."""
        theta, _ = self.world.measured()
        self.carry_out(self.rules.on_goal(goal_point(msg, self.chain, scale), theta,
                                          frame_refusal(msg)))

    @ends_quietly_at_shutdown
    def on_diagnostics(self, msg):
        """A module that says its lifecycle took it out: its joint is held now."""
        for status in msg.status:
            lifecycle = module_lifecycle(status)
            if lifecycle is None or lifecycle[1] == 'active' or not 1 <= lifecycle[0] <= self.n:
                continue
            k, state = lifecycle
            self.carry_out(self.rules.on_leave(k - 1, f'module_{k} is {state} (lifecycle)',
                                               self.last_key))

    def check_command_topics(self):
        names = [topic for topic, _ in self.get_topic_names_and_types()]
        self.carry_out(self.rules.on_topics(names, self.get_namespace()))

    def on_parameters(self, changed):
        """``ros2 param set``: apply a change where it was derived."""
        c = self.config
        if 'max_joint_speed' in changed:  # the URDF's velocity limit says it too
            self.rules.max_speed = c.max_joint_speed
            self.publish_description()
        if {'command_timeout', 'join_timeout'} & set(changed):
            self.rules.retime(ns(c.command_timeout), ns(c.join_timeout))
        if {'state_rate', 'min_state_rate'} & set(changed) and not self.lockstep:
            self.rules.watchdog.retarget(c.state_rate, c.min_state_rate)
            self.follow_period()
        if {'state_rate', 'marker_rate'} & set(changed):
            self.marker_every = self.markers_every()

    @ends_quietly_at_shutdown
    def tick(self):
        now = time.monotonic_ns()
        ready = present = None
        if self.rules.starting:
            ready, present = self.endpoints()
        self.carry_out(self.rules.tick(now, ready, present))
        self.sched = self.clock.read()

    def endpoints(self):
        """``(ready, present)``: every endpoint state 0 needs is matched; per module, its own
        (its command, and a reader of ``/joint_states``: its own, or in the neighbour topology
        its container's, named in ``wait_for``)."""
        readers = {
            info.node_name for info in self.get_subscriptions_info_by_topic(topics.JOINT_STATES)
        }
        others = [name.strip() for name in self.config.wait_for.split(',') if name.strip()]
        handed = self.neighbour and any(name.startswith('container') for name in others)
        present = [(handed or f'module_{i + 1}' in readers)
                   and self.command_subs[i].get_publisher_count() > 0 for i in range(self.n)]
        # the graph can name a reader before our state writer has matched it (seen across two
        # hosts): state 0 would then be lost to it, so count the matched readers too
        wanted = len(others) + (0 if handed else self.n)
        matched = self.state_pub.get_subscription_count() >= wanted
        return matched and all(present) and all(name in readers for name in others), present

    # the protocol's decisions -----------------------------------------------------------------
    def carry_out(self, decisions):
        """Do what the protocol decided, in order."""
        log = self.get_logger()
        for decision in decisions:
            match decision:
                case Brake(index=i, reason=reason, fault=False):
                    log.info(f'{self.joint_text(i)} held at state {self.step}: {reason}')
                case Brake(index=i, reason=reason):
                    log.warn(f'{self.joint_text(i)} braked at state {self.step}: {reason}')
                case Release(index=i):
                    log.info(f'{self.joint_text(i)} released at state {self.step}: '
                             f'module_{i + 1} answers')
                case Late(index=i, reason=reason):
                    log.warn(f'{self.joint_text(i)} held at state {self.step} (said once): '
                             f'{reason}; not braked, it is alive')
                case Held(modules=modules):
                    self.world.brake(self.joints_of(modules))
                case BrakedNow(modules=modules):
                    self.publish_braked(modules)
                case Paced(rate=rate, answered=answered, states=states, announce=announce):
                    self.follow_period()
                    if announce:
                        log.info(f'states at {rate:.1f} Hz (state_rate '
                                 f'{self.config.state_rate:g}): the modules answered '
                                 f'{100 * answered:.0f} % of the last {states} states')
                case Refused(index=i, reason=reason):
                    log.warn(f'module_{i + 1} answer refused (said once): {reason}')
                case Stalled(gap=gap) if self.sched is not None:  # the account over it
                    account = self.clock.read()
                    on_cpu, waiting = (None, None) if account is None else (
                        b - a for a, b in zip(self.sched, account, strict=True))
                    log.warn(stall_text(gap, on_cpu, waiting))
                case Advance(commands=commands):
                    self.max_gap = max(self.max_gap,
                                       self.world.step_exact(commands, self.config.dt))
                    self.step += 1
                    self.publish_state()
                case Drive(commands=commands, elapsed=elapsed):
                    self.started = self.started or time.monotonic_ns()
                    self.world.step_velocity(commands, seconds(elapsed))
                    self.step += 1
                    self.publish_state()
                case Publish(again=again, unmatched=unmatched):
                    if unmatched:
                        log.warn('startup_timeout: state 0 without every endpoint matched')
                    if not again:
                        self.started = time.monotonic_ns()
                        log.info(f'state 0 after {seconds(self.started - self.created):.2f} s')
                    self.publish_state()
                case Clamped(index=i, values=values, limit=limit):
                    shown = (f'{values[0]:.4g}' if self.dof == 1
                             else f'{[f"{v:.4g}" for v in values]}')
                    log.warn(f'module_{i + 1} command {shown} rad/s clamped to +-{limit:g}')
                case BadCommand(index=i, reason=reason):
                    log.error(f'module_{i + 1} command refused: {reason}')
                case GoalRefused(reason=reason, goal=goal):
                    log.error(f'goal refused: {reason}; keeping goal '
                              f'{point_text(self.rules.goal)}')
                    self.publish_goal_answer(goal, reason)
                case GoalTaken(goal=goal):
                    log.info(f'new goal {point_text(goal)}')
                    self.publish_goal()
                    self.publish_goal_answer(goal)
                case UnknownTopic(topic=topic, joint=joint):
                    log.error(f'command topic {topic} is for joint_{joint}, which this chain '
                              f'does not have (joint_1..joint_{self.n}): ignored')

    # messages out ---------------------------------------------------------------------------
    def publish_state(self):
        stamp = (time_of(ns(self.step * self.config.dt)) if self.lockstep
                 else self.get_clock().now().to_msg())
        theta, velocity = self.world.measured()
        if self.lockstep:
            self.clock_pub.publish(Clock(clock=stamp))
        header = Header(stamp=stamp, frame_id=topics.BASE_FRAME)
        self.last_key = ns_of(stamp)
        self.ticks += 1
        positions, velocities = theta.tolist(), velocity.tolist()
        self.state_pub.publish(JointState(
            header=header, name=self.names, position=positions, velocity=velocities
        ))
        self.effector_pub.publish(PointStamped(header=header,
                                               point=point_msg(self.world.effector())))
        if self.step % self.marker_every == 0:
            self.marker_pub.publish(self.markers(header, theta))
        self.rules.published(ns_of(stamp), time.monotonic_ns())

    def publish_description(self):
        """The chain's URDF (latched), as loaded into the engine, with today's speed limit."""
        self.description_pub.publish(String(
            data=self.world.description(self.config.max_joint_speed)))

    def publish_goal(self):
        self.goal_pub.publish(PointStamped(
            header=Header(stamp=self.get_clock().now().to_msg(), frame_id=topics.BASE_FRAME),
            point=point_msg(self.rules.goal),
        ))

    def publish_goal_answer(self, goal, refused=None):
        """The keeper's answer to a goal on /diagnostics (``mdc/goal``): OK taken, or WARN
        refused with the reason (the current goal kept); ``x``, ``y`` (``z``) are the goal as
        sent, exact, so that its sender (``mdc-goal``) knows the answer is to its goal."""
        shown, kept = point_text(goal), point_text(self.rules.goal)
        values = [KeyValue(key=axis, value=repr(float(v)))
                  for axis, v in zip('xyz'[:len(goal)], goal, strict=True)]
        if refused is None:
            level, message = DiagnosticStatus.OK, f'goal {shown} taken'
            values.append(KeyValue(key='answer', value='taken'))
        else:
            level, message = DiagnosticStatus.WARN, f'goal refused: {refused}; keeping goal {kept}'
            values += [KeyValue(key='answer', value='refused'),
                       KeyValue(key='reason', value=refused), KeyValue(key='kept', value=kept)]
        self.diagnostics_pub.publish(DiagnosticArray(
            header=Header(stamp=self.get_clock().now().to_msg()),
            status=[DiagnosticStatus(level=level, name=topics.GOAL_STATUS, message=message,
                                     values=values)]))

    def publish_braked(self, modules):
        braked = self.joints_of(modules)
        self.braked_pub.publish(JointState(
            header=Header(stamp=self.get_clock().now().to_msg(), frame_id=topics.BASE_FRAME),
            name=[self.names[j] for j in braked],
            position=[float(self.world.theta[j]) for j in braked],
        ))

    def report(self):
        """The physics' ``Report`` on /diagnostics (``mdc/physics``)."""
        report = self.rules.report(self.step)
        status = DiagnosticStatus(level=DIAGNOSTIC_LEVELS[report.level], name='mdc/physics',
                                  message=report.message,
                                  values=[KeyValue(key=k, value=str(v)) for k, v in
                                          report.values])
        self.diagnostics_pub.publish(DiagnosticArray(
            header=Header(stamp=self.get_clock().now().to_msg()), status=[status]))

    def markers(self, header, theta):
        """Links, joints (red: held) and goal, in metres (REP 103), as RViz draws them over
        the URDF's robot model; the /mdc topics are in the chain unit."""
        m = self.config.length_scale
        points = [point_msg(point, m) for point in self.chain.points(theta)]
        width = 0.03 * self.chain.reach * m
        blue = ColorRGBA(r=0.2, g=0.5, b=0.9, a=1.0)
        red = ColorRGBA(r=0.9, g=0.2, b=0.2, a=1.0)
        links = Marker(header=header, ns='mdc', id=0, type=Marker.LINE_STRIP, points=points,
                       color=blue)
        links.scale.x = width
        joints = Marker(header=header, ns='mdc', id=1, type=Marker.SPHERE_LIST,
                        points=points[:-1], colors=[red if b else blue for b in self.rules.held])
        joints.scale.x = joints.scale.y = joints.scale.z = 2.0 * width
        goal = Marker(header=header, ns='mdc', id=2, type=Marker.SPHERE,
                      color=ColorRGBA(r=0.1, g=0.8, b=0.2, a=0.8))
        goal.pose.position = point_msg(self.rules.goal, m)
        goal.pose.orientation.w = 1.0
        goal.scale.x = goal.scale.y = goal.scale.z = 2.0 * width
        for marker in (links, joints):
            marker.pose.orientation.w = 1.0
        return MarkerArray(markers=[links, joints, goal])

    # conversions ----------------------------------------------------------------------------
    def joints_of(self, modules):
        """0-based joints of ``modules`` ((n,) bool; both of a spatial module)."""
        return np.flatnonzero(np.repeat(modules, self.dof))

    def joint_text(self, i):
        return ', '.join(self.own[i])

    def state_label(self, key):
        """A lockstep stamp (ns) as a log reads it: 'state 105 (1.05 s)'."""
        return f'state {round(seconds(key) / self.config.dt)} ({seconds(key):.9g} s)'

    def markers_every(self):
        """States per /mdc/markers message (marker_rate is in Hz of sim time)."""
        c = self.config
        return max(1, round(1.0 / (c.marker_rate * c.dt) if self.lockstep
                            else c.state_rate / c.marker_rate))

    def follow_period(self):
        """Realtime: tick at the watchdog's period from now on."""
        self.tick_timer.timer_period_ns = self.rules.watchdog.period

    def destroy_node(self):
        if self.started is not None:
            elapsed = max(seconds(time.monotonic_ns() - self.started), 1e-9)
            gap = f', engine gap to eq. 1 pinned: max {self.max_gap:.3g} rad'
            r = self.rules
            # print: after a SIGINT the context (and /rosout) is already shut down
            print(f'[physics] {self.step} steps in {elapsed:.2f} s wall '
                  f'({self.ticks / elapsed:.1f} Hz){gap if self.lockstep else ""}; brakes '
                  f'{r.brakes}, late holds {r.lates}, refused answers {r.refused}',
                  file=sys.stderr, flush=True)
        self.world.close()
        super().destroy_node()


def main(args=None):
    run_nodes(lambda: [PhysicsNode()], 'events', args, name='physics')


if __name__ == '__main__':
    main()
