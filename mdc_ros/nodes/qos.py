"""The interface's QoS profiles (``mdc_ros.interface.qos``) as rclpy ``QoSProfile``s, one per
distinct profile, and the profile a node reads ``/joint_states`` with."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..interface import qos as roles
from ..interface.params import Mode


def profile(role):
    """The rclpy ``QoSProfile`` of ``role`` (an ``interface.qos.Profile``)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=role.depth,
                      reliability=ReliabilityPolicy[role.reliability.name],
                      durability=DurabilityPolicy[role.durability.name])


EVERY_SAMPLE = profile(roles.EVERY_SAMPLE)
NEWEST_ONLY = profile(roles.NEWEST_ONLY)
LATCHED = profile(roles.LATCHED)
TOOLS_DEFAULT = profile(roles.TOOLS_DEFAULT)


def state_reader(mode):
    """The QoS a node reads ``/joint_states`` with: every state in lockstep, the newest in
    realtime (a reader that falls behind skips to it instead of answering a queue)."""
    return EVERY_SAMPLE if mode == Mode.LOCKSTEP else NEWEST_ONLY
