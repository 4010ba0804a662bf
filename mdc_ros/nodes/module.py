"""Module node ``/mdc/module_<i>``: one MDC module, its own view and its own command.

It reads the goal (``current_goal``) and, by ``topology``, the chain's joint states by name
(``global``: ``/joint_states``) or its own joint's state and its neighbours' relays
(``neighbour``: its joint's entry of ``/joint_states``, read once per process and handed to
each module by ``local_bus.JointFeed``; the relays, ``nodes.relays``). It publishes its command
on ``module_<i>/command``, a sensor_msgs/JointState of its joint(s)' ``velocity`` rad/s stamped
with the state it answers (the answer and the proof of life); in the neighbour topology also its
relays and a status on ``/diagnostics``.

Its arm (``n_modules``, ``lengths``, its mode, topology, law, ...) is the physics' too: the
physics publishes it on ``/mdc/arm`` (``interface.arm``). A module started without
``n_modules`` or ``lengths`` waits for it and takes from it every value it was not given; a
module whose own values contradict it is refused by name (unconfigured, or with ``autostart``
exit code 2), and the physics applies none of its answers.

A managed node, as ROS 2 drivers are: ``configure`` makes its endpoints, ``activate`` starts a
fresh protocol, ``deactivate`` stops it (the physics holds its joint, the neighbours route
around it), ``cleanup`` undoes ``configure``; with ``autostart`` (the default) it configures
and activates itself. Every rule is ``protocol.module``'s (``module_protocol``, the module of
its topology), ``protocol.lifecycle.ModuleLifecycle``'s and, for the arm,
``protocol.arm_fit.ArmFit``'s: this node makes the endpoints, converts messages into their
events and carries out what they return. ``ticker.Ticker`` times its periodic checks, which run
on the executor thread.
"""

import time
import traceback

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from rcl_interfaces.msg import SetParametersResult
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Header, String

from ..core.obstacles import obstacles_of
from ..core.secondary import secondary_acts
from ..interface import params, topics
from ..interface.arm import ARM_TOPIC, MUST_AGREE, arm_text
from ..interface.params import Mode, Topology
from ..protocol.arm_fit import ArmFit, Configure, Configured, Refuse, Unconfigure, Wait
from ..protocol.clock import ns, seconds
from ..protocol.lifecycle import Lifecycle, ModuleLifecycle
from ..protocol.module import Answer, Subscribe, Unsubscribe, module_protocol
from ..protocol.neighbour import Send
from ..protocol.report import Log, Report
from . import qos
from .common import ChainReader, goal_of, log, ns_of, status_array, time_of
from .executors import end_refused, ends_quietly_at_shutdown, run_nodes
from .local_bus import JointFeed, LocalBus, LocalReader
from .managed import ManagedNode
from .params import declare, follow
from .relays import Relays
from .ticker import IDLE, Ticker

HOLD_PERIOD = ns(0.002)
"""ns between two looks for held relay values that are due (``relay_hold``, fault injection)."""


class ModuleNode(ManagedNode):
    """One MDC module (run with ``-r __node:=module_<i> -p index:=<i>``).

    ``node_options`` go to ``rclpy.node.Node`` (the container passes each module its own
    ``cli_args``, and the ``LocalBus`` its modules' relays travel on: ``bus``; the container
    hands each module the arm, ``on_arm``). Its parameters are declared (``declare_all``) and
    checked (``protocol.arm_fit.ArmFit``) at once or, when it waits for the arm, once the arm is
    known.
    """

    def __init__(self, bus=None, **node_options):
        super().__init__('module', **node_options)
        self.bus = self.container_bus = bus  # a process of its own: its own, from configure
        self.protocol = self.config = None  # while active; once its parameters are known
        self.closed = False  # destroyed: a tick still queued does nothing
        self.hold_timer = None  # while the protocol holds relay values (relay_hold)
        self.goal_msg = None  # the latest /mdc/current_goal, for a protocol started later
        self.configured = []  # publishers and subscriptions made by configure
        self.relays = self.feed = self.diagnostics_pub = None
        self.wall_clock = True  # the ROS clock is the system clock (no sim time)
        self.carry = {Answer: self.publish_answer, Log: lambda d: log(self.get_logger(), d),
                      Report: self.publish_report, Wait: self.wait, Configure: self.declare_all,
                      Configured: self.set_up, Unconfigure: self.unconfigure,
                      Refuse: self.refuse}
        given = self._parameter_overrides  # what its command line and params files set
        self.arm_fit = ArmFit({name: p.value for name, p in given.items()}, bus is not None)
        if bus is None:  # a container reads the arm once for its modules (``on_arm``)
            self.create_subscription(String, ARM_TOPIC, self.on_arm, qos.LATCHED)
        self.carry_each(self.arm_fit.start())

    # the arm's configuration (``protocol.arm_fit``) --------------------------------------
    def on_arm(self, msg):
        """``/mdc/arm``: waiting, the module takes what it was not given from it; configured, it
        checks its own values against it and is refused when they contradict it."""
        if not self.closed:
            self.carry_each(self.arm_fit.on_arm(msg.data))

    def wait(self, waiting):
        """Not configurable until the arm comes: ``configure`` fails with the reason."""
        self.lifecycle = ModuleLifecycle(waiting.index, (), waiting.reason)

    def declare_all(self, configure):
        """Declare its parameters (``configure.defaults`` for those it was not given) and hand
        them to ``ArmFit`` to check."""
        values = declare(self, params.MODULE, params.MODULE_DYNAMIC, checked=False,
                         defaults=configure.defaults)
        self.carry_each(self.arm_fit.declared(values))

    def set_up(self, configured):
        """Set up for the checked config, then configure and activate with ``autostart``."""
        self.config = c = configured.config
        self.index, self.chain, self.dof = c.index, params.chain_of(c), c.dof_per_module
        self.obstacles = obstacles_of(c.obstacles)  # then /mdc/obstacles' (``on_obstacles``)
        self.names = topics.joint_names(self.chain.n, self.dof)
        self.realtime = c.mode is Mode.REALTIME
        self.own = topics.module_joints(self.names, self.index, self.dof)
        self.lifecycle = ModuleLifecycle(self.index, self.own, arm=arm_text(c, MUST_AGREE))
        if self.get_name() != f'module_{self.index}':
            self.get_logger().warn(f'node name {self.get_name()} does not match index '
                                   f'{self.index}; run with -r __node:=module_{self.index}')
        follow(self, self.config, self.on_parameters)
        Ticker.add(self)
        if c.autostart:
            self.trigger_configure()
            if self.configured:
                self.trigger_activate()

    def unconfigure(self, _):
        """Back to unconfigured by the transitions it is allowed."""
        if self.lifecycle.state is Lifecycle.ACTIVE:
            self.trigger_deactivate()
        if self.lifecycle.state is Lifecycle.INACTIVE:
            self.trigger_cleanup()

    def refuse(self, refusal):
        """Unconfigured from now on: ``configure`` and ``ros2 param set`` fail with the reason;
        a process of its own ends with the refusal's exit code."""
        self.add_on_set_parameters_callback(
            lambda _: SetParametersResult(successful=False, reason=refusal.reason))
        self.lifecycle = ModuleLifecycle(refusal.index, (), refusal.reason)
        if refusal.exit_code is not None:  # ``end_refused``'s code, EXIT_BAD_CONFIG
            end_refused(self, self.get_name(), refusal.reason)

    def make_protocol(self):
        c = self.config
        return module_protocol(
            self.chain, self.index, law=params.law_of(c), topology=c.topology,
            realtime=self.realtime, dt=c.dt, gain=c.gain, command_timeout=ns(c.command_timeout),
            join_timeout=ns(c.join_timeout), delay_margin=c.delay_margin,
            relay_hold=ns(c.relay_hold), now=time.monotonic_ns(), limits=params.limits(c),
            k_null=c.k_null, obstacles=self.obstacles)

    # lifecycle (``ManagedNode`` makes each a transition) ----------------------------------
    def configure(self):
        """Publishers and the subscriptions every protocol reads (goal, states)."""
        self.carry_out(self.lifecycle.configure())
        self.command_msg = JointState(header=Header(frame_id=topics.BASE_FRAME),
                                      name=list(self.own), velocity=[0.0] * self.dof)
        self.command_pub = self.create_publisher(JointState, topics.command_topic(self.index),
                                                 qos.EVERY_SAMPLE)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS_TOPIC,
                                                     qos.TOOLS_DEFAULT)
        made = [self.command_pub, self.diagnostics_pub, self.create_subscription(
            PointStamped, topics.CURRENT_GOAL_TOPIC, self.on_goal, qos.LATCHED)]
        c = self.config
        if secondary_acts(c.k_null, self.dof, params.limits(c), c.obstacles):
            made.append(self.create_subscription(Float64MultiArray, topics.OBSTACLES_TOPIC,
                                                 self.on_obstacles, qos.LATCHED))
        states = qos.state_reader(self.config.mode)
        if self.config.topology is Topology.GLOBAL:
            self.by_name = ChainReader(self.names)
            made.append(self.create_subscription(JointState, topics.JOINT_STATES,
                                                 self.on_state, states))
        else:  # its relays, and its own joint: the container's bus, or a bus of its own
            if self.container_bus is None:  # a process of its own: it reads /joint_states
                self.bus = LocalBus((), joints=True)
                self.feed = JointFeed(self.bus, self.chain.n, self.dof, lambda _key, text: (
                    self.said('malformed', text)), watched=(self.index,))
                made.append(self.create_subscription(JointState, topics.JOINT_STATES,
                                                     self.on_states, states))
            self.relays = Relays(self, self.bus, self.index, self.make_protocol().frames,
                                 self.chain.dim, self.act)
            self.carry.update({Send: self.relays.send, Subscribe: self.relays.subscribe,
                               Unsubscribe: self.relays.unsubscribe})
            made.append(self.bus.subscribe(
                topics.joint_state_topic(self.index), lambda stamp, theta: self.act(
                    'on_own_state', ns_of(stamp), theta)))
        self.configured = made

    def activate(self):
        """A fresh protocol, as a restarted module has: it answers from the next state on."""
        self.wall_clock = not self.get_clock().ros_time_is_active
        self.protocol = self.make_protocol()
        if self.relays is not None:
            self.relays.active = True
        self.carry_out(self.protocol.start())
        if self.goal_msg is not None:
            self.on_goal(self.goal_msg)
        self.carry_out(self.lifecycle.activate())

    def deactivate(self):
        """Stop answering and relaying; drop the protocol and its subscriptions."""
        if self.protocol is None:
            return
        self.protocol = None
        self.stop_holding()
        if self.relays is not None:
            self.relays.active = False
            self.relays.stop_reading()
            self.relays.forget()
        self.carry_out(self.lifecycle.deactivate(time.monotonic_ns()))

    def cleanup(self):
        """Undo ``configure``."""
        if self.relays is not None:
            self.relays.destroy()
        for entity in self.configured:
            if isinstance(entity, LocalReader):
                entity.destroy()
            elif entity in self.publishers:
                self.destroy_publisher(entity)
            else:
                self.destroy_subscription(entity)
        self.configured, self.relays, self.diagnostics_pub = [], None, None
        self.carry_out(self.lifecycle.cleanup())

    def on_parameters(self, changed):
        """``ros2 param set``: hand the new values to the protocol (inactive: the next protocol
        reads them)."""
        c = self.config
        if self.protocol is not None:
            self.protocol.update(
                gain=c.gain, delay_margin=c.delay_margin, relay_hold=ns(c.relay_hold),
                k_null=c.k_null,
                command_timeout=ns(c.command_timeout) if 'command_timeout' in changed else None)

    # messages in ---------------------------------------------------------------------------
    def clock(self):
        """The stamping clock's time, ns (realtime: for the ages of views): the system clock
        while sim time is off (``wall_clock``, looked at on each tick; ``now()`` makes a Time
        object per call, 3 % of a container's time)."""
        if not self.realtime:
            return 0
        return time.time_ns() if self.wall_clock else self.get_clock().now().nanoseconds

    def act(self, event, *args):
        """Feed the protocol its event named ``event`` (``protocol.event(*args, now, clock)``)
        and carry out what it returns; nothing while inactive."""
        protocol = self.protocol
        if protocol is not None and not self.closed:
            self.carry_out(getattr(protocol, event)(*args, time.monotonic_ns(), self.clock()))

    def said(self, event, *args):
        """The protocol's answer ``protocol.event(*args)`` to a message it only judges (no
        clock); nothing while inactive."""
        if self.protocol is not None:
            self.carry_out(getattr(self.protocol, event)(*args))

    def on_goal(self, msg):
        self.goal_msg = msg
        goal, reason = goal_of(msg, self.chain)
        if goal is None:
            self.said('refuse_goal', reason)
        else:
            self.act('on_goal', goal)

    def on_obstacles(self, msg):
        """``/mdc/obstacles``: the physics' obstacles, for this protocol and the next."""
        if self.protocol is not None:
            self.said('on_obstacles', list(msg.data))
            self.obstacles = self.protocol.obstacles
            return
        try:
            self.obstacles = obstacles_of(list(msg.data))
        except ValueError as error:
            self.get_logger().error(f'obstacles refused: {error}; keeping '
                                    f'{len(self.obstacles)} obstacle(s)')

    @ends_quietly_at_shutdown
    def on_state(self, msg):
        """``/joint_states`` (global topology), read by joint name."""
        theta, reason, unknown = self.by_name.read(msg)
        if unknown:
            self.said('unknown_joints', unknown)
        if theta is None:
            self.said('malformed', reason)
        else:
            self.act('on_chain_state', ns_of(msg.header.stamp), theta)

    @ends_quietly_at_shutdown
    def on_states(self, msg):
        """``/joint_states`` onto its own bus of joints (``local_bus.JointFeed``)."""
        self.feed.on_states(msg)

    def tick_period(self):  # ns, for ``Ticker``
        return IDLE if self.protocol is None else self.protocol.tick_period

    def ticking(self):
        """Whether ``Ticker`` is to tick this node (not destroyed; active, or inactive with a
        status to repeat)."""
        return not self.closed and (self.protocol is not None or self.lifecycle.ticking)

    def tick(self):
        """The protocol's and the lifecycle's periodic checks, on the executor thread. An
        exception is logged here: one escaping a task takes the EventsExecutor down."""
        try:
            self.wall_clock = not self.get_clock().ros_time_is_active
            self.act('tick')
            if self.lifecycle.ticking:
                self.carry_out(self.lifecycle.tick(time.monotonic_ns()))
            if self.protocol is None or not self.protocol.holding:  # not from its own
                self.stop_holding()  # callback: no timer left running once holding ends
        except Exception:
            if self.context.ok() and not self.closed:
                self.get_logger().error(f'tick failed:\n{traceback.format_exc()}')

    def stop_holding(self):
        """The hold timer, gone (from a tick or a transition, never from its own callback)."""
        if self.hold_timer is not None:
            self.destroy_timer(self.hold_timer)
            self.hold_timer = None

    # messages out --------------------------------------------------------------------------
    def carry_each(self, decisions):
        for decision in decisions:
            self.carry[type(decision)](decision)

    def carry_out(self, decisions):
        self.carry_each(decisions)
        if self.hold_timer is None and self.protocol is not None and self.protocol.holding:
            self.hold_timer = self.create_timer(seconds(HOLD_PERIOD),
                                                lambda: self.act('release_held'))
        if self.bus is not None:  # hand what went to modules of this process to them
            self.bus.deliver()

    def publish_answer(self, answer):
        self.command_msg.header.stamp = time_of(answer.stamp)
        for k, value in enumerate(answer.commands):  # the message is allocated once
            self.command_msg.velocity[k] = value
        self.command_pub.publish(self.command_msg)

    def publish_report(self, report):
        if self.diagnostics_pub is not None:  # configured
            self.diagnostics_pub.publish(status_array(
                report, f'mdc/module_{self.index}', self.get_clock().now().to_msg(),
                ','.join(self.own)))

    def destroy_node(self):
        Ticker.remove(self)
        self.closed = True
        if self.relays is not None:  # this process's relays: nothing more comes to this node
            self.relays.stop_reading()
            self.relays.forget()
        for entity in self.configured:
            if isinstance(entity, LocalReader):
                entity.destroy()
        super().destroy_node()


def main(args=None):
    run_nodes(lambda: [ModuleNode()], 'events', args, name='module')


if __name__ == '__main__':
    main()
