"""Physics node ``/mdc/physics``: the PyBullet chain, the clock of the run, and the watchdog.

In: each module's command on ``/mdc/module_<i>/command`` (a sensor_msgs/JointState of its
joints' velocities, stamped with the state it answers), goals on ``/mdc/goal`` (PointStamped)
and ``/goal_pose`` (PoseStamped in metres, RViz's "2D Goal Pose"), the modules' lifecycle on
``/diagnostics``. Out: ``/joint_states`` (one message per state, from which each module takes
its own joint), ``/mdc/effector``, ``/mdc/markers``, ``/mdc/braked``, in lockstep ``/clock``,
``/mdc/current_goal``, ``/mdc/arm`` (the arm's configuration, ``interface.arm``),
``/mdc/obstacles`` (the obstacles it has: a new set comes as the ``obstacles`` parameter) and
``/robot_description`` (all latched), and on ``/diagnostics`` the physics' report
(``mdc/physics``, also at once after each contact with an obstacle) and its answer to each goal
(``mdc/goal``).

Every rule is ``protocol.physics.Physics``'s (around ``protocol.watchdog``'s ``Lockstep`` or
``Realtime``), every log line too: this node converts messages and times (integer ns) into its
events and carries out what it returns. Lockstep steps the world by eq. 1 exactly
(``ChainWorld.step_exact``) and stamps state k ``k * dt``; realtime drives the servos by the
wall time elapsed and stamps states with the wall clock. The spatial world runs with gravity
off (docs/spatial.md).
"""

import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Header, MultiArrayDimension, MultiArrayLayout, String
from visualization_msgs.msg import MarkerArray

from ..core.reach import point_text
from ..interface import params, topics
from ..interface.arm import ARM_TOPIC, arm_text
from ..interface.params import Mode, Topology
from ..protocol import (
    Advance,
    BrakedNow,
    Derived,
    Drive,
    GoalRefused,
    GoalTaken,
    Held,
    Log,
    Paced,
    Publish,
    Stalled,
    command_values,
    stall_text,
)
from ..protocol.clock import SECOND, ns, seconds
from ..protocol.goal import frame_refusal
from ..protocol.physics import markers_every, physics_of
from ..sim.world import world_of
from . import qos
from .common import (
    goal_point,
    latched_publisher,
    log,
    module_lifecycle,
    ns_of,
    point_msg,
    status_array,
    time_of,
)
from .executors import ends_quietly_at_shutdown, run_nodes
from .markers import chain_markers, obstacle_markers
from .params import declare, follow
from .schedstat import ThreadClock

ROGUE_CHECK_PERIOD = SECOND
"""ns between two looks at the graph for command topics of joints that do not exist."""
WATCHDOG_PERIOD = ns(0.005)
"""ns between two lockstep watchdog ticks."""
REPORT_PERIOD = SECOND
"""ns between two reports of the physics on /diagnostics (``mdc/physics``)."""


class PhysicsNode(Node):
    """The world, stepped in lockstep with the modules or free running."""

    def __init__(self):
        super().__init__('physics')
        self.config = c = declare(self, params.PHYSICS, params.PHYSICS_DYNAMIC)
        self.n, self.dof = c.n_modules, c.dof_per_module
        self.chain = params.chain_of(c)
        self.names = topics.joint_names(self.n, self.dof)
        self.own = [topics.module_joints(self.names, i + 1, self.dof) for i in range(self.n)]
        self.world = world_of(c)
        self.lockstep = c.mode is Mode.LOCKSTEP
        self.rules = physics_of(c, self.chain, self.own, time.monotonic_ns(), WATCHDOG_PERIOD)
        self.started = None
        self.clock, self.sched = ThreadClock(), None  # the ticking thread's, for a stall
        self.ticks, self.max_gap = 0, 0.0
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
        self.arm_pub = self.create_publisher(String, ARM_TOPIC, qos.LATCHED)
        self.publish_arm()
        self.obstacles_pub = latched_publisher(self, Float64MultiArray, topics.OBSTACLES_TOPIC,
                                               qos.LATCHED, self.obstacles_msg)
        self.publish_obstacles()
        self.drawn = 0  # obstacle markers shown (a smaller set deletes the rest)
        self.marker_every = markers_every(self.config)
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
        self.create_timer(seconds(ROGUE_CHECK_PERIOD), self.check_command_topics)
        self.create_timer(seconds(REPORT_PERIOD), self.publish_report)
        self.publish_goal()
        self.publish_braked(self.rules.braked)
        self.tick_timer = self.create_timer(seconds(WATCHDOG_PERIOD) if self.lockstep
                                            else 1.0 / c.state_rate, self.tick)
        follow(self, self.config, lambda changed: (
            self.carry_out(self.rules.on_parameters(changed, self.config)), self.publish_arm()),
            lambda name, _value: self.rules.refuse(name),
            lambda: self.rules.parameter_context(self.world.measured()[0]))
        arm = '' if self.dof == 1 else ', spatial (yaw and pitch per module, gravity off)'
        self.get_logger().info(f'{self.n} links {c.lengths} (x {c.length_scale} m){arm}, '
                               f'{c.mode}, dt {c.dt} s, goal {point_text(self.rules.goal)}')

    # messages in ----------------------------------------------------------------------------
    @ends_quietly_at_shutdown
    def on_command(self, i, msg):
        values, fault, reason = command_values(msg.name, msg.velocity, self.own[i])
        if fault is not None:
            self.carry_out(self.rules.on_bad_command(i, fault, reason))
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
                                          frame_refusal(msg.header.frame_id)))

    @ends_quietly_at_shutdown
    def on_diagnostics(self, msg):
        """A module that says its lifecycle took it out: its joint is held now."""
        for status in msg.status:
            said = module_lifecycle(status)
            if said is not None:
                self.carry_out(self.rules.on_lifecycle(said.module, said.state, self.last_key,
                                                       said.arm))

    def check_command_topics(self):
        names = [topic for topic, _ in self.get_topic_names_and_types()]
        self.carry_out(self.rules.on_topics(names, self.get_namespace()))

    @ends_quietly_at_shutdown
    def tick(self):
        now = time.monotonic_ns()
        ready = present = None
        if self.rules.starting:
            ready, present = self.endpoints()
        self.carry_out(self.rules.tick(now, ready, present))
        self.sched = self.clock.read()

    def endpoints(self):
        """``startup_endpoints`` of the graph now."""
        readers = {info.node_name for info in
                   self.get_subscriptions_info_by_topic(topics.JOINT_STATES)}
        return self.rules.on_graph(readers,
                                   [sub.get_publisher_count() for sub in self.command_subs],
                                   self.state_pub.get_subscription_count(),
                                   self.config.wait_for, self.neighbour)

    # the protocol's decisions -----------------------------------------------------------------
    def carry_out(self, decisions):
        """Do what the protocol decided, in order."""
        for decision in decisions:
            match decision:
                case Log():
                    log(self.get_logger(), decision)
                case Held(modules=modules):
                    self.world.brake(self.joints_of(modules))
                case BrakedNow(modules=modules):
                    self.publish_braked(modules)
                case Paced():
                    self.follow_period()
                case Stalled(gap=gap) if self.sched is not None:  # the account over it
                    account = self.clock.read()
                    on_cpu, waiting = (None, None) if account is None else (
                        b - a for a, b in zip(self.sched, account, strict=True))
                    self.get_logger().warn(stall_text(gap, on_cpu, waiting))
                case Advance(commands=commands):
                    self.max_gap = max(self.max_gap,
                                       self.world.step_exact(commands, self.config.dt))
                    self.follow_limits()
                    self.follow_contacts()
                    self.publish_state()
                case Drive(commands=commands, elapsed=elapsed):
                    self.started = self.started or time.monotonic_ns()
                    self.world.step_velocity(commands, seconds(elapsed))
                    self.follow_limits()
                    self.follow_contacts()
                    self.publish_state()
                case Publish(again=again):
                    if not again:
                        self.started = time.monotonic_ns()
                    self.publish_state()
                case GoalRefused(answer=answer):
                    self.publish_status(answer, topics.GOAL_STATUS)
                case GoalTaken(answer=answer):
                    self.publish_goal()
                    self.publish_status(answer, topics.GOAL_STATUS)
                case Derived(description=description, period=period, markers=markers,
                             obstacles=obstacles):
                    if description:  # the URDF's velocity limit says it too
                        self.publish_description()
                    if period:
                        self.follow_period()
                    if markers:
                        self.marker_every = markers_every(self.config)
                    if obstacles:
                        self.world.set_obstacles(self.rules.obstacles)
                        self.publish_obstacles()

    def follow_limits(self):
        """Say what the world's joint limits clamped in the step just taken."""
        if self.world.limited.any():
            self.carry_out(self.rules.on_limited(np.flatnonzero(self.world.limited)))

    def follow_contacts(self):
        """Say the contacts with the obstacles that began in the step just taken, and report
        at once (so that the last report has every contact)."""
        if self.world.onsets:
            self.carry_out(self.rules.on_contacts(self.world.onsets))
            self.publish_report()

    # messages out ---------------------------------------------------------------------------
    def publish_state(self):
        stamp = (time_of(ns(self.rules.step * self.config.dt)) if self.lockstep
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
        if self.rules.step % self.marker_every == 0:
            circles, reach = self.rules.obstacles, self.chain.reach
            scale = self.config.length_scale
            self.marker_pub.publish(MarkerArray(markers=chain_markers(
                header, self.chain.points(theta), self.rules.goal, self.rules.held, scale, reach)
                + obstacle_markers(header, circles, scale,
                                   topics.OBSTACLE_HEIGHT_SHARE * reach * scale, self.drawn)))
            self.drawn = len(circles)
        self.rules.published(ns_of(stamp), time.monotonic_ns())

    def publish_description(self):
        """The chain's URDF (latched), as loaded into the engine, with today's speed limit."""
        self.description_pub.publish(String(
            data=self.world.description(self.config.max_joint_speed)))

    def publish_arm(self):
        """The arm's configuration (latched, ``interface.arm``): what a module started without
        it takes, and checks its own against."""
        self.arm_pub.publish(String(data=arm_text(self.config)))

    def obstacles_msg(self):
        """The obstacles the physics has (``topics.OBSTACLES_TOPIC``): the flat list ``x_1,
        y_1, r_1, ...``, chain unit, its layout K obstacles of 3 (``x_y_r``)."""
        count = len(self.rules.obstacles)
        return Float64MultiArray(layout=MultiArrayLayout(dim=[
            MultiArrayDimension(label='obstacle', size=count, stride=3 * count),
            MultiArrayDimension(label='x_y_r', size=3, stride=3)]),
            data=[float(v) for v in self.rules.obstacles.ravel()])

    def publish_obstacles(self):
        """The obstacles, latched, and sent again to each reader that matches later."""
        self.obstacles_pub.publish(self.obstacles_msg())

    def publish_report(self):
        self.publish_status(self.rules.report(self.world.contacts), 'mdc/physics')

    def publish_goal(self):
        self.goal_pub.publish(PointStamped(header=Header(
            stamp=self.get_clock().now().to_msg(), frame_id=topics.BASE_FRAME),
            point=point_msg(self.rules.goal)))

    def publish_status(self, report, name):
        self.diagnostics_pub.publish(status_array(report, name,
                                                  self.get_clock().now().to_msg()))

    def publish_braked(self, modules):
        braked = self.joints_of(modules)
        self.braked_pub.publish(JointState(
            header=Header(stamp=self.get_clock().now().to_msg(), frame_id=topics.BASE_FRAME),
            name=[self.names[j] for j in braked],
            position=[float(self.world.theta[j]) for j in braked],
        ))

    # conversions ----------------------------------------------------------------------------
    def joints_of(self, modules):
        """0-based joints of ``modules`` ((n,) bool; both of a spatial module)."""
        return np.flatnonzero(np.repeat(modules, self.dof))

    def follow_period(self):
        """Realtime: tick at the watchdog's period from now on."""
        self.tick_timer.timer_period_ns = self.rules.watchdog.period

    def destroy_node(self):
        if self.started is not None:  # print: after a SIGINT /rosout is already shut down
            elapsed = time.monotonic_ns() - self.started
            summary = self.rules.summary(elapsed, self.ticks, self.max_gap, self.world.contacts)
            print(f'[physics] {summary}', file=sys.stderr, flush=True)
        self.world.close()
        super().destroy_node()


def main(args=None):
    run_nodes(lambda: [PhysicsNode()], 'events', args, name='physics')


if __name__ == '__main__':
    main()
