"""Physics node ``/mdc/physics``: the PyBullet chain, the clock of the run, and the watchdog.

It applies each module's latest command (clamped to ``max_joint_speed``, non-finite refused),
steps the world, and publishes ``/joint_states`` (names ``joint_1``..``joint_n``, or for the
spatial arm, ``dof_per_module`` 2, ``joint_<i>_yaw`` and ``joint_<i>_pitch`` per module; measured
angle and velocity; for observers, and for the modules in the ``global`` topology), in the
``neighbour`` topology each joint's own state on ``/mdc/module_<i>/joint_state`` (the encoder
of that joint alone, braked joints included: a neighbour routing around a dead module reads
its held angle there), ``/mdc/effector`` (from the engine's link frames), ``/mdc/markers``,
the braked joints on ``/mdc/braked``, in lockstep ``/clock``, and the chain's URDF on
``/robot_description`` (latched; the PyBullet body is loaded from the same text, see
``mdc_ros.urdf``), for robot_state_publisher and RViz. It also keeps the goal: it
reads goals from ``/mdc/goal`` (PointStamped) and ``/goal_pose`` (PoseStamped, RViz's "2D Goal
Pose", in metres as RViz clicks it), both with the standard tools' default QoS (reliable,
volatile), refuses a bad one by
name, and publishes the ``goal`` parameter and every goal it accepted on ``/mdc/current_goal``
(transient local), so a late joiner always gets the current one.

Each module answers a state with one command: a one-joint sensor_msgs/JointState on
``/mdc/module_<i>/command`` (``velocity`` rad/s; the spatial arm's names its two joints) stamped
with the state it answers. A braked module holds all of its joints. The spatial world runs
with gravity off (docs/spatial.md), whatever ``gravity`` says. The decisions
are the protocol's (``mdc_ros.protocol.watchdog``): this node feeds it the answers and its
timer's ticks, and carries out what it returns (brake, release, step, publish).

lockstep (default). The physics publishes state k stamped ``k * dt`` (sim time, also on
``/clock``) and advances only when every waited-for module has answered it with a command
stamped k (``Lockstep``); an answer to an older state is never applied. A live module that has
not answered within ``command_timeout`` (wall time) is braked and no longer waited for, until
it is heard again: then the next state waits for it, and its answer releases it. A module not
heard from since this physics started is *joining*, not dead: the barrier waits up to
``join_timeout`` for its first answer and sends the state again every ``command_timeout``
meanwhile. With every module braked, the held arm steps once per ``command_timeout``. Because a
velocity motor does not integrate exactly, each step drives the motors and steps the engine,
then pins the joints to eq. 1, ``theta + dt * command`` (``ChainWorld.step_exact``); the
engine's gap is tracked and logged at shutdown. Before state 0 it waits (up to
``startup_timeout``) until every module's command and state endpoints, and the /joint_states
readers of the nodes named in ``wait_for`` (the launcher passes ``monitor,launcher``), are
matched.

realtime. A timer steps the engine with the velocity motors by the wall time elapsed since the
previous tick and publishes the state stamped with the wall clock (``Realtime``): a joint is
held until its module's first fresh command; a command answering a state older than the silence
limit (``command_timeout`` on an unloaded machine), or not newer than the last applied one, is
refused (so a rogue publisher replaying old stamps releases nothing). A module whose answers
are all refused as too old is late: its joint is held, not braked; one silent for the silence
limit is braked. The timer ticks at ``state_rate`` while the modules keep up, and slower, down
to ``min_state_rate``, while they do not (backpressure, ``protocol.watchdog.Pacer``).
Commands are read keep-last-1 (``qos.NEWEST_ONLY``). Once a second the physics reports its rate,
the share of states answered and the late and braked modules on ``/diagnostics`` (``mdc/physics``);
achieved rates and its brakes, late holds and refused answers are logged at shutdown.

Faults and bad input. Detection rests on this watchdog alone (never on DDS participant leases): a
killed module is braked ``command_timeout`` after its last answer, in both modes (later on a loaded
machine, where the limit follows the observed turnarounds or tick gaps: ``protocol.watchdog``), and
a braked joint stays braked until its module answers again. A stall of the physics itself (its tick
late by more than ``protocol.watchdog.STALL``) sends no state, so no module is judged by it: each
gets ``command_timeout`` from the physics' return; a stall longer than ``command_timeout`` is
logged with the thread's scheduler account (on a CPU, waiting for one, blocked). A goal at the base
is refused (the current one is kept), a goal out of reach is taken and reported, a malformed or
non-finite command is refused and named once, and a command topic for a joint the chain does not
have (``module_<k>/command``, k > n) is named once in the log and ignored.
"""

import math
import os
import re
import sys
import threading
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, PoseStamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Header, String
from visualization_msgs.msg import Marker, MarkerArray

from ..interface import params, topics
from ..protocol import (
    BRAKED,
    JOINING,
    LATE,
    Advance,
    Brake,
    Late,
    Lockstep,
    Paced,
    Publish,
    Realtime,
    Refused,
    Release,
    Stalled,
)
from ..sim import ChainWorld
from ..urdf import chain_urdf
from . import qos
from .common import command_of, goal_of, point_msg, point_text, stamp_key, stamp_seconds, time_of
from .executors import ends_quietly_at_shutdown, run_nodes
from .params import declare, follow

ROGUE_CHECK_PERIOD = 1.0
"""s between two looks at the graph for command topics of joints that do not exist."""
COMMAND_TOPIC = re.compile(r'/module_(\d+)/command$')

WATCHDOG_PERIOD = 0.005
"""s between two lockstep watchdog ticks."""
DIAGNOSTICS_PERIOD = 1.0
"""s between two reports of the physics on /diagnostics (``mdc/physics``)."""


class ThreadClock:
    """The calling thread's scheduler account (Linux ``/proc/thread-self/schedstat``): seconds on
    a CPU and seconds runnable but waiting for one. It tells a physics stall caused by a loaded
    machine (waiting for a CPU) from one where the thread was blocked or asleep. Elsewhere, or
    when the kernel keeps no schedstat, both read as NaN."""

    def __init__(self):
        self.fd, self.thread = None, None

    def read(self):
        """(on_cpu_s, waiting_s) of the calling thread."""
        if self.thread != threading.get_native_id():  # the file names the thread that opens it
            if self.fd is not None:
                os.close(self.fd)
            self.thread = threading.get_native_id()
            try:
                self.fd = os.open('/proc/thread-self/schedstat', os.O_RDONLY)
            except OSError:
                self.fd = None
        if self.fd is not None:
            try:
                on_cpu, waiting = os.pread(self.fd, 128, 0).split()[:2]
                return 1e-9 * int(on_cpu), 1e-9 * int(waiting)
            except (OSError, ValueError):
                pass
        return math.nan, math.nan


def sim_stamp(step, dt):
    """The lockstep stamp of step ``step``: ``step * dt`` s as builtin_interfaces/Time."""
    return time_of(round(step * dt * 1e9))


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
                substeps=c.substeps, max_force=c.max_joint_force,
                gravity=c.gravity if self.dof == 1 else 0.0,  # spatial: off (docs/spatial.md)
                initial=c.initial, max_speed=c.max_joint_speed, dof_per_module=self.dof,
            )
        except ValueError as error:  # e.g. more links than the engine builds
            raise params.ConfigError(f'n_modules: {error}') from None
        self.goal = np.array(params.goal_vector(c), dtype=float)
        self.clock = ThreadClock()  # the ticking thread's: see log_stall()
        self.sched = None
        self.warned = set()
        self.step = 0
        self.max_gap = 0.0
        self.ticks = 0
        self.started = None
        self.state_pub = self.create_publisher(JointState, topics.JOINT_STATES, qos.EVERY_SAMPLE)
        self.neighbour = c.topology == 'neighbour'
        self.joint_pubs, self.joint_msgs = [], []
        if self.neighbour and self.config.joint_state_topics:
            self.joint_pubs = [self.create_publisher(JointState, topics.joint_state_topic(i + 1),
                                                     qos.LATCHED) for i in range(self.n)]
            self.joint_msgs = [JointState(name=list(own), position=[0.0] * self.dof,
                                          velocity=[0.0] * self.dof) for own in self.own]
        self.effector_pub = self.create_publisher(PointStamped, topics.EFFECTOR_TOPIC,
                                                  qos.EVERY_SAMPLE)
        self.marker_pub = self.create_publisher(MarkerArray, topics.MARKERS_TOPIC,
                                                qos.EVERY_SAMPLE)
        self.braked_pub = self.create_publisher(JointState, topics.BRAKED_TOPIC, qos.LATCHED)
        self.goal_pub = self.create_publisher(PointStamped, topics.CURRENT_GOAL_TOPIC, qos.LATCHED)
        self.clock_pub = self.create_publisher(Clock, topics.CLOCK_TOPIC, qos.NEWEST_ONLY)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS_TOPIC,
                                                     qos.TOOLS_DEFAULT)
        self.counts = dict.fromkeys(('brakes', 'lates', 'refused'), 0)
        self.description_pub = self.create_publisher(String, topics.DESCRIPTION_TOPIC,
                                                     qos.LATCHED)
        self.description_pub.publish(String(data=self.world.urdf))  # latched; again on change
        self.lockstep = c.mode == 'lockstep'
        now = time.monotonic()
        if self.lockstep:
            self.protocol = Lockstep(self.n, c.command_timeout, c.join_timeout,
                                     c.startup_timeout, WATCHDOG_PERIOD, now, self.state_label,
                                     self.dof)
        else:
            self.period = 1.0 / c.state_rate
            self.protocol = Realtime(self.n, c.command_timeout, self.period, self.dof,
                                     min_rate=min(c.min_state_rate, c.state_rate), now=now)
            self.last_tick = None
        self.marker_every = self.markers_every()
        self.held = self.protocol_held()
        self.braked = self.protocol.braked()
        self.world.brake(self.held_joints())  # realtime: held until first answered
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
        self.create_timer(ROGUE_CHECK_PERIOD, self.check_command_topics)
        self.create_timer(DIAGNOSTICS_PERIOD, self.report)
        self.publish_goal()
        self.publish_braked()
        if self.lockstep:
            self.create_timer(WATCHDOG_PERIOD, self.lockstep_tick)
        else:
            self.tick_timer = self.create_timer(self.period, self.realtime_tick)
        follow(self, self.config, self.on_parameters, self.refuse_parameter)
        arm = '' if self.dof == 1 else ', spatial (yaw and pitch per module, gravity off)'
        self.get_logger().info(
            f'{self.n} links {c.lengths} (x {c.length_scale} m){arm}, {c.mode}, dt {c.dt} s, '
            f'goal {point_text(self.goal)}'
        )

    # inputs ---------------------------------------------------------------------------------
    def log_once(self, key, text, level='warn'):
        if key in self.warned:
            return
        self.warned.add(key)
        # one call site per severity: rclpy refuses a call site that changes severity
        if level == 'error':
            self.get_logger().error(text)
        else:
            self.get_logger().warn(text)

    @ends_quietly_at_shutdown
    def on_command(self, i, msg):
        values, reason = command_of(msg, self.own[i])
        if reason:
            self.log_once(('bad', i, reason[:10]), f'module_{i + 1} command refused: {reason}',
                          'error')
            return
        limit = self.config.max_joint_speed
        if max(map(abs, values)) > limit:
            shown = f'{values[0]:.4g}' if self.dof == 1 else f'{[f"{v:.4g}" for v in values]}'
            self.log_once(('clamp', i), f'module_{i + 1} command {shown} rad/s clamped to '
                          f'+-{limit:g}')
            values = [float(np.clip(v, -limit, limit)) for v in values]
        value = values[0] if self.dof == 1 else values
        now = time.monotonic()
        if self.lockstep:
            self.carry_out(self.protocol.on_answer(i, stamp_key(msg.header.stamp), value, now))
        else:
            stamp = stamp_seconds(msg.header.stamp)
            age = stamp_seconds(self.get_clock().now().to_msg()) - stamp
            self.carry_out(self.protocol.on_answer(i, stamp, value, now, age))

    def markers_every(self):
        """States per /mdc/markers message (marker_rate is in Hz of sim time)."""
        c = self.config
        return max(1, round(1.0 / (c.marker_rate * c.dt) if self.lockstep
                            else c.state_rate / c.marker_rate))

    def refuse_parameter(self, name, _value):
        if name == 'state_rate' and self.lockstep:
            return 'only a realtime physics has a state rate (lockstep steps when every module ' \
                'answered)'
        if name == 'join_timeout' and not self.lockstep:
            return 'only the lockstep barrier waits for a joining module'
        return None

    def on_parameters(self, changed):
        """``ros2 param set``: max_joint_speed is read at each command; the watchdog's timeouts,
        the realtime period and the marker rate are set where they were derived."""
        c = self.config
        if 'max_joint_speed' in changed:  # the URDF's velocity limit says it too
            self.description_pub.publish(String(data=chain_urdf(
                c.lengths, c.link_mass, c.length_scale, c.max_joint_speed, c.max_joint_force)))
        if 'command_timeout' in changed:
            self.protocol.timeout = c.command_timeout
        if 'join_timeout' in changed:
            self.protocol.join_timeout = c.join_timeout
        if {'state_rate', 'min_state_rate'} & set(changed) and not self.lockstep:
            self.protocol.pacer.retarget(c.state_rate, c.min_state_rate)
            self.set_period(1.0 / c.state_rate)
        if {'state_rate', 'marker_rate'} & set(changed):
            self.marker_every = self.markers_every()

    @ends_quietly_at_shutdown
    def on_goal_pose(self, msg):
        """RViz's "2D Goal Pose": a PoseStamped in metres (REP 103), as the tool clicks it in
        the frame the URDF draws the arm in; taken in the chain unit."""
        self.on_goal(msg, 1.0 / self.config.length_scale)

    @ends_quietly_at_shutdown
    def on_goal(self, msg, scale=1.0):
        goal, reason = goal_of(msg, self.chain, scale)
        if goal is None:
            self.get_logger().error(f'goal refused: {reason}; keeping goal '
                                    f'{point_text(self.goal)}')
        elif not np.array_equal(goal, self.goal):
            self.goal = goal
            distance, reach = float(np.linalg.norm(goal)), self.chain.reach
            if distance > reach:
                self.get_logger().warn(
                    f'new goal {point_text(goal)} is out of reach ({distance:.4g} from '
                    f'the base, reach {reach:g}): the arm will stretch toward it and settle')
            else:
                self.get_logger().info(f'new goal {point_text(goal)}')
            self.publish_goal()

    def check_command_topics(self):
        """Name, once each, command topics for joints this chain does not have."""
        for topic, _ in self.get_topic_names_and_types():
            match = COMMAND_TOPIC.search(topic)
            if match and topic.startswith(self.get_namespace().rstrip('/') + '/') and not (
                1 <= int(match[1]) <= self.n
            ):
                self.log_once(('rogue', topic), f'command topic {topic} is for joint_{match[1]}, '
                              f'which this chain does not have (joint_1..joint_{self.n}): ignored',
                              'error')

    def state_label(self, key):
        """A lockstep stamp key as a log reads it: 'state 105 (1.05 s)'."""
        seconds = key[0] + 1e-9 * key[1]
        return f'state {round(seconds / self.config.dt)} ({seconds:.9g} s)'

    # the protocol's decisions -----------------------------------------------------------------
    def protocol_held(self):
        return self.protocol.braked() if self.lockstep else self.protocol.held()

    def carry_out(self, decisions):
        """Do what the protocol decided, in order."""
        for decision in decisions:
            if isinstance(decision, Brake):
                self.counts['brakes'] += 1
                self.get_logger().warn(f'{", ".join(self.own[decision.index])} braked at state '
                                       f'{self.step}: {decision.reason}')
            elif isinstance(decision, Release):
                self.get_logger().info(f'{", ".join(self.own[decision.index])} released at '
                                       f'state {self.step}: module_{decision.index + 1} answers')
            elif isinstance(decision, Late):
                self.counts['lates'] += 1
                self.log_once(('late', decision.index),
                              f'{", ".join(self.own[decision.index])} held at state '
                              f'{self.step} (said once): {decision.reason}; not braked, it is '
                              'alive')
            elif isinstance(decision, Paced):  # said when it slows, and when it is back
                slower = decision.rate < 1.0 / self.period
                self.set_period(1.0 / decision.rate)
                if slower or decision.rate == self.config.state_rate:
                    self.get_logger().info(
                        f'states at {decision.rate:.1f} Hz (state_rate '
                        f'{self.config.state_rate:g}): the modules answered '
                        f'{100 * decision.answered:.0f} % of the last {decision.states} states')
            elif isinstance(decision, Refused):
                self.counts['refused'] += 1
                self.log_once(('refused', decision.index),
                              f'module_{decision.index + 1} answer refused (said once): '
                              f'{decision.reason}')
            elif isinstance(decision, Stalled):
                self.log_stall(decision.gap)
            elif isinstance(decision, Advance):
                self.max_gap = max(self.max_gap,
                                   self.world.step_exact(decision.commands, self.config.dt))
                self.step += 1
                self.publish_state()
            elif isinstance(decision, Publish):
                if not decision.again:
                    self.started = time.monotonic()
                    self.get_logger().info(
                        f'state 0 after {self.started - self.protocol.created:.2f} s')
                self.publish_state()
            if isinstance(decision, Brake | Release | Late):
                self.update_brakes()

    def update_brakes(self):
        held, braked = self.protocol_held(), self.protocol.braked()
        if not np.array_equal(held, self.held):
            self.held = held
            self.world.brake(self.held_joints())
        if not np.array_equal(braked, self.braked):
            self.braked = braked
            self.publish_braked()

    def held_joints(self, modules=None):
        """0-based joints of the held modules (both of a spatial module), or of ``modules``
        ((n,) bool)."""
        modules = self.held if modules is None else modules
        return np.flatnonzero(np.repeat(modules, self.dof))

    def set_period(self, period):
        """Realtime: tick (step and publish) every ``period`` s from now on."""
        self.period = self.protocol.period = period
        self.tick_timer.timer_period_ns = round(period * 1e9)

    def report(self):
        """The physics on /diagnostics (``mdc/physics``), once per ``DIAGNOSTICS_PERIOD``: the
        state rate it holds against ``state_rate`` (realtime: paced by the answers), the share
        of states the modules answered, and the modules late, braked or joining."""
        c = self.config
        values = {'mode': c.mode, 'steps': self.step, 'brakes': self.counts['brakes'],
                  'refused_answers': self.counts['refused']}
        level, message = DiagnosticStatus.OK, 'running'
        if not self.lockstep:
            status = self.protocol.status
            rate, pacer = 1.0 / self.period, self.protocol.pacer
            names = {kind: ','.join(f'module_{i + 1}' for i, s in enumerate(status) if s == kind)
                     for kind in (LATE, BRAKED, JOINING)}
            values.update(state_rate_hz=f'{rate:.2f}', target_rate_hz=f'{c.state_rate:g}',
                          answered=f'{pacer.answered:.3f}', late=names[LATE],
                          braked=names[BRAKED], joining=names[JOINING],
                          lates=self.counts['lates'])
            if rate < c.state_rate - 1e-9 or names[LATE]:
                level = DiagnosticStatus.WARN
                message = (f'overloaded: states at {rate:.1f} Hz of {c.state_rate:g}, the '
                           f'modules answer {100 * pacer.answered:.0f} %'
                           + (f', late: {names[LATE]}' if names[LATE] else ''))
        status = DiagnosticStatus(level=level, name='mdc/physics', message=message,
                                  values=[KeyValue(key=k, value=str(v)) for k, v in
                                          values.items()])
        self.diagnostics_pub.publish(DiagnosticArray(
            header=Header(stamp=self.get_clock().now().to_msg()), status=[status]))

    def log_stall(self, gap):
        """A stall longer than ``command_timeout`` (one that can delay a detection or brake a
        live module) is logged with the thread's scheduler account over it."""
        if gap <= self.config.command_timeout or self.sched is None:
            return
        account = self.clock.read()
        on_cpu, waiting = (b - a for a, b in zip(self.sched, account, strict=True))
        blocked = gap - on_cpu - waiting
        why = ('not running' if math.isnan(waiting) else  # no schedstat here
               'the machine is overloaded' if waiting >= blocked else 'blocked or stopped')
        self.get_logger().warn(
            f'physics stalled {gap:.3f} s (on a CPU {on_cpu:.3f} s, waiting for one '
            f'{waiting:.3f} s, blocked or asleep {blocked:.3f} s): {why}; no module was '
            'judged meanwhile, and each has command_timeout from now to answer')

    # lockstep -------------------------------------------------------------------------------
    def endpoints(self):
        """``(ready, present)``: every endpoint state 0 needs is matched; per module, its own
        (its command, and its reader of ``/joint_states`` or, in the neighbour topology, of its
        own joint's state)."""
        readers = {
            info.node_name for info in self.get_subscriptions_info_by_topic(topics.JOINT_STATES)
        }
        others = [name.strip() for name in self.config.wait_for.split(',') if name.strip()]
        if self.neighbour and self.joint_pubs:
            reads = [pub.get_subscription_count() > 0 for pub in self.joint_pubs]
        elif self.neighbour:  # one container reads /joint_states for them all (in wait_for)
            reads = [True] * self.n
        else:
            reads = [f'module_{i + 1}' in readers for i in range(self.n)]
        present = [reads[i] and self.command_subs[i].get_publisher_count() > 0
                   for i in range(self.n)]
        # the graph can name a reader before our state writer has matched it (seen across two
        # hosts): state 0 would then be lost to it, so count the matched readers too
        wanted = len(others) + (0 if self.neighbour else self.n)
        matched = self.state_pub.get_subscription_count() >= wanted
        return matched and all(present) and all(name in readers for name in others), present

    @ends_quietly_at_shutdown
    def lockstep_tick(self):
        now = time.monotonic()
        ready = present = None
        if self.started is None:
            ready, present = self.endpoints()
        decisions = self.protocol.tick(now, ready, present)
        if ready is False and Publish() in decisions:  # state 0 at startup_timeout
            self.get_logger().warn('startup_timeout: state 0 without every endpoint matched')
        self.carry_out(decisions)
        self.sched = self.clock.read()

    # realtime -------------------------------------------------------------------------------
    @ends_quietly_at_shutdown
    def realtime_tick(self):
        now = time.monotonic()
        # the world advances by the wall time that really passed (a late tick moves further,
        # as hardware would), at most a few periods after a stall
        elapsed = min(now - (self.last_tick or now - self.period), 5.0 * self.period)
        self.last_tick = now
        self.started = self.started or now
        decisions, commands = self.protocol.tick(now)
        self.carry_out(decisions)
        self.sched = self.clock.read()
        self.world.step_velocity(commands, elapsed)
        self.step += 1
        self.publish_state()

    # outputs --------------------------------------------------------------------------------
    def stamp(self):
        if self.lockstep:
            return sim_stamp(self.step, self.config.dt)
        return self.get_clock().now().to_msg()

    def publish_state(self):
        stamp = self.stamp()
        theta, velocity = self.world.measured()
        if self.lockstep:
            self.clock_pub.publish(Clock(clock=stamp))
        header = Header(stamp=stamp, frame_id=topics.BASE_FRAME)
        self.ticks += 1
        positions, velocities = theta.tolist(), velocity.tolist()
        self.state_pub.publish(JointState(
            header=header, name=self.names, position=positions, velocity=velocities
        ))
        if self.dof == 1:
            for pub, msg, position, speed in zip(self.joint_pubs, self.joint_msgs, positions,
                                                 velocities, strict=False):
                msg.header = header
                msg.position[0], msg.velocity[0] = position, speed
                pub.publish(msg)
        else:  # the spatial arm: a module's two joints in its one message
            for i, (pub, msg) in enumerate(zip(self.joint_pubs, self.joint_msgs, strict=False)):
                msg.header = header
                msg.position[0], msg.position[1] = positions[2 * i], positions[2 * i + 1]
                msg.velocity[0], msg.velocity[1] = velocities[2 * i], velocities[2 * i + 1]
                pub.publish(msg)
        self.effector_pub.publish(PointStamped(header=header,
                                               point=point_msg(self.world.effector())))
        if self.step % self.marker_every == 0:
            self.marker_pub.publish(self.markers(header, theta))
        if self.lockstep:
            self.protocol.published(stamp_key(stamp), time.monotonic())

    def publish_goal(self):
        self.goal_pub.publish(PointStamped(
            header=Header(stamp=self.get_clock().now().to_msg(), frame_id=topics.BASE_FRAME),
            point=point_msg(self.goal),
        ))

    def publish_braked(self):
        held = self.held_joints(self.braked)
        self.braked_pub.publish(JointState(
            header=Header(stamp=self.get_clock().now().to_msg(), frame_id=topics.BASE_FRAME),
            name=[self.names[j] for j in held],
            position=[float(self.world.theta[j]) for j in held],
        ))

    def markers(self, header, theta):
        """Links, joints (red: braked) and goal, in metres (REP 103), as RViz draws them over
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
                        points=points[:-1], colors=[red if b else blue for b in self.held])
        joints.scale.x = joints.scale.y = joints.scale.z = 2.0 * width
        goal = Marker(header=header, ns='mdc', id=2, type=Marker.SPHERE,
                      color=ColorRGBA(r=0.1, g=0.8, b=0.2, a=0.8))
        goal.pose.position = point_msg(self.goal, m)
        goal.pose.orientation.w = 1.0
        goal.scale.x = goal.scale.y = goal.scale.z = 2.0 * width
        for marker in (links, joints):
            marker.pose.orientation.w = 1.0
        return MarkerArray(markers=[links, joints, goal])

    def destroy_node(self):
        if self.started is not None:
            elapsed = max(time.monotonic() - self.started, 1e-9)
            gap = f', engine gap to eq. 1 pinned: max {self.max_gap:.3g} rad'
            gap = gap if self.lockstep else ''
            # print: after a SIGINT the context (and /rosout) is already shut down
            counts = self.counts
            print(f'[physics] {self.step} steps in {elapsed:.2f} s wall '
                  f'({self.ticks / elapsed:.1f} Hz){gap}; brakes {counts["brakes"]}, late holds '
                  f'{counts["lates"]}, refused answers {counts["refused"]}', file=sys.stderr,
                  flush=True)
        self.world.close()
        super().destroy_node()


def main(args=None):
    run_nodes(lambda: [PhysicsNode()], 'events', args, name='physics')


if __name__ == '__main__':
    main()
