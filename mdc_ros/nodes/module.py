"""Module node ``/mdc/module_<i>``: one process per module, its own view, its own command.

It reads the chain's joint states by name and the goal, computes its own error with the core's
per-module law (``core.scalar_view.ScalarView``, ``core.view.module_error`` in scalar arithmetic)
and publishes ``command = gain * error`` (rad/s) on ``/mdc/module_<i>/command``: a one-joint
sensor_msgs/JointState (``name = [joint_<i>]``, ``velocity = [command]``) whose ``header.stamp``
is the stamp of the joint state it answers. That one message is the answer and its proof: the
physics' lockstep waits for it, and it tells anyone how fresh a module's answer is.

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

import math
import threading
import time
import weakref

from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from ..core import Chain
from ..core.reach import joints_at
from ..core.scalar_view import ScalarView
from ..protocol import StateGate
from . import params, qos
from .common import goal_of, stamp_seconds, theta_by_name
from .executors import ends_quietly_at_shutdown, run_nodes

PHYSICS_CHECK_PERIOD = 0.1
"""s between two checks that joint states still arrive (the physics is alive)."""


class SilenceWatch:
    """One daemon thread per process that runs every live module node's ``check_physics``
    each ``PHYSICS_CHECK_PERIOD`` s.

    Not an executor timer: with rclpy 7.1.6's EventsExecutor, a module's 10 Hz timer was seen
    not to fire for 2-3 s after the physics died (1 run in 8 of the physics-death fault test, 3
    of 4 modules), when no other event reached the executor; the outage was then named 2-3 s
    late instead of after 0.5 s. The check and a node's state callback share the last state's
    arrival time and the "physics lost" flag under the node's ``silence_lock``: without it, a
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
            time.sleep(PHYSICS_CHECK_PERIOD)
            with cls._lock:
                nodes = list(cls._nodes)
            for node in nodes:
                try:
                    node.check_physics()
                except Exception:  # a node being destroyed, or the context going down
                    pass


class ModuleNode(Node):
    """One MDC module (run with ``-r __node:=module_<i> -p index:=<i>``).

    ``node_options`` go to ``rclpy.node.Node`` (the container passes each module its own
    ``cli_args``).
    """

    def __init__(self, **node_options):
        super().__init__('module', **node_options)
        self.config = params.declare(self, params.MODULE)
        self.index = self.config.index
        self.chain = Chain(self.config.lengths)
        self.names = qos.joint_names(self.chain.n)
        if self.get_name() != f'module_{self.index}':
            self.get_logger().warn(
                f'node name {self.get_name()} does not match index {self.index}; '
                f'run with -r __node:=module_{self.index}'
            )
        self.goal = None
        self.view = ScalarView(self.chain, self.index)
        self.layout = None  # the joint names of the last usable state, as sent
        self.order = None  # where joint_1 .. joint_n sit in that layout
        self.command_msg = JointState(header=Header(frame_id=qos.BASE_FRAME),
                                      name=[self.names[self.index - 1]], velocity=[0.0])
        self.warned = set()
        self.gate = StateGate(self.config.command_timeout, self.config.mode == 'realtime')
        self.silence_lock = threading.Lock()  # the gate, against SilenceWatch's thread
        self.command_pub = self.create_publisher(
            JointState, qos.command_topic(self.index), qos.COMMAND
        )
        self.create_subscription(JointState, qos.JOINT_STATES, self.on_state,
                                 qos.state_reader(self.config.mode))
        self.create_subscription(PointStamped, qos.GOAL_TOPIC, self.on_goal, qos.GOAL)
        SilenceWatch.add(self)

    def warn_once(self, key, text):
        if key not in self.warned:
            self.warned.add(key)
            self.get_logger().warn(text)

    def on_goal(self, msg):
        goal, reason = goal_of(msg, self.chain)
        if goal is None:
            kept = 'none' if self.goal is None else f'({self.goal[0]:g}, {self.goal[1]:g})'
            self.get_logger().error(f'goal refused: {reason}; keeping goal {kept}')
            return
        self.goal = (float(goal[0]), float(goal[1]))  # floats: the law runs on plain floats
        self.get_logger().info(f'goal ({goal[0]:g}, {goal[1]:g})')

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
        with self.silence_lock:  # against SilenceWatch's thread (check_physics)
            gate = self.gate.on_state(stamp, time.monotonic(), age)
        if not gate.answer:
            self.warn_once(gate.key, f'joint state skipped: {gate.skipped}')
            return
        if gate.resumed_after is not None:
            self.get_logger().info(f'joint states resume after {gate.resumed_after:.2f} s: '
                                   'commanding again')
        self.answer(theta, msg.header.stamp)

    def check_physics(self):
        # under the lock: a state arriving meanwhile either comes first (no silence) or sees the
        # outage and says the states resume; never both a fresh state and a second "gone"
        with self.silence_lock:
            silence = self.gate.check(time.monotonic())
        if silence is not None:
            self.get_logger().warn(
                f'no joint state for {silence:.2f} s (command_timeout '
                f'{self.config.command_timeout:g} s): physics gone? no commands until it returns'
            )

    def destroy_node(self):
        SilenceWatch.remove(self)
        super().destroy_node()

    def command(self, theta):
        """gain * this module's view error at ``theta`` (n floats, rad), rad/s (0 = hold), or
        None without a goal (no answer)."""
        if self.goal is None:
            self.warn_once('goal', 'no goal yet: not answering (the joint stays held)')
            return None
        error = self.view.error(theta, self.goal[0], self.goal[1])
        if error == 0.0 and self.index in joints_at(self.chain, theta, self.goal):
            x, y = self.goal
            self.warn_once(('on joint', x, y), f'goal ({x:g}, {y:g}) lies on joint_{self.index}: '
                           f'module_{self.index} has no view of it and holds (command 0)')
        return self.config.gain * error

    def answer(self, theta, stamp):
        command = self.command(theta)
        if command is None:
            return
        if not math.isfinite(command):  # cannot happen with validated inputs; never send it
            self.warn_once('nan', f'non-finite command {command} not sent')
            return
        self.command_msg.header.stamp = stamp
        self.command_msg.velocity[0] = command
        self.command_pub.publish(self.command_msg)


def main(args=None):
    run_nodes(lambda: [ModuleNode()], 'events', args, name='module')


if __name__ == '__main__':
    main()
