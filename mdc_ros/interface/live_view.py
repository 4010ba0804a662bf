"""What the Foxglove bridge (``nodes.foxglove``) serves: its channels, and the runtime's values
as Foxglove messages and JSON, without ROS.

Every function takes plain values (numpy arrays, tuples, dicts, integer ns stamps), as the node
reads them out of its messages, and returns what a channel logs: a ``foxglove.messages`` object
(protobuf on the wire) or a JSON-ready dict. The scene and the frames are in metres (the chain
unit times ``length_scale``, as ``/mdc/markers`` and the URDF); the effector and the goal in the
chain unit, as on their ROS topics. docs/ros.md ("A live view in Foxglove") lists the channels.
"""

import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import foxglove
import numpy as np
from foxglove import channels
from foxglove import messages as fm
from scipy.spatial.transform import Rotation

from .topics import (
    BASE_FRAME,
    CURRENT_GOAL_TOPIC,
    DESCRIPTION_TOPIC,
    DIAGNOSTICS_TOPIC,
    EFFECTOR_TOPIC,
    EIGS_TOPIC,
    JOINT_STATES,
    NAMESPACE,
    OBSTACLE_HEIGHT_SHARE,
    STABILITY_TOPIC,
)

SUBPROTOCOL = 'foxglove.sdk.v1'
"""The WebSocket subprotocol foxglove-sdk 0.30's server answers (a client that offers only the
older ``foxglove.websocket.v1`` gets HTTP 400)."""
JSON_SCHEMA = 'jsonschema'


@dataclass(frozen=True)
class ChannelSpec:
    """One channel of the bridge: a Foxglove topic, its schema's name and how it is encoded."""

    topic: str
    schema_name: str
    encoding: str
    json_schema: dict | None = None  # the JSON channels' schema (protobuf ones carry their own)


_NUMBER = {'type': ['number', 'null']}  # null: a value that is not finite (JSON has no NaN)
_STAMPED = {'t': {**_NUMBER, 'description': 'stamp of the analysed state, s'}}
SCENE = ChannelSpec(f'{NAMESPACE}/scene', 'foxglove.SceneUpdate', 'protobuf')
TF = ChannelSpec('/tf', 'foxglove.FrameTransforms', 'protobuf')
JOINTS = ChannelSpec(JOINT_STATES, 'foxglove.JointStates', 'protobuf')
EFFECTOR = ChannelSpec(f'{NAMESPACE}/{EFFECTOR_TOPIC}', 'foxglove.Point3InFrame', 'protobuf')
GOAL = ChannelSpec(f'{NAMESPACE}/{CURRENT_GOAL_TOPIC}', 'foxglove.Point3InFrame', 'protobuf')
DESCRIPTION = ChannelSpec(DESCRIPTION_TOPIC, 'std_msgs/msg/String', 'json', {
    'type': 'object', 'properties': {'data': {'type': 'string', 'description': 'the URDF'}},
})
EIGS = ChannelSpec(f'{NAMESPACE}/{EIGS_TOPIC}', 'mdc.Eigenvalues', 'json', {
    'type': 'object',
    'description': "re_k, im_k: the k-th mode in the monitor's order (real part descending), "
                   '1/s',
    'properties': {'modes': {'type': 'integer'}},
    'patternProperties': {'^(re|im)_[0-9]+$': _NUMBER},
})
STABILITY = ChannelSpec(f'{NAMESPACE}/{STABILITY_TOPIC}', 'mdc.Stability', 'json', {
    'type': 'object',
    'description': "the monitor's summary 'mdc: stability', values as numbers where they are",
    'properties': {**_STAMPED, 'level': {'type': 'integer'}, 'message': {'type': 'string'},
                   'values': {'type': 'object'}},
})
_KEY_VALUE = {'type': 'object',
              'properties': {'key': {'type': 'string'}, 'value': {'type': 'string'}}}
_STATUS = {'type': 'object', 'properties': {
    'level': {'type': 'integer'}, 'name': {'type': 'string'}, 'message': {'type': 'string'},
    'hardware_id': {'type': 'string'}, 'values': {'type': 'array', 'items': _KEY_VALUE},
}}
DIAGNOSTICS = ChannelSpec(DIAGNOSTICS_TOPIC, 'diagnostic_msgs/msg/DiagnosticArray', 'json', {
    'type': 'object', 'properties': {
        'header': {'type': 'object', 'properties': {
            'stamp': {'type': 'object', 'properties': {'sec': {'type': 'integer'},
                                                       'nsec': {'type': 'integer'}}},
            'frame_id': {'type': 'string'}}},
        'status': {'type': 'array', 'items': _STATUS},
    },
})
CHANNELS = (SCENE, TF, DESCRIPTION, JOINTS, EFFECTOR, GOAL, EIGS, STABILITY, DIAGNOSTICS)

LINK_COLOUR = (0.2, 0.5, 0.9, 1.0)
BRAKED_COLOUR = (0.9, 0.2, 0.2, 1.0)
GOAL_COLOUR = (0.1, 0.8, 0.2, 0.8)
EFFECTOR_COLOUR = (1.0, 0.6, 0.1, 1.0)
OBSTACLE_COLOUR = (0.55, 0.55, 0.55, 0.8)
WIDTH_SHARE = 0.03
"""The links' line width, as a share of the reach (joints and goal: twice it), as the markers."""


def timestamp(stamp_ns):
    """Integer ns as a ``foxglove.messages.Timestamp``."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return fm.Timestamp(sec, nsec)


def _colour(rgba):
    r, g, b, a = rgba
    return fm.Color(r=r, g=g, b=b, a=a)


def _point3(values):
    x, y, *z = (float(v) for v in values)
    return fm.Point3(x=x, y=y, z=z[0] if z else 0.0)


def _sphere(centre, diameter, rgba):
    x, y, z = (float(v) for v in centre)
    return fm.SpherePrimitive(
        pose=fm.Pose(position=fm.Vector3(x=x, y=y, z=z),
                     orientation=fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
        size=fm.Vector3(x=diameter, y=diameter, z=diameter), color=_colour(rgba))


def arm_points(points, length_scale):
    """The chain's ``points`` (base, joints, effector: (n+1, 2) planar or (n+1, 3) spatial, in the
    chain unit, ``core.Chain.points``) as (n+1, 3) metres."""
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] not in (2, 3):
        raise ValueError(f'points must be (n+1, 2) or (n+1, 3), got shape {points.shape}')
    flat = np.zeros((points.shape[0], 3))
    flat[:, :points.shape[1]] = points
    return flat * length_scale


def scene_update(points, reach, length_scale, braked=(), goal=None, stamp_ns=0,
                 obstacles=None):
    """The arm as a ``foxglove.messages.SceneUpdate`` in ``base_link``, metres.

    Parameters
    ----------
    points : (n+1, 2) or (n+1, 3) array
        Base, joints and effector in the chain unit (``core.Chain.points``).
    reach : float
        The chain's reach, chain unit: it sizes the lines and spheres.
    length_scale : float
        Metres per chain unit.
    braked : collection of int
        0-based modules whose joint sphere is drawn red.
    goal : (2,) or (3,) array or None
        The current goal, chain unit.
    obstacles : (K, 3) array or None
        The obstacles (x, y, r), chain unit (``/mdc/obstacles``); None: not known.

    Returns
    -------
    SceneUpdate
        Entity ``arm``: the links as one line strip and a sphere per joint; entity ``goal``
        (when there is one): a green sphere; entity ``obstacles`` (when they are known, empty
        for none): a grey cylinder along z per obstacle. Each replaces the entity of the same
        id.
    """
    metres = arm_points(points, length_scale)
    width = WIDTH_SHARE * reach * length_scale
    stamp = timestamp(stamp_ns)
    held = set(braked)
    joints = [_sphere(p, 2.0 * width, BRAKED_COLOUR if i in held else LINK_COLOUR)
              for i, p in enumerate(metres[:-1])]
    joints.append(_sphere(metres[-1], 1.5 * width, EFFECTOR_COLOUR))
    links = fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, thickness=width,
                             points=[_point3(p) for p in metres], color=_colour(LINK_COLOUR))
    entities = [fm.SceneEntity(timestamp=stamp, frame_id=BASE_FRAME, id='arm', lines=[links],
                               spheres=joints)]
    if goal is not None:
        entities.append(fm.SceneEntity(
            timestamp=stamp, frame_id=BASE_FRAME, id='goal',
            spheres=[_sphere(arm_points([goal], length_scale)[0], 2.0 * width, GOAL_COLOUR)]))
    if obstacles is not None:
        entities.append(fm.SceneEntity(
            timestamp=stamp, frame_id=BASE_FRAME, id='obstacles',
            cylinders=[_cylinder(arm_points([circle[:2]], length_scale)[0],
                                 2.0 * float(circle[2]) * length_scale,
                                 OBSTACLE_HEIGHT_SHARE * reach * length_scale)
                       for circle in np.reshape(obstacles, (-1, 3))]))
    return fm.SceneUpdate(entities=entities)


def _cylinder(centre, diameter, height):
    x, y, z = (float(v) for v in centre)
    return fm.CylinderPrimitive(
        pose=fm.Pose(position=fm.Vector3(x=x, y=y, z=z),
                     orientation=fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
        size=fm.Vector3(x=diameter, y=diameter, z=height), bottom_scale=1.0, top_scale=1.0,
        color=_colour(OBSTACLE_COLOUR))


def joint_states(names, positions, velocities=None, stamp_ns=0):
    """Joint angles (rad) and speeds (rad/s; None: not given) as ``foxglove.messages.JointStates``,
    by name, in the order given."""
    speeds = [None] * len(names) if velocities is None or not len(velocities) else velocities
    return fm.JointStates(timestamp=timestamp(stamp_ns), joints=[
        fm.JointState(name=name, position=float(position),
                      velocity=None if speed is None else float(speed))
        for name, position, speed in zip(names, positions, speeds, strict=True)
    ])


def point_in_frame(point, stamp_ns=0):
    """A point (x, y) or (x, y, z) in ``base_link`` as ``foxglove.messages.Point3InFrame``."""
    return fm.Point3InFrame(timestamp=timestamp(stamp_ns), frame_id=BASE_FRAME,
                            point=_point3(point))


def _finite_or_none(value):
    value = float(value)
    return value if math.isfinite(value) else None


def eigen_series(rows):
    """The monitor's ``/mdc/eigs`` rows ((m, 2): re, im, 1/s) as one plottable dict:
    ``{'modes': m, 're_1': .., 'im_1': .., .., 're_m': .., 'im_m': ..}`` (a value that is not
    finite is None, JSON's null).

    >>> eigen_series([[-1.0, 0.5], [-2.0, -0.5]])
    {'modes': 2, 're_1': -1.0, 'im_1': 0.5, 're_2': -2.0, 'im_2': -0.5}
    """
    rows = np.asarray(rows, dtype=float).reshape(-1, 2)
    series = {'modes': len(rows)}
    for k, (re, im) in enumerate(rows, start=1):
        series[f're_{k}'] = _finite_or_none(re)
        series[f'im_{k}'] = _finite_or_none(im)
    return series


def parsed_value(text):
    """A diagnostic value's text as a bool, an int, a float (None when not finite) or the text.

    >>> [parsed_value(v) for v in ('True', '3', '0.25', 'nan', 'p')]
    [True, 3, 0.25, None, 'p']
    """
    if text in ('True', 'False'):
        return text == 'True'
    for kind in (int, float):
        try:
            value = kind(text)
        except ValueError:
            continue
        return value if kind is int else _finite_or_none(value)
    return text


def stability_summary(level, message, values, stamp_ns):
    """The monitor's ``mdc: stability`` status (its level byte as an int, its message, its
    key/value pairs as text) as a dict whose values Foxglove's Plot panel can address:
    ``{'t': s, 'level': .., 'message': .., 'values': {'distance': 12.5, ..}}``."""
    return {'t': stamp_ns / 1e9, 'level': int(level), 'message': message,
            'values': {key: parsed_value(value) for key, value in values}}


def diagnostic_array(statuses, stamp_ns):
    """A diagnostic_msgs/DiagnosticArray as JSON in the message's own layout: ``statuses`` are
    ``(level, name, message, hardware_id, [(key, value), ..])``."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return {'header': {'stamp': {'sec': sec, 'nsec': nsec}, 'frame_id': ''},
            'status': [{'level': int(level), 'name': name, 'message': message,
                        'hardware_id': hardware_id,
                        'values': [{'key': k, 'value': v} for k, v in values]}
                       for level, name, message, hardware_id, values in statuses]}


def description(urdf):
    """The URDF as std_msgs/String's JSON: ``{'data': urdf}``."""
    return {'data': urdf}


@dataclass(frozen=True)
class UrdfJoint:
    """A URDF joint as the frame tree needs it: parent and child link, the origin (metres, and a
    rotation), and the axis (None: fixed)."""

    name: str
    parent: str
    child: str
    xyz: tuple
    origin: Rotation
    axis: tuple | None


def _vector(element, attribute, default='0 0 0'):
    text = default if element is None else element.get(attribute, default)
    return tuple(float(v) for v in text.split())


def urdf_joints(urdf):
    """The joints of a URDF text, in document order (revolute and continuous ones turn about
    their axis; any other kind is fixed here)."""
    joints = []
    for joint in ET.fromstring(urdf).iter('joint'):
        origin = joint.find('origin')
        turns = joint.get('type') in ('revolute', 'continuous')
        joints.append(UrdfJoint(
            joint.get('name'), joint.find('parent').get('link'), joint.find('child').get('link'),
            _vector(origin, 'xyz'), Rotation.from_euler('xyz', _vector(origin, 'rpy')),
            _vector(joint.find('axis'), 'xyz', '1 0 0') if turns else None))
    return joints


def frame_transforms(joints, positions, stamp_ns=0):
    """Every URDF joint's transform, parent to child, at the joint ``positions`` (``{name:
    rad}``; a joint not in it stands at 0), as ``foxglove.messages.FrameTransforms``: the frame
    tree the 3D panel places the URDF's links with (what robot_state_publisher sends on /tf)."""
    stamp = timestamp(stamp_ns)
    transforms = []
    for joint in joints:
        rotation = joint.origin
        if joint.axis is not None:
            rotation = rotation * Rotation.from_rotvec(
                np.asarray(joint.axis) * positions.get(joint.name, 0.0))
        x, y, z, w = rotation.as_quat()
        tx, ty, tz = joint.xyz
        transforms.append(fm.FrameTransform(
            timestamp=stamp, parent_frame_id=joint.parent, child_frame_id=joint.child,
            translation=fm.Vector3(x=tx, y=ty, z=tz),
            rotation=fm.Quaternion(x=float(x), y=float(y), z=float(z), w=float(w))))
    return fm.FrameTransforms(transforms=transforms)


def json_schema_bytes(spec):
    """A JSON channel's schema as the bytes a ``foxglove.Schema`` carries."""
    return json.dumps({'title': spec.schema_name, **spec.json_schema}).encode()


def open_channel(spec, context=None):
    """The foxglove-sdk channel of ``spec``: the SDK's typed channel for a ``foxglove.*`` schema,
    a JSON channel with its JSON schema otherwise. Either logs with ``.log(message)``."""
    if spec.encoding == 'protobuf':
        typed = getattr(channels, spec.schema_name.removeprefix('foxglove.') + 'Channel')
        return typed(spec.topic, context=context)
    schema = foxglove.Schema(name=spec.schema_name, encoding=JSON_SCHEMA,
                             data=json_schema_bytes(spec))
    return foxglove.Channel(spec.topic, schema=schema, message_encoding='json', context=context)
