"""Module node ``/mdc/module_<i>``: one process per module, its own view, its own command.

What it reads depends on ``topology``:

- ``neighbour`` (the default): its own joint's state (``module_<i>/joint_state``), the goal, and
  its neighbours' relays (``protocol.neighbour``): module i - 1's goal relay (the goal relative
  to joint i) and module i + 1's effector relay (the effector relative to joint i + 1). It sends
  its own two relays on ``module_<i>/relay/goal`` and ``module_<i>/relay/effector``
  (geometry_msgs/PointStamped, ``frame_id`` the frame at the joint the value is relative to,
  ``header.stamp`` the oldest joint state it was composed from; an empty ``frame_id`` is a sign
  of life without a value). It never reads ``/joint_states`` and knows no other joint's angle:
  while a neighbour is silent it routes around it (its held joint's state and the next live
  module's relay). In realtime it reports the age of its information on ``/diagnostics``.
- ``global``: the chain's joint states by name (``/joint_states``) and the goal; the module
  runs the chain's forward kinematics itself.

Either way it computes its own error with the core's per-module law (neighbour:
``core.relay.view_error`` of the relayed values; global: ``core.scalar_view.ScalarView``)
and publishes the command of its ``law`` (in realtime at the gain its own loop clock allows:
``core.delay.LoopClock``, ``delay_margin``; the paper's ``p``:
``command = gain * error``; ``pi`` and ``pid`` keep their integral and filter in the module,
advanced once per joint state it answers; ``boost`` needs the chain's alignment matrix and runs
in the global topology only, docs/laws.md) (rad/s) on ``/mdc/module_<i>/command``: a one-joint
sensor_msgs/JointState (``name = [joint_<i>]``, ``velocity = [command]``) whose ``header.stamp``
is the stamp of the joint state it answers (neighbour, realtime: the oldest state its view was
composed from). That one message is the answer and its proof: the
physics' lockstep waits for it, and it tells anyone how fresh a module's answer is.

The spatial arm (``dof_per_module`` 2, docs/spatial.md; law p): a module owns two joints,
``joint_<i>_yaw`` and ``joint_<i>_pitch``. In the neighbour topology its joint state names both
and its relays are 3-vectors (``core.relay.spatial_*``, PointStamped's z); in the global one it
reads the 2n joints from ``/joint_states`` and computes its two errors with
``core.scalar_view.SpatialView`` (``core.spatial.module_errors`` as scalar arithmetic: 16 us at
n = 3, against 0.67 ms through numpy). Either way it answers with one message that names its two
joints, ``velocity = [gain * yaw error, gain * pitch error]``.

The loop is event-driven in both modes: every joint state is answered inside its callback (no
timer, no polling), so in realtime the command rate is the physics node's state rate and the
state->command latency is one callback. The callback is lean, because at 100 Hz and tens of
modules on two cores it is the whole budget: the joint order of the states is looked up once
per name layout (not per message), the law is scalar arithmetic on the few floats it needs, and
the outgoing message is allocated once. ``main`` spins the node on rclpy's EventsExecutor
(``nodes.executors``), about a third of the SingleThreadedExecutor's CPU per message here.

Nothing it does not trust reaches a command: malformed joint states and non-finite goals are
skipped with a log line. Without a goal a module does not answer at all (it has no law to
compute: an answer of 0 would be a command the law never gave, and a restarted module once so
held its joint for a second before the latched goal arrived, which broke lockstep's eq. 1); its
joint stays held until it answers.

Faults. Which states it answers, and when the physics counts as gone, are the protocol's rules
(``mdc_ros.protocol.module.StateGate``): a joint state older than the last one answered is
skipped as stale (unless the physics has been silent for ``command_timeout``: then it restarted
and its clock with it); in realtime so is one older than ``command_timeout``. When no joint
state has arrived for two ``command_timeout`` the module says once that the physics is gone and
sends nothing until states come back; it does not spin meanwhile (a 10 Hz check in a thread of
its own, ``SilenceWatch``, nothing else). A goal at the base is refused (module 1 could never
see it); a goal on this module's own joint leaves it without a view: it holds and says so.
"""

import collections
import math
import threading
import time
import weakref

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from ..core.delay import LoopClock
from ..core.law import DEGENERATE_DISTANCE
from ..core.laws import ModuleLaw, boost_term
from ..core.reach import joints_at
from ..core.scalar_view import ScalarView, SpatialView
from ..interface import params, topics
from ..protocol import StateGate
from ..protocol.neighbour import (
    EFFECTOR,
    GOAL,
    JOINT,
    ROUTE_AFTER,
    Again,
    Back,
    Command,
    Lost,
    Neighbourhood,
    Send,
    frame_before,
)
from . import qos
from .common import (
    goal_of,
    ns_of,
    point_text,
    stamp_seconds,
    theta_by_name,
    time_of,
)
from .executors import ends_quietly_at_shutdown, run_nodes
from .local_bus import LocalReader
from .params import declare, follow

HOLD_PERIOD = 0.002
"""s between two looks for held relay values that are due (``relay_hold``, fault injection)."""
PHYSICS_CHECK_PERIOD = 0.1
"""s between two checks that joint states still arrive (the physics is alive)."""
DIAGNOSTICS_PERIOD = 1.0
"""s between two reports of a neighbour module on /diagnostics."""
AGES_KEPT = 2000
"""How many commands' information ages a module keeps for its p50 / p99."""
RETIRE_AFTER = 5.0
"""s a subscription the relay no longer reads is kept (its messages ignored) before it is
destroyed: routing around a module again soon after it came back then needs no new endpoint.
Each new endpoint is announced to every participant; a saturated 24-module run that created and
destroyed them 25 times a second spent its CPU on discovery and fell to 1 Hz."""



def routing_period(command_timeout):
    """s between the relay's routing checks: two per base silence limit (``ROUTE_AFTER`` of
    ``command_timeout``), so a keep-alive, due after a third of it, goes out within 5/6 of it;
    at most ``PHYSICS_CHECK_PERIOD``. (Four per limit were a third of an idle module's CPU at
    n = 48. A route around a dead neighbour may then come after the physics' command_timeout:
    the modules blocked behind it repeat their last command meanwhile, ``Again``, and are held
    as late, not braked.)"""
    return min(PHYSICS_CHECK_PERIOD, ROUTE_AFTER * command_timeout / 2.0)


class SilenceWatch:
    """One daemon thread per process that runs every live module node's ``watch`` (its physics
    silence check each ``PHYSICS_CHECK_PERIOD`` s; in the neighbour topology also its routing
    check and keep-alives, every ``node.watch_period`` s).

    Not an executor timer: with rclpy 7.1.6's EventsExecutor, a module's 10 Hz timer was seen
    not to fire for 2-3 s after the physics died (1 run in 8 of the physics-death fault test, 3
    of 4 modules), when no other event reached the executor; the outage was then named 2-3 s
    late instead of after 0.5 s. The check and a node's state callback share the last state's
    arrival time and the "physics lost" flag under the node's ``lock``: without it, a
    state arriving at the end of an outage once made the check say "physics gone?" a second
    time between the callback's clearing of the flag and its update of the arrival time.
    """

    _nodes = weakref.WeakSet()
    _lock = threading.Lock()
    _thread = None

    @classmethod
    def add(cls, node):
        with cls._lock:
            cls._nodes.add(node)
            if cls._thread is None:
                cls._thread = threading.Thread(target=cls._run, args=(node.context,),
                                               name='silence-watch', daemon=True)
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
            time.sleep(min([PHYSICS_CHECK_PERIOD] + [node.watch_period for node in nodes]))
            for node in nodes:
                try:
                    node.watch(time.monotonic())
                except Exception:  # a node being destroyed, or the context going down
                    pass


class ModuleNode(Node):
    """One MDC module (run with ``-r __node:=module_<i> -p index:=<i>``).

    ``node_options`` go to ``rclpy.node.Node`` (the container passes each module its own
    ``cli_args``, and the ``LocalBus`` its modules' relays travel on: ``bus``).
    """

    def __init__(self, bus=None, **node_options):
        super().__init__('module', **node_options)
        self.bus = bus
        self.config = declare(self, params.MODULE, params.MODULE_DYNAMIC)
        self.index = self.config.index
        self.chain = params.chain_of(self.config)
        self.dof = self.config.dof_per_module
        self.names = topics.joint_names(self.chain.n, self.dof)
        self.own = topics.module_joints(self.names, self.index, self.dof)
        if self.get_name() != f'module_{self.index}':
            self.get_logger().warn(
                f'node name {self.get_name()} does not match index {self.index}; '
                f'run with -r __node:=module_{self.index}'
            )
        self.goal = None
        self.law = params.law_of(self.config)
        self.controller = ModuleLaw(self.law, self.config.dt if self.config.mode == 'lockstep'
                                    else None, max_step=self.config.command_timeout)
        self.unanswered = None  # global topology: (theta, stamp) of a state heard before a goal
        # the law as scalar arithmetic (core.scalar_view): a few microseconds per state
        self.view = (ScalarView if self.dof == 1 else SpatialView)(self.chain, self.index)
        self.layout = None  # the joint names of the last usable state, as sent
        self.order = None  # where joint_1 .. joint_n sit in that layout
        self.command_msg = JointState(header=Header(frame_id=topics.BASE_FRAME),
                                      name=list(self.own), velocity=[0.0] * self.dof)
        self.warned = set()
        self.gate = StateGate(self.config.command_timeout, self.config.mode == 'realtime')
        # realtime: the state period and the view's age this module sees, and the gain that
        # keeps its loop stable there (core.delay.delay_safe_gain; delay_margin 0: off)
        self.loop = LoopClock(self.chain.n, self.config.delay_margin)
        self.lock = threading.Lock()  # the gate and the relay, against SilenceWatch's thread
        self.hood = None  # the neighbour relay (neighbour topology)
        self.closed = False  # destroyed: SilenceWatch's thread does nothing more
        self.watch_period = PHYSICS_CHECK_PERIOD
        self.next_physics_check = 0.0
        self.command_pub = self.create_publisher(
            JointState, topics.command_topic(self.index), qos.EVERY_SAMPLE
        )
        self.create_subscription(PointStamped, topics.CURRENT_GOAL_TOPIC, self.on_goal,
                                 qos.LATCHED)
        if self.config.topology == 'neighbour':
            self.setup_neighbour()
        else:
            self.create_subscription(JointState, topics.JOINT_STATES, self.on_state,
                                     qos.state_reader(self.config.mode))
        follow(self, self.config, self.on_parameters)
        SilenceWatch.add(self)

    def on_parameters(self, changed):
        """``ros2 param set``: the gain is read at each command; a new command_timeout goes to
        the state gate, the law's longest step, the relay's silence limit and the routing
        check's period."""
        if 'delay_margin' in changed:
            self.loop.margin = self.config.delay_margin
        if 'command_timeout' in changed:
            timeout = self.config.command_timeout
            with self.lock:
                self.gate.timeout = timeout
                self.controller.max_step = timeout  # realtime: the longest integration step
                if self.hood is not None:
                    self.hood.silence = ROUTE_AFTER * timeout
                    self.watch_period = routing_period(timeout)

    # neighbour topology ---------------------------------------------------------------------
    def setup_neighbour(self):
        c, i = self.config, self.index
        now = time.monotonic()
        self.hood = Neighbourhood(
            c.lengths, i, strict=c.mode == 'lockstep', silence=ROUTE_AFTER * c.command_timeout,
            join_silence=0.5 * c.join_timeout, limit=DEGENERATE_DISTANCE * self.chain.reach,
            now=now, spatial=self.dof == 2)
        self.watch_period = routing_period(c.command_timeout)
        frames = {GOAL: frame_before(i + 1), EFFECTOR: frame_before(i)}
        self.relay_pubs = {kind: self.create_publisher(PointStamped, topics.relay_topic(i, kind),
                                                       qos.LATCHED)
                           for kind in self.hood.topics}
        self.relay_msgs = {kind: PointStamped(header=Header(frame_id=frames[kind]))
                           for kind in self.hood.topics}
        self.held = collections.deque()  # (due, Send) while relay_hold holds them
        self.hold_timer = None
        self.reading = {}  # (kind, module) -> subscription
        self.retired = {}  # (kind, module) -> (subscription, monotonic time it was retired)
        self.ages = collections.deque(maxlen=AGES_KEPT)  # (goal age, effector age), s
        self.next_report = now + DIAGNOSTICS_PERIOD
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS_TOPIC,
                                                     qos.TOOLS_DEFAULT)
        if self.bus is not None and self.bus.joints:  # the container hands it its joint
            self.own_reader = self.bus.subscribe(topics.joint_state_topic(i), self.own_state)
        else:
            self.create_subscription(JointState, topics.joint_state_topic(i), self.on_own_state,
                                     qos.LATCHED)
        self.update_reading()

    def update_reading(self):
        """Read exactly the topics the relay wants (called under ``self.lock``); a reader no
        longer wanted is retired first (``RETIRE_AFTER``), and revived if wanted again."""
        wanted = self.hood.wanted()
        now = time.monotonic()
        for key in [key for key in self.reading if key not in wanted]:
            self.retired[key] = (self.reading.pop(key), now)
        for key in sorted(wanted - set(self.reading)):
            if key in self.retired:
                self.reading[key] = self.retired.pop(key)[0]
                continue
            kind, j = key
            if kind == JOINT and self.bus is not None and self.bus.joints:
                self.reading[key] = self.bus.subscribe(
                    topics.joint_state_topic(j), lambda stamp, theta, j=j: self.joint_value(
                        j, stamp, theta))
            elif kind == JOINT:
                self.reading[key] = self.create_subscription(
                    JointState, topics.joint_state_topic(j), lambda m, j=j: self.on_joint(j, m),
                    qos.LATCHED)
            elif self.bus is not None and self.bus.carries(j):  # in this process
                self.reading[key] = self.bus.subscribe(
                    topics.relay_topic(j, kind),
                    lambda *value, kind=kind, j=j: self.relay_value(kind, j, *value))
            else:
                self.reading[key] = self.create_subscription(
                    PointStamped, topics.relay_topic(j, kind),
                    lambda m, kind=kind, j=j: self.on_relay(kind, j, m), qos.LATCHED)

    def drop_retired(self, now):
        """Destroy the readers retired ``RETIRE_AFTER`` s ago (called under ``self.lock``)."""
        for key, (subscription, since) in list(self.retired.items()):
            if now - since >= RETIRE_AFTER:
                del self.retired[key]
                if isinstance(subscription, LocalReader):
                    subscription.destroy()
                else:
                    self.destroy_subscription(subscription)

    def module_angles(self, msg, module):
        """Module ``module``'s joint state (``module_<j>/joint_state``): its finite angle, or the
        spatial arm's (yaw, pitch); None (named once) when it is not that."""
        names = topics.module_joints(self.names, module, self.dof)
        if list(msg.name) != names or len(msg.position) != len(names) or not all(
                map(math.isfinite, msg.position)):
            what = f'one finite position of {names[0]}' if self.dof == 1 else (
                f'finite positions of {names}')
            self.skip(f'expected {what}, got names {list(msg.name)} and positions '
                      f'{list(msg.position)}')
            return None
        return float(msg.position[0]) if self.dof == 1 else tuple(map(float, msg.position))

    @ends_quietly_at_shutdown
    def on_own_state(self, msg):
        theta = self.module_angles(msg, self.index)
        if theta is not None:
            self.own_state(msg.header.stamp, theta)

    def own_state(self, header_stamp, theta):
        """This module's joint at ``header_stamp`` (builtin_interfaces/Time): ``theta`` rad
        (the spatial arm's (yaw, pitch)), finite, from DDS (``on_own_state``) or from the
        container's ``LocalBus``."""
        stamp = stamp_seconds(header_stamp)
        age = 0.0
        if self.gate.realtime:
            age = stamp_seconds(self.get_clock().now().to_msg()) - stamp
        now = time.monotonic()
        with self.lock:
            if self.closed:
                return
            gate = self.gate.on_state(stamp, now, age)
            if gate.answer:
                self.loop.on_state(stamp)
                decisions = self.hood.on_own(ns_of(header_stamp), theta, now)
                self.carry_out(decisions)
        self.deliver()
        if not gate.answer:
            self.warn_once(gate.key, f'joint state skipped: {gate.skipped}')
        elif gate.resumed_after is not None:
            self.get_logger().info(f'joint states resume after {gate.resumed_after:.2f} s: '
                                   'commanding again')

    @ends_quietly_at_shutdown
    def on_relay(self, kind, j, msg):
        self.relay_value(kind, j, msg.header.frame_id, ns_of(msg.header.stamp), msg.point.x,
                         msg.point.y, msg.point.z)

    def relay_value(self, kind, j, frame_id, stamp, *point):
        """Module ``j``'s relay of ``kind``: ``frame_id``, stamp (ns) and point (x, y, z; the
        planar relay's z is not read), from DDS (``on_relay``) or from this container's
        ``LocalBus``."""
        expected = frame_before(j + 1) if kind == GOAL else frame_before(j)
        value = tuple(point[:self.chain.dim])
        if frame_id == '':
            value = None  # a sign of life, no value yet
        elif frame_id != expected:
            self.warn_once(('frame', kind, j), f'module_{j} {kind} relay in frame '
                           f"'{frame_id}', expected '{expected}': ignored")
            return
        elif not all(map(math.isfinite, value)):
            self.warn_once(('relay nan', kind, j), f'module_{j} {kind} relay {value} is not '
                           'finite: ignored')
            return
        self.act(lambda: self.hood.on_value(kind, j, stamp, value, time.monotonic()))

    @ends_quietly_at_shutdown
    def on_joint(self, j, msg):
        theta = self.module_angles(msg, j)
        if theta is not None:
            self.joint_value(j, msg.header.stamp, theta)

    def joint_value(self, j, header_stamp, theta):
        """Joint ``j``'s state (a neighbour's held joint, while routing around it)."""
        stamp = ns_of(header_stamp)
        self.act(lambda: self.hood.on_value(JOINT, j, stamp, theta, time.monotonic()))

    def act(self, decide):
        """Carry out ``decide()``'s decisions under the node lock, then hand what went to
        modules of this process to them (``deliver``)."""
        with self.lock:
            if self.closed:
                return
            self.carry_out(decide())
        self.deliver()

    def deliver(self):
        """Hand the relays posted on the ``LocalBus`` to their readers (never under the node
        lock: a reader takes its own)."""
        if self.bus is not None:
            self.bus.deliver()

    def carry_out(self, decisions):
        """Publish what the relay decided (called under ``self.lock``)."""
        for decision in decisions:
            if isinstance(decision, Send):
                self.send(decision)
            elif isinstance(decision, Command):
                self.answer_neighbour(decision)
            elif isinstance(decision, Again):  # blocked: the last answer again, as a sign of life
                self.command_pub.publish(self.command_msg)
            elif isinstance(decision, Lost):
                heard = 'never heard' if decision.never else 'silent'
                self.get_logger().warn(
                    f'module_{decision.module} {heard} for {decision.silence:.2f} s: routed '
                    f"around (through joint_{decision.module}'s own state); now reading "
                    f'{self.reading_text()}')
                self.update_reading()
            elif isinstance(decision, Back):
                self.get_logger().info(f'module_{decision.module} heard again: routed through '
                                       f'it again; now reading {self.reading_text()}')
                self.update_reading()

    def send(self, decision):
        """One relay value, or a sign of life (no frame, no value), on its topic: to the
        modules of this process through the ``LocalBus`` and on DDS, where the DDS publish is
        skipped when the bus carries it and no one else reads it (called under ``self.lock``).
        With ``relay_hold`` (fault injection) a value goes out that much later, in order."""
        hold = self.config.relay_hold
        if (hold > 0.0 or self.held) and decision.vector is not None:  # in order
            self.held.append((time.monotonic() + hold, decision))
            if self.hold_timer is None:
                self.get_logger().warn(f'fault injection: each relay value held {hold:g} s '
                                       'before it is sent (relay_hold)')
                self.hold_timer = self.create_timer(HOLD_PERIOD, self.send_held)
            return
        self.publish_relay(decision)

    def publish_relay(self, decision):
        """``send`` without the hold (called under ``self.lock``)."""
        publisher = self.relay_pubs[decision.topic]
        local = self.bus is not None and self.bus.carries(self.index)
        if decision.vector is None:
            stamp = self.get_clock().now().to_msg()
            value = ('', ns_of(stamp), *(0.0,) * self.chain.dim)
        else:
            value = (self.relay_msgs[decision.topic].header.frame_id, decision.stamp,
                     *decision.vector)
        if local:
            self.bus.post(topics.relay_topic(self.index, decision.topic), value)
            if publisher.get_subscription_count() == 0:
                return
        if decision.vector is None:
            publisher.publish(PointStamped(header=Header(stamp=stamp)))
            return
        msg = self.relay_msgs[decision.topic]
        msg.header.stamp = time_of(decision.stamp)
        msg.point.x, msg.point.y, msg.point.z = (*decision.vector, 0.0)[:3]  # planar: z = 0
        publisher.publish(msg)

    def send_held(self):
        """Send the held relay values that are due (``relay_hold``)."""
        with self.lock:
            if self.closed:
                return
            now = time.monotonic()
            while self.held and (self.held[0][0] <= now or self.config.relay_hold == 0.0):
                self.publish_relay(self.held.popleft()[1])
        self.deliver()

    def reading_text(self):
        names = {GOAL: 'relay/goal', EFFECTOR: 'relay/effector', JOINT: 'joint_state'}
        return ', '.join(f'module_{j}/{names[kind]}' for kind, j in sorted(
            self.hood.wanted(), key=lambda key: (key[1], key[0])))

    def answer_neighbour(self, decision):
        if decision.no_view == GOAL and self.goal is not None:
            self.warn_once(('on joint', self.goal), f'goal {point_text(self.goal)} lies on '
                           f'joint_{self.index}: module_{self.index} has no view of it and '
                           'holds (command 0)')
        elif decision.no_view:
            self.warn_once(('no view', decision.no_view), f'the {decision.no_view} lies on '
                           f'joint_{self.index}: module_{self.index} has no view of it and holds '
                           '(command 0)')
        gain = self.config.gain
        if self.gate.realtime:
            now = ns_of(self.get_clock().now().to_msg())
            goal_age = 1e-9 * (now - min(decision.goal_stamp, now))
            effector_age = 1e-9 * (now - min(decision.effector_stamp, now))
            self.ages.append((goal_age, effector_age))
            self.loop.on_view(max(goal_age, effector_age))
            gain = self.loop.gain(gain)
        if self.dof == 2:  # law p (params.spatial_refusals): the errors are 0 without a view
            commands = [gain * error for error in decision.error]
        else:
            commands = [self.controller.command(decision.error, 1e-9 * decision.stamp,
                                                gain, hold=bool(decision.no_view))]
        if not all(map(math.isfinite, commands)):  # cannot happen with validated inputs
            self.warn_once('nan', f'non-finite command {commands} not sent')
            return
        self.command_msg.header.stamp = time_of(decision.stamp)
        for k, value in enumerate(commands):
            self.command_msg.velocity[k] = value
        self.command_pub.publish(self.command_msg)

    def report(self):
        """This module's neighbour status on /diagnostics: whom it reads, whom it routes
        around, and (realtime) the age of its information, p50 and p99 in ms (called under
        ``self.lock``)."""
        dead = sorted(self.hood.dead)
        reading = self.reading_text()
        ages = np.array(self.ages) if self.ages else np.zeros((0, 2))
        values = [KeyValue(key='topology', value='neighbour'),
                  KeyValue(key='reading', value=reading),
                  KeyValue(key='routed_around', value=','.join(f'module_{j}' for j in dead)),
                  KeyValue(key='route_arounds', value=str(self.hood.route_arounds))]
        if self.gate.realtime:
            period = self.loop.period()
            values += [KeyValue(key='state_period_ms',
                                value='' if period is None else f'{1e3 * period:.3f}'),
                       KeyValue(key='view_delay_periods', value=str(self.loop.delay())),
                       KeyValue(key='gain_in_use',
                                value=f'{self.loop.gain(self.config.gain):.6g}')]
        if len(ages):
            for column, side in enumerate(('goal', 'effector')):
                p50, p99 = np.percentile(1e3 * ages[:, column], [50, 99])
                values += [KeyValue(key=f'{side}_age_p50_ms', value=f'{p50:.3f}'),
                           KeyValue(key=f'{side}_age_p99_ms', value=f'{p99:.3f}')]
            values.append(KeyValue(key='age_samples', value=str(len(ages))))
        level = DiagnosticStatus.WARN if dead else DiagnosticStatus.OK
        message = (f'routing around {", ".join(f"module_{j}" for j in dead)}' if dead
                   else 'neighbours heard')
        status = DiagnosticStatus(level=level, name=f'mdc/module_{self.index}', message=message,
                                  hardware_id=','.join(self.own), values=values)
        self.diagnostics_pub.publish(DiagnosticArray(
            header=Header(stamp=self.get_clock().now().to_msg()), status=[status]))

    def warn_once(self, key, text):
        if key not in self.warned:
            self.warned.add(key)
            self.get_logger().warn(text)

    def on_goal(self, msg):
        goal, reason = goal_of(msg, self.chain)
        if goal is None:
            kept = 'none' if self.goal is None else point_text(self.goal)
            self.get_logger().error(f'goal refused: {reason}; keeping goal {kept}')
            return
        self.goal = tuple(map(float, goal))  # floats: the law runs on plain floats
        self.get_logger().info(f'goal {point_text(goal)}')
        # a state heard before the goal (a module starting while the physics waits for it in
        # lockstep) is answered now: no next state comes until it is
        if self.hood is not None:
            self.act(lambda: self.hood.on_goal(self.goal, time.monotonic()))
        elif self.unanswered is not None:
            theta, stamp = self.unanswered
            self.unanswered = None
            self.answer(theta, stamp)

    def skip(self, reason):
        self.warn_once(('state', reason), f'joint state skipped: {reason}')

    @ends_quietly_at_shutdown
    def on_state(self, msg):
        if msg.name != self.layout:  # first state, or a new layout: look the names up once
            theta, reason = theta_by_name(msg, self.names)
            if theta is None:
                self.skip(reason)
                return
            index = {name: k for k, name in enumerate(msg.name)}
            self.layout, self.order = list(msg.name), [index[name] for name in self.names]
            unknown = sorted(set(msg.name) - set(self.names))
            if unknown:
                self.warn_once(('unknown', tuple(unknown)),
                               f'joint state names {unknown} are no joint of this chain: ignored')
        positions = msg.position
        if len(positions) != len(self.layout):
            self.skip(f'{len(self.layout)} names but {len(positions)} positions')
            return
        theta = [positions[k] for k in self.order]
        if not all(map(math.isfinite, theta)):
            self.skip(f'non-finite positions {theta}')
            return
        stamp = stamp_seconds(msg.header.stamp)
        age = 0.0
        if self.gate.realtime:
            age = stamp_seconds(self.get_clock().now().to_msg()) - stamp
        with self.lock:  # against SilenceWatch's thread (check_physics)
            gate = self.gate.on_state(stamp, time.monotonic(), age)
        if not gate.answer:
            self.warn_once(gate.key, f'joint state skipped: {gate.skipped}')
            return
        if gate.resumed_after is not None:
            self.get_logger().info(f'joint states resume after {gate.resumed_after:.2f} s: '
                                   'commanding again')
        if self.gate.realtime:
            self.loop.on_state(stamp)
            self.loop.on_view(age)
        self.answer(theta, msg.header.stamp)

    def watch(self, now):
        """SilenceWatch's call: the physics check, and the neighbour relay's routing check,
        keep-alives and report."""
        if now >= self.next_physics_check:
            self.next_physics_check = now + PHYSICS_CHECK_PERIOD
            self.check_physics()
        if self.hood is None:
            return
        with self.lock:
            if self.closed:
                return
            self.carry_out(self.hood.check(now))
            self.drop_retired(now)
            if now >= self.next_report:
                self.next_report = now + DIAGNOSTICS_PERIOD
                self.report()
        self.deliver()

    def check_physics(self):
        # under the lock: a state arriving meanwhile either comes first (no silence) or sees the
        # outage and says the states resume; never both a fresh state and a second "gone"
        with self.lock:
            if self.closed:
                return
            silence = self.gate.check(time.monotonic())
        if silence is not None:
            self.get_logger().warn(
                f'no joint state for {silence:.2f} s (command_timeout '
                f'{self.config.command_timeout:g} s): physics gone? no commands until it returns'
            )

    def destroy_node(self):
        SilenceWatch.remove(self)
        with self.lock:  # SilenceWatch's thread may be publishing: it stops before this
            self.closed = True
            if self.hood is not None:  # this process's relays: nothing more comes to this node
                readers = [*self.reading.values(), *(r for r, _ in self.retired.values()),
                           getattr(self, 'own_reader', None)]
                for reader in readers:
                    if isinstance(reader, LocalReader):
                        reader.destroy()
                if self.bus is not None and self.bus.carries(self.index):
                    for kind in self.hood.topics:
                        self.bus.forget(topics.relay_topic(self.index, kind))
            super().destroy_node()

    def command(self, theta, stamp):
        """This module's law at ``theta`` (n floats, rad; the spatial arm's 2n) for the state at
        ``stamp`` (s), rad/s (0 = hold; the spatial arm's yaw and pitch commands, a list), or
        None without a goal (no answer)."""
        if self.goal is None:
            self.warn_once('goal', 'no goal yet: not answering (the joint stays held)')
            return None
        gain = self.loop.gain(self.config.gain) if self.gate.realtime else self.config.gain
        if self.dof == 2:  # law p (params.spatial_refusals); 0 where the module has no view
            return [gain * error for error in self.view.errors(theta, self.goal)]
        error = self.view.error(theta, self.goal[0], self.goal[1])
        hold = error == 0.0 and self.index in joints_at(self.chain, theta, self.goal)
        if hold:
            x, y = self.goal
            self.warn_once(('on joint', x, y), f'goal ({x:g}, {y:g}) lies on joint_{self.index}: '
                           f'module_{self.index} has no view of it and holds (command 0)')
        extra = boost_term(self.chain, theta, self.goal, self.law, self.index) if (
            self.law.name == 'boost' and not hold) else 0.0
        return self.controller.command(error, stamp, gain, extra, hold)

    def answer(self, theta, stamp):
        command = self.command(theta, stamp_seconds(stamp))
        if command is None:  # no goal yet: answered when it comes (on_goal)
            self.unanswered = (theta, stamp)
            return
        commands = command if self.dof == 2 else (command,)
        if not all(map(math.isfinite, commands)):  # cannot happen with validated inputs
            self.warn_once('nan', f'non-finite command {command} not sent')
            return
        self.command_msg.header.stamp = stamp
        for k, value in enumerate(commands):  # the message is allocated once
            self.command_msg.velocity[k] = value
        self.command_pub.publish(self.command_msg)


def main(args=None):
    run_nodes(lambda: [ModuleNode()], 'events', args, name='module')


if __name__ == '__main__':
    main()
