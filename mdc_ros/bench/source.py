"""A bare state source for the baseline: ``/joint_states`` at a fixed rate, or in lockstep.

- realtime: a timer publishes a sensor_msgs/JointState (``joint_1`` .. ``joint_n``, stamped with
  the wall clock) every ``1 / rate`` s, as the physics node does in realtime mode;
- lockstep: it publishes the next state as soon as every module's command has answered the
  current one (the ceiling of the runtime's lockstep).

It also latches a goal on ``/mdc/current_goal`` so that module nodes driven by it compute their
law.
"""

import argparse

from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ..interface import topics
from ..nodes import qos
from ..nodes.executors import EXECUTORS, run_nodes


class StateSource(Node):
    """Joint states of ``n`` joints at ``rate`` Hz (realtime) or step by step (lockstep)."""

    def __init__(self, n, rate, lockstep):
        super().__init__('bench_source', namespace='/mdc')
        self.n = n
        self.state = JointState(name=topics.joint_names(n), position=[0.1] * n)
        self.state_pub = self.create_publisher(JointState, topics.JOINT_STATES, qos.EVERY_SAMPLE)
        goal_pub = self.create_publisher(PointStamped, topics.CURRENT_GOAL_TOPIC, qos.LATCHED)
        goal = PointStamped()
        goal.header.frame_id = topics.BASE_FRAME
        goal.point.x, goal.point.y = 0.0, 100.0
        goal_pub.publish(goal)
        self.answered = set()
        self.steps = 0
        if lockstep:
            for i in range(1, n + 1):
                self.create_subscription(
                    JointState, topics.command_topic(i), self.on_command, qos.EVERY_SAMPLE
                )
            # sends the first state, and resends if a step was lost before everyone listened
            self.checked_steps = -1
            self.create_timer(0.5, self.restart_if_stalled)
        else:
            self.create_timer(1.0 / rate, self.publish)

    def publish(self):
        self.state.header.stamp = self.get_clock().now().to_msg()
        self.answered.clear()
        self.steps += 1
        self.state_pub.publish(self.state)

    def on_command(self, msg):
        if msg.header.stamp != self.state.header.stamp:
            return
        self.answered.add(msg.name[0])
        if len(self.answered) == self.n:
            self.publish()

    def restart_if_stalled(self):
        if self.steps == self.checked_steps:
            self.publish()
        self.checked_steps = self.steps


def main(args=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('n', type=int, help='number of joints')
    parser.add_argument('--rate', type=float, default=100.0, help='realtime rate, Hz')
    parser.add_argument('--lockstep', action='store_true', help='step when all have answered')
    parser.add_argument('--executor', choices=EXECUTORS, default='single')
    options, ros_args = parser.parse_known_args(args)
    run_nodes(
        lambda: [StateSource(options.n, options.rate, options.lockstep)],
        options.executor, ros_args, 'source',
    )


if __name__ == '__main__':
    main()
