"""Foxglove bridge ``/mdc/foxglove``: the running arm, live, in Foxglove, without a ROS install.

It reads the runtime's topics and serves them with foxglove-sdk's WebSocket server on
``ws://foxglove_host:foxglove_port`` (``interface.live_view`` has the channels and the
conversions): the arm as a 3D scene and as the URDF with its frames, the joint states, the
effector and the goal, the eigenvalues as plottable series, the monitor's summary and
``/diagnostics`` (docs/ros.md, "A live view in Foxglove").

It only reads: the physics never waits for it (it is not in ``wait_for``), and it reads states
with the newest-only profile. What comes at the state rate (joint states, scene, frames,
effector, eigenvalues, summary) is converted and sent at most ``foxglove_rate`` times a second,
the newest value each time; the rest as it comes. A client that subscribes gets each channel's
newest message at the next send, as a late ROS reader gets a latched topic.

    ros2 run mdc_ros foxglove_node --ros-args -r __ns:=/mdc -p foxglove_port:=8765
"""

import threading
import xml.etree.ElementTree as ET

import foxglove
import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from foxglove.websocket import ServerListener
from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from ..interface import live_view, params, topics
from ..interface.params import ConfigError
from . import qos
from .common import ns_of, theta_by_name
from .executors import run_nodes
from .params import declare

SUMMARY = 'mdc: stability'
"""The monitor's summary status in ``/mdc/stability`` (the others are one per mode)."""


class Subscriptions(ServerListener):
    """The topics clients subscribed to since the last ``take`` (the server calls
    ``on_subscribe`` from its own thread)."""

    def __init__(self):
        self.lock = threading.Lock()
        self.topics = set()

    def on_subscribe(self, client, channel):
        with self.lock:
            self.topics.add(channel.topic)

    def take(self):
        with self.lock:
            taken, self.topics = self.topics, set()
        return taken


def level_of(status):
    """A DiagnosticStatus' level as an int (rclpy gives the ``byte`` field as bytes)."""
    return status.level[0] if isinstance(status.level, bytes) else int(status.level)


def point_of(msg):
    return np.array([msg.point.x, msg.point.y, msg.point.z])


class FoxgloveNode(Node):
    """The live view's bridge (see the module docstring)."""

    def __init__(self):
        super().__init__('foxglove')
        self.config = c = declare(self, params.FOXGLOVE)
        self.chain = params.chain_of(c)
        self.names = topics.joint_names(c.n_modules, c.dof_per_module)
        self.listener = Subscriptions()
        try:
            self.server = foxglove.start_server(name='mdc_ros', host=c.foxglove_host,
                                                port=c.foxglove_port,
                                                server_listener=self.listener)
        except RuntimeError as error:
            raise ConfigError(f'cannot serve on {c.foxglove_host}:{c.foxglove_port} '
                              f'(foxglove_host, foxglove_port): {error}') from None
        self.channels = {spec.topic: live_view.open_channel(spec)
                         for spec in live_view.CHANNELS}
        self.pending = {}  # topic -> makes its next message, at the next send
        self.newest = {}  # topic -> its last message, sent again to a new subscriber
        self.state = None  # the newest /joint_states message
        self.braked = ()  # 0-based modules
        self.goal = None
        self.obstacles = None  # (K, 3), chain unit, once /mdc/obstacles said them
        self.urdf_joints = ()
        self.create_subscription(JointState, topics.JOINT_STATES, self.on_state, qos.NEWEST_ONLY)
        self.create_subscription(JointState, topics.BRAKED_TOPIC, self.on_braked, qos.LATCHED)
        self.create_subscription(PointStamped, topics.CURRENT_GOAL_TOPIC, self.on_goal,
                                 qos.LATCHED)
        self.create_subscription(PointStamped, topics.EFFECTOR_TOPIC, self.on_effector,
                                 qos.NEWEST_ONLY)
        self.create_subscription(Float64MultiArray, topics.EIGS_TOPIC, self.on_eigs,
                                 qos.NEWEST_ONLY)
        self.create_subscription(DiagnosticArray, topics.STABILITY_TOPIC, self.on_stability,
                                 qos.NEWEST_ONLY)
        self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS_TOPIC, self.on_diagnostics,
                                 qos.TOOLS_DEFAULT)
        self.create_subscription(String, topics.DESCRIPTION_TOPIC, self.on_description,
                                 qos.LATCHED)
        self.create_subscription(Float64MultiArray, topics.OBSTACLES_TOPIC, self.on_obstacles,
                                 qos.LATCHED)
        self.create_timer(1.0 / c.foxglove_rate, self.send)
        self.get_logger().info(f'Foxglove WebSocket server on '
                               f'ws://{c.foxglove_host}:{self.server.port}')

    # what came in: kept, converted at the next send ------------------------------------------
    def on_state(self, msg):
        self.state = msg
        self.pending[live_view.JOINTS.topic] = self.joint_states
        self.pending[live_view.SCENE.topic] = self.scene
        if self.urdf_joints:
            self.pending[live_view.TF.topic] = self.frames

    def on_braked(self, msg):
        dof = self.config.dof_per_module
        self.braked = tuple(sorted({self.names.index(name) // dof for name in msg.name
                                    if name in self.names}))
        if self.state is not None:
            self.pending[live_view.SCENE.topic] = self.scene

    def on_goal(self, msg):
        self.goal = point_of(msg)[:self.chain.dim]
        stamp = ns_of(msg.header.stamp)
        self.pending[live_view.GOAL.topic] = lambda: live_view.point_in_frame(self.goal, stamp)
        if self.state is not None:
            self.pending[live_view.SCENE.topic] = self.scene

    def on_obstacles(self, msg):
        self.obstacles = np.reshape(np.asarray(msg.data, dtype=float), (-1, 3))
        if self.state is not None:
            self.pending[live_view.SCENE.topic] = self.scene

    def on_effector(self, msg):
        point, stamp = point_of(msg)[:self.chain.dim], ns_of(msg.header.stamp)
        self.pending[live_view.EFFECTOR.topic] = lambda: live_view.point_in_frame(point, stamp)

    def on_eigs(self, msg):
        rows = np.asarray(msg.data, dtype=float)
        self.pending[live_view.EIGS.topic] = lambda: live_view.eigen_series(rows)

    def on_stability(self, msg):
        summary = next((s for s in msg.status if s.name == SUMMARY), None)
        if summary is None:
            return
        level, text = level_of(summary), summary.message
        values = [(kv.key, kv.value) for kv in summary.values]
        stamp = ns_of(msg.header.stamp)
        self.pending[live_view.STABILITY.topic] = (
            lambda: live_view.stability_summary(level, text, values, stamp))

    def on_diagnostics(self, msg):
        statuses = [(level_of(s), s.name, s.message, s.hardware_id,
                     [(kv.key, kv.value) for kv in s.values]) for s in msg.status]
        self.log(live_view.DIAGNOSTICS.topic,
                 live_view.diagnostic_array(statuses, ns_of(msg.header.stamp)))

    def on_description(self, msg):
        try:
            self.urdf_joints = live_view.urdf_joints(msg.data)
        except (ET.ParseError, AttributeError, ValueError) as error:  # still sent as text
            self.get_logger().warn(f'no frames for the URDF on {topics.DESCRIPTION_TOPIC}: '
                                   f'{error!r}')
            self.urdf_joints = ()
        self.log(live_view.DESCRIPTION.topic, live_view.description(msg.data))
        if self.state is not None and self.urdf_joints:
            self.pending[live_view.TF.topic] = self.frames

    # conversions at the send -----------------------------------------------------------------
    def theta(self):
        theta, _ = theta_by_name(self.state, self.names)
        return theta

    def joint_states(self):
        msg = self.state
        theta = self.theta()
        if theta is None:
            return None
        speed = dict(zip(msg.name, msg.velocity, strict=False))
        velocities = ([speed[name] for name in self.names] if len(msg.velocity) == len(msg.name)
                      else None)
        return live_view.joint_states(self.names, theta, velocities, ns_of(msg.header.stamp))

    def scene(self):
        theta = self.theta()
        if theta is None:
            return None
        return live_view.scene_update(self.chain.points(theta), self.chain.reach,
                                      self.config.length_scale, self.braked, self.goal,
                                      ns_of(self.state.header.stamp), self.obstacles)

    def frames(self):
        theta = self.theta()
        if theta is None:
            return None
        return live_view.frame_transforms(self.urdf_joints, dict(zip(self.names, theta.tolist(),
                                                                     strict=True)),
                                          ns_of(self.state.header.stamp))

    # out --------------------------------------------------------------------------------------
    def log(self, topic, message):
        self.newest[topic] = message
        self.channels[topic].log(message)

    def send(self):
        """Convert and send what is new, and every channel's newest message again to whoever
        subscribed since the last send."""
        again = self.listener.take()
        pending, self.pending = self.pending, {}
        for topic, make in pending.items():
            message = make()
            if message is not None:  # a state we cannot read (its problem is the physics')
                self.newest[topic] = message
                again.add(topic)
        for topic in again & self.newest.keys():
            self.channels[topic].log(self.newest[topic])

    def destroy_node(self):
        self.server.stop()
        super().destroy_node()


def main(args=None):
    run_nodes(lambda: [FoxgloveNode()], 'events', args, name='foxglove')


if __name__ == '__main__':
    main()
