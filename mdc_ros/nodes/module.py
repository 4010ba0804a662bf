"""Module node ``/mdc/module_<i>``: one process per module, its own view, its own command.

It reads the chain's joint states by name and the goal, computes its own error with the core's
per-module law (``core.view.module_error``) and publishes ``command = gain * error`` (rad/s) on
``/mdc/module_<i>/command``. After every command it publishes a heartbeat on
``/mdc/module_<i>/heartbeat`` (std_msgs/Header: stamp = the stamp of the JointState it answered,
frame_id = its node name): the physics node's lockstep waits for it, and it tells anyone how
fresh a module's answer is.

- lockstep: answers every joint state as it arrives;
- realtime: a timer at 1/dt answers the latest joint state.

Nothing it does not trust reaches a command: malformed joint states and non-finite goals are
skipped with a log line; without a goal the module commands 0 (hold).
"""

import numpy as np
from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Header

from ..core import Chain
from ..core.view import module_error
from . import params, qos
from .common import goal_of, theta_by_name


class ModuleNode(Node):
    """One MDC module (run with ``-r __node:=module_<i> -p index:=<i>``)."""

    def __init__(self):
        super().__init__('module')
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
        self.theta = None
        self.stamp = None
        self.warned = set()
        self.command_pub = self.create_publisher(
            Float64, qos.command_topic(self.index), qos.COMMAND
        )
        self.heartbeat_pub = self.create_publisher(
            Header, qos.heartbeat_topic(self.index), qos.HEARTBEAT
        )
        self.create_subscription(JointState, qos.JOINT_STATES, self.on_state, qos.STATE)
        self.create_subscription(PointStamped, qos.GOAL_TOPIC, self.on_goal, qos.GOAL)
        if self.config.mode == 'realtime':
            self.create_timer(self.config.dt, self.answer)

    def warn_once(self, key, text):
        if key not in self.warned:
            self.warned.add(key)
            self.get_logger().warn(text)

    def on_goal(self, msg):
        goal, reason = goal_of(msg)
        if goal is None:
            self.get_logger().error(f'goal refused: {reason}')
            return
        self.goal = goal
        self.get_logger().info(f'goal ({goal[0]:g}, {goal[1]:g})')

    def on_state(self, msg):
        theta, reason = theta_by_name(msg, self.names)
        if theta is None:
            self.warn_once(('state', reason), f'joint state skipped: {reason}')
            return
        self.theta, self.stamp = theta, msg.header.stamp
        if self.config.mode == 'lockstep':
            self.answer()

    def command(self):
        """gain * this module's view error, rad/s (0 = hold without a goal)."""
        if self.goal is None:
            self.warn_once('goal', 'no goal yet: holding (command 0)')
            return 0.0
        return self.config.gain * module_error(self.chain, self.theta, self.goal, self.index)

    def answer(self):
        if self.theta is None:
            return
        command = self.command()
        if not np.isfinite(command):  # cannot happen with validated inputs; never send it
            self.warn_once('nan', f'non-finite command {command} not sent')
            return
        self.command_pub.publish(Float64(data=float(command)))
        self.heartbeat_pub.publish(Header(stamp=self.stamp, frame_id=self.get_name()))


def main(args=None):
    params.run(ModuleNode, args)


if __name__ == '__main__':
    main()
