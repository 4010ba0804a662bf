"""The chain as RViz markers (``/mdc/markers``): links, joints (red: held), the goal and the
obstacles (grey cylinders)."""

from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker

from .common import point_msg

BLUE = ColorRGBA(r=0.2, g=0.5, b=0.9, a=1.0)
RED = ColorRGBA(r=0.9, g=0.2, b=0.2, a=1.0)
GREEN = ColorRGBA(r=0.1, g=0.8, b=0.2, a=0.8)
GREY = ColorRGBA(r=0.55, g=0.55, b=0.55, a=0.8)
OBSTACLES_NS = 'mdc_obstacles'
"""The obstacles' marker namespace: obstacle j (1-based) is marker id j - 1."""


def chain_markers(header, points, goal, held, scale, reach):
    """The markers of a chain whose joints and tip are at ``points`` (chain unit), its goal
    ``goal`` and its modules ``held`` ((n,) bool; a spatial module's point once), in metres
    (REP 103: ``scale`` m per chain unit), as RViz draws them over the URDF's robot model."""
    points = [point_msg(point, scale) for point in points]
    width = 0.03 * reach * scale
    links = Marker(header=header, ns='mdc', id=0, type=Marker.LINE_STRIP, points=points,
                   color=BLUE)
    links.scale.x = width
    joints = Marker(header=header, ns='mdc', id=1, type=Marker.SPHERE_LIST,
                    points=points[:-1], colors=[RED if b else BLUE for b in held])
    joints.scale.x = joints.scale.y = joints.scale.z = 2.0 * width
    target = Marker(header=header, ns='mdc', id=2, type=Marker.SPHERE, color=GREEN)
    target.pose.position = point_msg(goal, scale)
    target.scale.x = target.scale.y = target.scale.z = 2.0 * width
    for marker in (links, joints, target):
        marker.pose.orientation.w = 1.0
    return [links, joints, target]


def obstacle_markers(header, circles, scale, height, drawn=0):
    """The obstacles ``circles`` ((K, 3): x, y, r, chain unit) as RViz CYLINDER markers along
    z, ``height`` m tall, in metres (``scale`` m per chain unit), and a DELETE for each of the
    ``drawn`` markers shown before that this set no longer has."""
    markers = []
    for k, (x, y, r) in enumerate(circles):
        cylinder = Marker(header=header, ns=OBSTACLES_NS, id=k, type=Marker.CYLINDER,
                          color=GREY)
        cylinder.pose.position = point_msg((x, y), scale)
        cylinder.pose.orientation.w = 1.0
        cylinder.scale.x = cylinder.scale.y = 2.0 * float(r) * scale
        cylinder.scale.z = float(height)
        markers.append(cylinder)
    markers += [Marker(header=header, ns=OBSTACLES_NS, id=k, action=Marker.DELETE)
                for k in range(len(circles), drawn)]
    return markers
