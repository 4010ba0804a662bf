"""The baseline: bare rclpy echo nodes, no MDC maths, the ceiling of this machine.

Echo node ``i`` does what a module does on the wire and nothing else: on every
``/joint_states`` it publishes position ``i`` as the command of ``/mdc/module_<i>/command`` (a
one-joint sensor_msgs/JointState stamped with the joint state's stamp), with the runtime's
topics and QoS. One process hosts one or more
echo nodes on one executor, so the same program is the baseline of both isolation modes::

    python -m mdc_ros.bench.echo 1            # one process per module (process mode)
    python -m mdc_ros.bench.echo 1 2 3 4      # all in one process (threads mode)
"""

import argparse

from rclpy.node import Node
from sensor_msgs.msg import JointState

from ..interface import topics
from ..interface.params import Mode
from ..nodes import qos
from ..nodes.executors import EXECUTORS, run_nodes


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


def main(args=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('indices', type=int, nargs='+', help='echo these joints, 1-based')
    parser.add_argument('--executor', choices=EXECUTORS, default='single')
    options, ros_args = parser.parse_known_args(args)
    run_nodes(lambda: [EchoNode(i) for i in options.indices], options.executor, ros_args, 'echo')


if __name__ == '__main__':
    main()
