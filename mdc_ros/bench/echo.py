"""The baseline: bare rclpy echo nodes, no MDC maths, the ceiling of this machine.

Echo node ``i`` does what a module does on the wire and nothing else: on every
``/joint_states`` it publishes position ``i`` as a std_msgs/Float64 on ``/mdc/module_<i>/command``
and a heartbeat (std_msgs/Header, stamp = the joint state's stamp) on
``/mdc/module_<i>/heartbeat``, with the runtime's topics and QoS. One process hosts one or more
echo nodes on one executor, so the same program is the baseline of both isolation modes::

    python -m mdc_ros.bench.echo 1            # one process per module (process mode)
    python -m mdc_ros.bench.echo 1 2 3 4      # all in one process (threads mode)
"""

import argparse

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Header

from ..nodes import qos
from ..nodes.executors import EXECUTORS, run_nodes


class EchoNode(Node):
    """Echo joint ``index`` (1-based) of every joint state into a command and a heartbeat."""

    def __init__(self, index):
        super().__init__(f'echo_{index}', namespace='/mdc')
        self.position = index - 1
        self.command = Float64()
        self.heartbeat = Header(frame_id=self.get_name())
        self.command_pub = self.create_publisher(Float64, qos.command_topic(index), qos.COMMAND)
        self.heartbeat_pub = self.create_publisher(
            Header, qos.heartbeat_topic(index), qos.HEARTBEAT
        )
        # the realtime modules' reader (keep last 1); in lockstep only one state is ever pending
        self.create_subscription(JointState, qos.JOINT_STATES, self.on_state,
                                 qos.state_reader('realtime'))

    def on_state(self, msg):
        self.command.data = msg.position[self.position]
        self.command_pub.publish(self.command)
        self.heartbeat.stamp = msg.header.stamp
        self.heartbeat_pub.publish(self.heartbeat)


def main(args=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('indices', type=int, nargs='+', help='echo these joints, 1-based')
    parser.add_argument('--executor', choices=EXECUTORS, default='single')
    options, ros_args = parser.parse_known_args(args)
    run_nodes(lambda: [EchoNode(i) for i in options.indices], options.executor, ros_args, 'echo')


if __name__ == '__main__':
    main()
