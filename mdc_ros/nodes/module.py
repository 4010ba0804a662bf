"""Module node ``/mdc/module_<i>``: one MDC module, its own view and its own command.

It reads the goal (``current_goal``) and, by ``topology``, either the chain's joint states by
name (``global``: ``/joint_states``) or its own joint's state and its neighbours' relays
(``neighbour``: its own joint's entry of ``/joint_states``, read once per process and handed
to each module by ``local_bus.JointFeed``; ``module_<j>/relay/{goal,effector}``,
geometry_msgs/PointStamped with ``frame_id`` the frame the value is relative to and
``header.stamp`` the oldest joint state it was composed from; an empty ``frame_id`` is a sign of
life without a value; under law ``boost`` also ``module_<j>/relay/alignment_{up,down}``, the
chain's alignment sum as x + iy with the count in z). It publishes its command on
``module_<i>/command``: a sensor_msgs/JointState naming its joint(s), ``velocity`` rad/s,
stamped with the state it answers; that one message is the answer and the proof of life. In the
neighbour topology it also publishes its relays (two; four under ``boost``) and a status on
``/diagnostics``.

It is a managed (lifecycle) node, as ROS 2 drivers are: ``configure`` makes its publishers and
subscriptions, ``activate`` starts a fresh protocol (it answers), ``deactivate`` stops it (no
answer, no relay: the physics holds the joint as for a dead module, the neighbours route around
it), ``cleanup`` undoes ``configure``. With ``autostart`` (the default) it takes configure and
activate by itself at start; ``ros2 lifecycle set /mdc/module_<i> deactivate`` then
``activate`` takes it out and puts it back.

Every rule (which states it answers, the law, the relay, routing around dead neighbours, what
is logged) is ``protocol.module.ModuleProtocol``'s; this node converts messages to numbers,
calls it, and carries out what it returns. Its periodic checks run on the executor thread:
``Ticker`` only times them.
"""

import threading
import time
import traceback
import weakref

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from ..interface import params, topics
from ..interface.params import Mode, Topology
from ..protocol.clock import ns, seconds
from ..protocol.module import REPORT_PERIOD, Answer, ModuleProtocol, Subscribe, Unsubscribe
from ..protocol.neighbour import JOINT, Send
from ..protocol.report import Health, Log, Report, Severity
from . import qos
from .common import (
    DIAGNOSTIC_LEVELS,
    LIFECYCLE_KEY,
    goal_of,
    latched_publisher,
    ns_of,
    theta_by_name,
    time_of,
)
from .executors import ends_quietly_at_shutdown, run_nodes
from .local_bus import JointFeed, LocalBus, LocalReader
from .params import declare, follow

HOLD_PERIOD = 0.002
"""s between two looks for held relay values that are due (``relay_hold``, fault injection)."""
IDLE = ns(0.1)
"""ns between two looks of the ``Ticker`` when no module is active."""
SUCCESS, FAILURE = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE
ACTIVE = Report(Health.OK, 'active (lifecycle): answering', ((LIFECYCLE_KEY, 'active'),))
INACTIVE = Report(Health.WARN, 'inactive (lifecycle): not answering, its joint held',
                  ((LIFECYCLE_KEY, 'inactive'),))
"""What a module says on ``/diagnostics`` when its lifecycle takes it in or out."""


class Ticker:
    """One daemon thread per process that times every live module node's ``tick``: each
    ``tick_period`` it hands one task per executor (``executor.create_task``) that ticks every
    live module of that executor in turn, so the ticks run on the executor thread like every
    other callback (a container of 61 modules queues one task a period, not 61). Not a guard
    condition (rclpy 7.1.6's EventsExecutor refuses them) nor an executor timer (its timers
    were seen to stall 2-3 s when no other event came); docs/design-decisions.md has the
    measurements. What is queued is kept under the lock: no flag is shared unlocked."""

    _nodes = weakref.WeakSet()
    _lock = threading.Lock()
    _thread = None
    _queued = set()  # the executors with a tick task queued and not yet run

    @classmethod
    def add(cls, node):
        with cls._lock:
            cls._nodes.add(node)
            if cls._thread is None:
                cls._thread = threading.Thread(target=cls._run, args=(node.context,),
                                               name='module-ticker', daemon=True)
                cls._thread.start()

    @classmethod
    def remove(cls, node):
        with cls._lock:
            cls._nodes.discard(node)

    @classmethod
    def _run(cls, context):
        while context.ok():
            with cls._lock:
                nodes = list(cls._nodes)
            time.sleep(seconds(min([node.tick_period() for node in nodes], default=IDLE)))
            groups = {}
            for node in nodes:
                executor = node.executor
                if executor is not None and node.ticking():
                    groups.setdefault(executor, []).append(node)
            for executor, group in groups.items():
                cls._queue(executor, group)

    @classmethod
    def _queue(cls, executor, group):
        """One task on ``executor`` ticking ``group``, unless one is queued there already."""
        with cls._lock:
            if executor in cls._queued:
                return
            cls._queued.add(executor)
        try:
            executor.create_task(lambda: cls._tick(executor, group))
        except Exception:  # the executor is shutting down
            with cls._lock:
                cls._queued.discard(executor)

    @classmethod
    def _tick(cls, executor, group):
        with cls._lock:
            cls._queued.discard(executor)
        for node in group:
            node.tick()


class ModuleNode(LifecycleNode):
    """One MDC module (run with ``-r __node:=module_<i> -p index:=<i>``).

    ``node_options`` go to ``rclpy.node.Node`` (the container passes each module its own
    ``cli_args``, and the ``LocalBus`` its modules' relays travel on: ``bus``). Its parameters
    are declared and checked here: with ``autostart`` a bad one ends the process (exit code
    2); without, the node stays up, unconfigured, and refuses ``configure`` with the reason.
    The rest is made in the lifecycle transitions.
    """

    def __init__(self, bus=None, **node_options):
        super().__init__('module', **node_options)
        self.bus = bus
        self.protocol = None  # while active
        self.closed = False  # destroyed: a tick still queued does nothing
        self.hold_timer = None
        self.inactive_timer = None  # the inactive report's repetition
        self.goal_msg = None  # the latest /mdc/current_goal, for a protocol started later
        self.layout = None  # the joint names of the last usable /joint_states, as sent
        self.order = None  # where the chain's joints sit in that layout
        self.configured = []  # publishers and subscriptions made by configure
        self.reading = {}  # (Topic, module) -> the protocol's subscriptions (DDS or LocalBus)
        self.relay_pubs = {}
        self.own_reader = self.diagnostics_pub = None
        self.feed = None  # neighbour, a process of its own: its reader of /joint_states' feed
        self.wall_clock = True  # the ROS clock is the system clock (no sim time)
        self.carry = {Answer: self.publish_answer, Send: self.publish_relay, Log: self.log,
                      Subscribe: self.subscribe, Unsubscribe: self.unsubscribe,
                      Report: self.publish_report}
        values = declare(self, params.MODULE, params.MODULE_DYNAMIC, checked=False)
        try:
            self.config = params.check(values)
        except params.ConfigError as error:
            if values['autostart']:
                raise
            self.refused = f'configuration refused: {error}'
            self.get_logger().error(f'{self.refused}; configure fails until the node is '
                                    'started with parameters that pass')
            self.add_on_set_parameters_callback(
                lambda _: SetParametersResult(successful=False, reason=self.refused))
            return
        self.refused = None
        self.take(self.config)
        follow(self, self.config, self.on_parameters)
        if self.config.autostart:
            self.trigger_configure()
            if self.configured:
                self.trigger_activate()

    def take(self, c):
        """What follows from the checked parameters ``c``."""
        self.index = c.index
        self.chain = params.chain_of(c)
        self.dof = c.dof_per_module
        self.names = topics.joint_names(self.chain.n, self.dof)
        self.own = topics.module_joints(self.names, self.index, self.dof)
        if self.get_name() != f'module_{self.index}':
            self.get_logger().warn(f'node name {self.get_name()} does not match index '
                                   f'{self.index}; run with -r __node:=module_{self.index}')
        self.realtime = c.mode is Mode.REALTIME

    def make_protocol(self):
        c = self.config
        return ModuleProtocol(
            self.chain, self.index, law=params.law_of(c), topology=c.topology,
            realtime=self.realtime, dt=c.dt, gain=c.gain, command_timeout=ns(c.command_timeout),
            join_timeout=ns(c.join_timeout), delay_margin=c.delay_margin,
            relay_hold=ns(c.relay_hold), now=time.monotonic_ns())

    # lifecycle -----------------------------------------------------------------------------
    def transition(self, name, step):
        """Run ``step`` of transition ``name``: SUCCESS, or FAILURE with the reason logged
        (rclpy's state machine would swallow the exception)."""
        try:
            step()
        except params.ConfigError as error:
            self.get_logger().error(f'{name} failed: {error}')
            return FAILURE
        except Exception as error:
            self.get_logger().error(f'{name} failed: {error!r}\n{traceback.format_exc()}')
            return FAILURE
        return SUCCESS

    def on_configure(self, state):
        return self.transition('configure', self.configure)

    def on_activate(self, state):
        return self.transition('activate', self.activate)

    def on_deactivate(self, state):
        return self.transition('deactivate', self.deactivate)

    def on_cleanup(self, state):
        return self.transition('cleanup', self.cleanup)

    def on_shutdown(self, state):
        def shutdown():
            self.deactivate()
            self.cleanup()

        return self.transition('shutdown', shutdown)

    def configure(self):
        """Publishers and the subscriptions every protocol reads (goal, states)."""
        if self.refused:
            raise params.ConfigError(self.refused)
        made = []
        self.command_msg = JointState(header=Header(frame_id=topics.BASE_FRAME),
                                      name=list(self.own), velocity=[0.0] * self.dof)
        self.command_pub = self.create_publisher(JointState, topics.command_topic(self.index),
                                                 qos.EVERY_SAMPLE)
        made.append(self.command_pub)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS_TOPIC,
                                                     qos.TOOLS_DEFAULT)
        made.append(self.diagnostics_pub)
        made.append(self.create_subscription(PointStamped, topics.CURRENT_GOAL_TOPIC,
                                             self.on_goal, qos.LATCHED))
        if self.config.topology is Topology.NEIGHBOUR:
            made += self.setup_neighbour()
        else:
            made.append(self.create_subscription(JointState, topics.JOINT_STATES, self.on_state,
                                                 qos.state_reader(self.config.mode)))
        self.configured = made

    def activate(self):
        """A fresh protocol, as a restarted module has: it answers from the next state on."""
        self.wall_clock = not self.get_clock().ros_time_is_active
        self.protocol = self.make_protocol()
        self.carry_out(self.protocol.start())
        if self.goal_msg is not None:
            self.on_goal(self.goal_msg)
        Ticker.add(self)
        if self.inactive_timer is not None:
            self.destroy_timer(self.inactive_timer)
            self.inactive_timer = None
        self.publish_report(ACTIVE)
        self.get_logger().info('active: answering')

    def deactivate(self):
        """Stop answering and relaying; drop the protocol and its subscriptions."""
        if self.protocol is None:
            return
        Ticker.remove(self)
        self.protocol = None
        for key in list(self.reading):
            self.unsubscribe(Unsubscribe(key))
        if self.hold_timer is not None:
            self.destroy_timer(self.hold_timer)
            self.hold_timer = None
        self.forget_relays()
        self.publish_report(INACTIVE)  # and again each REPORT_PERIOD, for late readers
        self.inactive_timer = self.create_timer(
            seconds(REPORT_PERIOD), lambda: self.publish_report(INACTIVE))
        self.get_logger().info(f'inactive: not answering; the physics holds '
                               f'{", ".join(self.own)}')

    def cleanup(self):
        """Undo ``configure``."""
        if self.inactive_timer is not None:
            self.destroy_timer(self.inactive_timer)
            self.inactive_timer = None
        for entity in self.configured:
            if isinstance(entity, LocalReader):
                entity.destroy()
            elif entity in self.publishers:
                self.destroy_publisher(entity)
            else:
                self.destroy_subscription(entity)
        self.configured, self.relay_pubs = [], {}
        self.own_reader = self.diagnostics_pub = None

    def forget_relays(self):
        """This process's modules stop hearing this one's relays (they route around it)."""
        if self.relay_pubs and self.bus is not None and self.bus.carries(self.index):
            for topic in self.relay_pubs:
                self.bus.forget(topics.relay_topic(self.index, topic))

    def tick_period(self):
        protocol = self.protocol
        return IDLE if protocol is None else protocol.tick_period

    def setup_neighbour(self):
        """The relays' publishers and the reader of its own joint: the container's bus, or in a
        process of its own a bus of its joints fed by its own reader of ``/joint_states``."""
        i = self.index
        frames = self.make_protocol().frames  # the relays this module sends, each in its frame
        self.relay_msgs = {topic: PointStamped(header=Header(frame_id=frame))
                           for topic, frame in frames.items()}
        self.relay_values = {}  # topic -> (stamp, vector) last sent (its message filled lazily)
        self.relay_pubs = {topic: latched_publisher(
            self, PointStamped, topics.relay_topic(i, topic), qos.LATCHED,
            lambda topic=topic: self.last_relay(topic)) for topic in frames}
        made = list(self.relay_pubs.values())
        if self.bus is None:  # a process of its own: a bus that carries its joints alone
            self.bus = LocalBus((), joints=True)
            self.feed = JointFeed(self.bus, self.chain.n, self.dof,
                                  lambda _key, text: self.said(ModuleProtocol.malformed, text),
                                  watched=(i,))
        if self.feed is not None:  # else the container hands it its joint
            made.append(self.create_subscription(JointState, topics.JOINT_STATES,
                                                 self.on_states, qos.state_reader(
                                                     self.config.mode)))
        self.own_reader = self.bus.subscribe(
            topics.joint_state_topic(i),
            lambda stamp, theta: self.act(ModuleProtocol.on_own_state, ns_of(stamp), theta))
        return [*made, self.own_reader]

    def on_parameters(self, changed):
        """``ros2 param set``: hand the new values to the protocol."""
        c = self.config
        if self.protocol is None:  # inactive: the next protocol reads the new values
            return
        self.protocol.update(
            gain=c.gain, delay_margin=c.delay_margin, relay_hold=ns(c.relay_hold),
            command_timeout=ns(c.command_timeout) if 'command_timeout' in changed else None)

    # messages in ---------------------------------------------------------------------------
    def clock(self):
        """The stamping clock's time, ns (realtime: the ages of views; lockstep: unused): the
        system clock, which the ROS clock reads unless sim time drives it (``wall_clock``,
        looked at on each tick; ``now()`` makes a Time object per call, 3 % of a container's
        time)."""
        if not self.realtime:
            return 0
        return time.time_ns() if self.wall_clock else self.get_clock().now().nanoseconds

    def act(self, event, *args):
        """Feed the protocol ``event(protocol, *args, now, clock)`` (a ``ModuleProtocol``
        method) and carry out what it returns; nothing while inactive."""
        protocol = self.protocol
        if protocol is not None and not self.closed:
            self.carry_out(event(protocol, *args, time.monotonic_ns(), self.clock()))

    def said(self, event, *args):
        """The protocol's answer ``event(protocol, *args)`` to a message it only judges (no
        clock); nothing while inactive."""
        if self.protocol is not None:
            self.carry_out(event(self.protocol, *args))

    def on_goal(self, msg):
        self.goal_msg = msg
        goal, reason = goal_of(msg, self.chain)
        if goal is None:
            self.said(ModuleProtocol.refuse_goal, reason)
        else:
            self.act(ModuleProtocol.on_goal, goal)

    @ends_quietly_at_shutdown
    def on_state(self, msg):
        """``/joint_states`` (global topology), read by joint name."""
        if msg.name != self.layout:  # first state, or a new layout: look the names up once
            theta, reason = theta_by_name(msg, self.names)
            if theta is None:
                self.said(ModuleProtocol.malformed, reason)
                return
            index = {name: k for k, name in enumerate(msg.name)}
            self.layout, self.order = list(msg.name), [index[name] for name in self.names]
            unknown = sorted(set(msg.name) - set(self.names))
            if unknown:
                self.said(ModuleProtocol.unknown_joints, unknown)
        positions = msg.position
        if len(positions) != len(self.layout):
            self.said(ModuleProtocol.malformed,
                      f'{len(self.layout)} names but {len(positions)} positions')
            return
        self.act(ModuleProtocol.on_chain_state, ns_of(msg.header.stamp),
                 [positions[k] for k in self.order])

    @ends_quietly_at_shutdown
    def on_states(self, msg):
        """``/joint_states`` (neighbour topology, a process of its own): onto its bus of joints,
        from which it reads its own (``local_bus.JointFeed``)."""
        self.feed.on_states(msg)

    @ends_quietly_at_shutdown
    def on_relay(self, topic, module, msg):
        point = msg.point
        self.act(ModuleProtocol.on_relay, topic, module, msg.header.frame_id,
                 ns_of(msg.header.stamp), (point.x, point.y, point.z))

    def ticking(self):
        """Whether ``Ticker`` is to tick this node (active, not destroyed)."""
        return not self.closed and self.protocol is not None

    def tick(self):
        """The protocol's periodic checks, on the executor thread. An exception is logged here:
        one escaping a task takes the EventsExecutor down."""
        try:
            self.wall_clock = not self.get_clock().ros_time_is_active
            self.act(ModuleProtocol.tick)
        except Exception:
            if self.context.ok() and not self.closed:
                self.get_logger().error(f'tick failed:\n{traceback.format_exc()}')

    def on_hold_timer(self):
        if not self.closed and self.protocol is not None:
            self.carry_out(self.protocol.release_held(time.monotonic_ns()))

    # messages out --------------------------------------------------------------------------
    def carry_out(self, decisions):
        for decision in decisions:
            self.carry[type(decision)](decision)
        if self.hold_timer is None and self.protocol is not None and self.protocol.holding:
            self.hold_timer = self.create_timer(HOLD_PERIOD, self.on_hold_timer)
        if self.bus is not None:  # hand what went to modules of this process to them
            self.bus.deliver()

    def publish_answer(self, answer):
        self.command_msg.header.stamp = time_of(answer.stamp)
        for k, value in enumerate(answer.commands):  # the message is allocated once
            self.command_msg.velocity[k] = value
        self.command_pub.publish(self.command_msg)

    def last_relay(self, topic):
        """The last value sent on the ``topic`` relay, for a reader that has just matched; None
        before the first or while inactive (an inactive module is not to be heard)."""
        if self.protocol is None or topic not in self.relay_values:
            return None
        return self.relay_msg(topic)

    def relay_msg(self, topic):
        """The ``topic`` relay's message, filled with the last value sent on it."""
        msg = self.relay_msgs[topic]
        stamp, vector = self.relay_values[topic]
        msg.header.stamp = time_of(stamp)
        msg.point.x, msg.point.y, msg.point.z = (*vector, 0.0)[:3]  # planar: z = 0
        return msg

    def publish_relay(self, send):
        """One relay value, or a sign of life (no frame, no value): to the modules of this
        process through the ``LocalBus``, and on DDS unless only the bus's readers read it
        (the message is filled only then: most relays of a container never leave it)."""
        publisher = self.relay_pubs[send.topic]
        msg = None
        if send.vector is None:
            msg = PointStamped(header=Header(stamp=self.get_clock().now().to_msg()))
            value = ('', ns_of(msg.header.stamp), *(0.0,) * self.chain.dim)
        else:
            self.relay_values[send.topic] = (send.stamp, send.vector)
            value = (self.relay_msgs[send.topic].header.frame_id, send.stamp, *send.vector)
        if self.bus is not None and self.bus.carries(self.index):
            self.bus.post(topics.relay_topic(self.index, send.topic), value)
            if publisher.readers == 0:  # as of the last matched event: a reader just
                return  # matched gets the last value from that event (latched_publisher)
        publisher.publish(msg if msg is not None else self.relay_msg(send.topic))

    def subscribe(self, decision):
        topic, j = decision.key
        if topic == JOINT:  # a dead neighbour's joint: from the joint states it reads already
            self.reading[decision.key] = self.bus.subscribe(
                topics.joint_state_topic(j),
                lambda stamp, theta, j=j: self.act(ModuleProtocol.on_joint, j, ns_of(stamp),
                                                   theta))
        elif self.bus is not None and self.bus.carries(j):  # in this process
            self.reading[decision.key] = self.bus.subscribe(
                topics.relay_topic(j, topic),
                lambda frame, stamp, *point, topic=topic, j=j: self.act(
                    ModuleProtocol.on_relay, topic, j, frame, stamp, point))
        else:
            self.reading[decision.key] = self.create_subscription(
                PointStamped, topics.relay_topic(j, topic),
                lambda m, topic=topic, j=j: self.on_relay(topic, j, m), qos.LATCHED)

    def unsubscribe(self, decision):
        reader = self.reading.pop(decision.key)
        if isinstance(reader, LocalReader):
            reader.destroy()
        else:
            self.destroy_subscription(reader)

    def log(self, decision):
        # one call per severity: rclpy refuses two severities from one call site
        logger = self.get_logger()
        if decision.level is Severity.INFO:
            logger.info(decision.text)
        elif decision.level is Severity.WARN:
            logger.warning(decision.text)
        else:
            logger.error(decision.text)

    def publish_report(self, report):
        if self.diagnostics_pub is None:  # not configured
            return
        status = DiagnosticStatus(
            level=DIAGNOSTIC_LEVELS[report.level],
            name=f'mdc/module_{self.index}', message=report.message,
            hardware_id=','.join(self.own),
            values=[KeyValue(key=key, value=value) for key, value in report.values])
        self.diagnostics_pub.publish(DiagnosticArray(
            header=Header(stamp=self.get_clock().now().to_msg()), status=[status]))

    def destroy_node(self):
        Ticker.remove(self)
        self.closed = True
        readers = [*self.reading.values(), self.own_reader]
        for reader in readers:  # this process's relays: nothing more comes to this node
            if isinstance(reader, LocalReader):
                reader.destroy()
        self.forget_relays()
        super().destroy_node()


def main(args=None):
    run_nodes(lambda: [ModuleNode()], 'events', args, name='module')


if __name__ == '__main__':
    main()
