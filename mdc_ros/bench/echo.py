"""The baseline: bare rclpy echo nodes, no MDC maths, the ceiling of this machine.

Echo node ``i`` does what a module does on the wire and nothing else: on every
``/joint_states`` it publishes position ``i`` as the command of ``/mdc/module_<i>/command`` (a
one-joint sensor_msgs/JointState stamped with the joint state's stamp), with the runtime's
topics and QoS. One process hosts one or more
echo nodes on one executor, so the same program is the baseline of both isolation modes::

    python -m mdc_ros.bench.echo 1            # one process per module (process mode)
    python -m mdc_ros.bench.echo 1 2 3 4      # all in one process (threads mode)

With ``--relay N`` (an N-module chain) the echo nodes do what a neighbour-topology module does
on the wire (``RelayEchoNode``): the same messages, topics, QoS and stamp rule, and no maths.
It is the ceiling of the neighbour topology: what bare rclpy does with that many messages.
"""

import argparse

from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from ..interface import topics
from ..interface.params import Mode
from ..nodes import qos
from ..nodes.common import ns_of, time_of
from ..nodes.executors import EXECUTORS, run_nodes
from ..protocol.neighbour import EFFECTOR, GOAL, relay_frame


class EchoNode(Node):
    """Echo joint ``index`` (1-based) of every joint state into a stamped command."""

    def __init__(self, index):
        super().__init__(f'echo_{index}', namespace='/mdc')
        self.position = index - 1
        self.command = JointState(name=[f'joint_{index}'], velocity=[0.0])
        self.command_pub = self.create_publisher(JointState, topics.command_topic(index),
                                                 qos.EVERY_SAMPLE)
        # the realtime modules' reader (keep last 1); in lockstep only one state is ever pending
        self.create_subscription(JointState, topics.JOINT_STATES, self.on_state,
                                 qos.state_reader(Mode.REALTIME))

    def on_state(self, msg):
        self.command.header.stamp = msg.header.stamp
        self.command.velocity[0] = msg.position[self.position]
        self.command_pub.publish(self.command)


class RelayEchoNode(Node):
    """Module ``index`` of an ``n``-module chain on the wire of the neighbour topology, without
    its maths: it reads its joint out of ``/joint_states`` and its neighbours' relays
    (``module_<i-1>/relay/goal``, ``module_<i+1>/relay/effector``, PointStamped, LATCHED), and
    sends its own relays and its command when their stamps advance, by the runtime's rule: a
    relay is stamped with the older of its own state and the relay it extends, the command with
    the oldest of the three (``protocol.neighbour``). The values are its joint's position."""

    def __init__(self, index, n):
        super().__init__(f'echo_{index}', namespace='/mdc')
        self.index, self.n = index, n
        self.position = 0.0
        self.own = self.goal = self.effector = -1  # the stamps heard, ns
        self.sent = {GOAL: -1, EFFECTOR: -1}
        self.commanded = -1
        self.command = JointState(name=[f'joint_{index}'], velocity=[0.0])
        self.command_pub = self.create_publisher(JointState, topics.command_topic(index),
                                                 qos.EVERY_SAMPLE)
        self.relays = {}  # topic -> (publisher, message)
        for topic, there in ((GOAL, index < n), (EFFECTOR, index > 1)):
            if there:
                self.relays[topic] = (
                    self.create_publisher(PointStamped, topics.relay_topic(index, topic),
                                          qos.LATCHED),
                    PointStamped(header=Header(frame_id=relay_frame(topic, index))))
        self.create_subscription(JointState, topics.JOINT_STATES, self.on_state,
                                 qos.state_reader(Mode.REALTIME))
        if index > 1:
            self.create_subscription(PointStamped, topics.relay_topic(index - 1, GOAL),
                                     lambda m: self.on_relay(GOAL, m), qos.LATCHED)
        if index < n:
            self.create_subscription(PointStamped, topics.relay_topic(index + 1, EFFECTOR),
                                     lambda m: self.on_relay(EFFECTOR, m), qos.LATCHED)

    def on_state(self, msg):
        self.position = msg.position[self.index - 1]
        self.own = ns_of(msg.header.stamp)
        self.update()

    def on_relay(self, topic, msg):
        stamp = ns_of(msg.header.stamp)
        if topic == GOAL:
            self.goal = max(self.goal, stamp)
        else:
            self.effector = max(self.effector, stamp)
        self.update()

    def update(self):
        goal = self.own if self.index == 1 else min(self.own, self.goal)  # G_{i+1}'s stamp
        effector = self.own if self.index == self.n else min(self.own, self.effector)  # E_i's
        for topic, stamp in ((GOAL, goal), (EFFECTOR, effector)):
            if topic in self.relays and stamp > self.sent[topic]:
                self.sent[topic] = stamp
                publisher, msg = self.relays[topic]
                msg.header.stamp = time_of(stamp)
                msg.point.x = self.position
                publisher.publish(msg)
        stamp = min(goal, effector)
        if stamp > self.commanded:
            self.commanded = stamp
            self.command.header.stamp = time_of(stamp)
            self.command.velocity[0] = self.position
            self.command_pub.publish(self.command)


def main(args=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('indices', type=int, nargs='+', help='echo these joints, 1-based')
    parser.add_argument('--executor', choices=EXECUTORS, default='single')
    parser.add_argument('--relay', type=int, metavar='N',
                        help="relay like module <i> of an N-module chain's neighbour topology")
    options, ros_args = parser.parse_known_args(args)
    if options.relay is None:
        nodes = lambda: [EchoNode(i) for i in options.indices]  # noqa: E731
    else:
        nodes = lambda: [RelayEchoNode(i, options.relay) for i in options.indices]  # noqa: E731
    run_nodes(nodes, options.executor, ros_args, 'echo')


if __name__ == '__main__':
    main()
