"""Decoding what the Foxglove bridge sends: protobuf messages with the schema a channel carries
(a FileDescriptorSet), and the WebSocket protocol's binary message frames."""

import base64
import struct

import numpy as np
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from scipy.spatial.transform import Rotation

MESSAGE_DATA = 0x01
"""The opcode of a server's binary message frame: opcode, subscription id (uint32), log time
(uint64), payload; little endian."""


def message_class(schema_name, file_descriptor_set):
    """The protobuf class of ``schema_name`` (``foxglove.SceneUpdate``) from its schema's bytes."""
    files = descriptor_pb2.FileDescriptorSet.FromString(file_descriptor_set)
    pool = descriptor_pool.DescriptorPool()
    for file in files.file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))


def decoded(message):
    """A ``foxglove.messages`` object as its protobuf message, through its own schema."""
    schema = message.get_schema()
    return message_class(schema.name, schema.data).FromString(message.encode())


def advertised_class(channel):
    """The protobuf class of an advertised channel (the schema is base64 in the advertisement)."""
    assert channel['schemaEncoding'] == 'protobuf', channel
    return message_class(channel['schemaName'], base64.b64decode(channel['schema']))


def message_frame(frame):
    """``(subscription id, log time ns, payload)`` of a binary message frame."""
    opcode, subscription, log_time = struct.unpack_from('<BIQ', frame)
    assert opcode == MESSAGE_DATA, f'opcode {opcode:#x}, expected {MESSAGE_DATA:#x}'
    return subscription, log_time, frame[struct.calcsize('<BIQ'):]


def xyz(point):
    """A decoded Point3 or Vector3 as a (3,) array."""
    return np.array([point.x, point.y, point.z])


def composed(transforms, frame):
    """``frame``'s origin in the root frame, by walking the transforms up from it."""
    parents = {t.child_frame_id: t for t in transforms}
    point = np.zeros(3)
    while frame in parents:
        t = parents[frame]
        rotation = Rotation.from_quat([t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w])
        point = rotation.apply(point) + xyz(t.translation)
        frame = t.parent_frame_id
    assert frame == 'base_link'
    return point
