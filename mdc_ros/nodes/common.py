"""Small helpers the nodes share: reading joint states by name, stamps, goal messages."""

import math
import re

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Point
from rclpy.event_handler import PublisherEventCallbacks

from ..core.reach import point_text, view_refusal
from ..protocol.clock import SECOND
from ..protocol.report import Health

DIAGNOSTIC_LEVELS = {Health.OK: DiagnosticStatus.OK, Health.WARN: DiagnosticStatus.WARN,
                     Health.ERROR: DiagnosticStatus.ERROR}
"""A protocol report's level as diagnostic_msgs' level byte."""
LIFECYCLE_KEY = 'lifecycle'
"""The key of a module's ``/diagnostics`` status (``mdc/module_<i>``) that names the lifecycle
state it entered: ``active`` or ``inactive``."""
MODULE_STATUS = re.compile(r'mdc/module_(\d+)')
WATCHED = 4
"""How many modules an observer (the launcher, the bench) watches the commands of."""


def latched_publisher(node, msg_type, topic, profile, last):
    """A publisher of ``node`` for a latched value that publishes ``last()`` again (unless it
    is None) whenever a new reader matches it. Its ``readers`` attribute is the number of
    readers matched, as the last matched event said (``get_subscription_count()`` asks the
    middleware each time: 3 % of a 48-module container's time, asked once per relay).

    Fast DDS 2.14 does not always hand a late-joining reader the transient-local sample it holds
    (eProsima/Fast-DDS#3822: 5-10 % of late joiners in its reproducer). A restarted module that
    missed its joint's state or a neighbour's relay would wait, in lockstep, until the physics
    brakes it: nothing else publishes that value again. A reader may get the value twice; a
    second copy of a stamp already heard changes nothing (a module answers each stamp once).
    """
    made = []

    def matched(info):
        if not made:
            return
        made[0].readers = info.current_count
        message = last() if info.current_count_change > 0 else None
        if message is not None:
            made[0].publish(message)

    made.append(node.create_publisher(msg_type, topic, profile,
                                      event_callbacks=PublisherEventCallbacks(matched=matched)))
    made[0].readers = made[0].get_subscription_count()
    return made[0]


def watched_modules(n, limit=WATCHED):
    """Up to ``limit`` module indices of 1..n, evenly spread, first and last included.

    Watching every module's commands costs an observer n subscriptions and 100 n messages/s in
    realtime (35-50 % of a core at n = 24 here); a few spread over the chain tell the rates.
    """
    if n <= limit:
        return list(range(1, n + 1))
    return sorted({int(round(k)) for k in np.linspace(1, n, limit)})


def theta_by_name(msg, names):
    """Angles of ``names`` from a sensor_msgs/JointState, (n,) rad, or a reason it is unusable."""
    if len(msg.position) != len(msg.name):
        return None, f'{len(msg.name)} names but {len(msg.position)} positions'
    index = {name: k for k, name in enumerate(msg.name)}
    missing = [name for name in names if name not in index]
    if missing:
        return None, f'no position for {missing}'
    theta = np.array([msg.position[index[name]] for name in names], dtype=float)
    if not np.all(np.isfinite(theta)):
        return None, f'non-finite positions {theta.tolist()}'
    return theta, None


def command_of(msg, joints):
    """The commands (rad/s) of a module's sensor_msgs/JointState for its ``joints`` (a list of
    names, in order: one joint, or the spatial arm's yaw and pitch), or a reason they are
    unusable: ``(values, None)`` or ``(None, reason)``."""
    if list(msg.name) != list(joints) or len(msg.velocity) != len(joints):
        what = f'one joint {joints[0]!r} with one velocity' if len(joints) == 1 else (
            f'the joints {list(joints)} with {len(joints)} velocities')
        return None, (f'expected {what}, got names {list(msg.name)} and {len(msg.velocity)} '
                      'velocities')
    values = [float(v) for v in msg.velocity]
    if not all(map(math.isfinite, values)):
        return None, f'non-finite command {values[0] if len(values) == 1 else values}'
    return values, None


def goal_point(msg, chain=None, scale=1.0):
    """(x, y) of a geometry_msgs/PointStamped or PoseStamped goal, times ``scale`` (chain units
    per unit of the message: 1000 for a pose in metres and a chain in mm), as floats that may
    not be finite. A pose's z and orientation are not used: the chain is planar and the law
    places the effector, not its heading. With a spatial ``chain`` (``chain.dim`` 3) the goal is
    (x, y, z)."""
    point = msg.pose.position if hasattr(msg, 'pose') else msg.point
    goal = (point.x * scale, point.y * scale)
    if chain is not None and chain.dim == 3:  # the spatial arm places the effector in 3-D
        goal += (point.z * scale,)
    return goal


def frame_refusal(msg):
    """Why a goal message's frame cannot be used, or None (base_link, or no frame)."""
    if msg.header.frame_id not in ('', 'base_link'):
        return f"goal in frame '{msg.header.frame_id}', expected 'base_link'"
    return None


def goal_of(msg, chain=None, scale=1.0):
    """``(goal, None)`` of a goal message (``goal_point``) as an array, or ``(None, reason)``
    when unusable: not finite, in another frame, or, with ``chain``, at the base
    (``core.reach.view_refusal``: what a module can tell on its own; the physics, the goal
    keeper, applies the whole ``goal_refusal`` with the angles and the braked joints)."""
    goal = goal_point(msg, chain, scale)
    if not all(math.isfinite(v) for v in goal):
        return None, f'non-finite goal {point_text(goal)}'
    reason = frame_refusal(msg) or (None if chain is None else view_refusal(chain, goal))
    if reason is not None:
        return None, reason
    return np.array(goal, dtype=float), None


def point_msg(values, scale=1.0):
    """A geometry_msgs/Point of (x, y) or (x, y, z) times ``scale`` (z = 0 for a planar one)."""
    x, y, *z = (float(v) * scale for v in values)
    return Point(x=x, y=y, z=z[0] if z else 0.0)


def ns_of(stamp):
    """builtin_interfaces/Time to integer ns (exact)."""
    return stamp.sec * SECOND + stamp.nanosec


def time_of(stamp_ns):
    """Integer ns to builtin_interfaces/Time."""
    return Time(sec=int(stamp_ns // SECOND), nanosec=int(stamp_ns % SECOND))


def stamp_key(stamp):
    """An exact, hashable key for a stamp."""
    return (stamp.sec, stamp.nanosec)


def module_lifecycle(status):
    """``(module, state)`` a module's DiagnosticStatus tells of its lifecycle, else None."""
    match = MODULE_STATUS.fullmatch(status.name)
    if match is None:
        return None
    state = next((kv.value for kv in status.values if kv.key == LIFECYCLE_KEY), None)
    return None if state is None else (int(match[1]), state)
