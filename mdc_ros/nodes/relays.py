"""A neighbour module node's relay endpoints: the relays it writes and the ones it reads.

``Relays`` writes each relay the protocol sends (``Send``) to the modules of its process
through the process's ``LocalBus``, and on DDS (a latched PointStamped per relay, or for the
null relay's a JointState whose ``name`` labels each ``position``, ``neighbour.NAMED``;
``frame_id`` the frame the value is relative to, ``header.stamp`` the oldest joint state it
was composed from; an empty frame for a sign of life) unless only the bus's readers read it.
It reads what the protocol asks for (``Subscribe`` / ``Unsubscribe``): a neighbour's relay,
from the bus when that neighbour runs in this process and from DDS otherwise, or a dead
neighbour's joint, from the joint states the process reads already.
"""

from geometry_msgs.msg import PointStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from ..interface import topics
from ..protocol.neighbour import JOINT, NAMED
from . import qos
from .common import latched_publisher, ns_of, time_of
from .executors import ends_quietly_at_shutdown
from .local_bus import LocalReader


class Relays:
    """Module ``index``'s relays on ``node`` (``frames``: topic -> the frame each relay it sends
    is in; ``dim``: 2 or 3 floats a value), over ``bus`` (the process's ``LocalBus``).
    ``heard(event, *args)`` feeds the protocol what a reader heard (the node's ``act``, by the
    event's name)."""

    def __init__(self, node, bus, index, frames, dim, heard):
        self.node, self.bus, self.index, self.dim, self.heard = node, bus, index, dim, heard
        self.msgs = {topic: JointState(header=Header(frame_id=frame), name=list(NAMED[topic]))
                     if topic in NAMED else PointStamped(header=Header(frame_id=frame))
                     for topic, frame in frames.items()}
        self.values = {}  # topic -> (stamp, vector) last sent (its message filled lazily)
        self.active = False  # an inactive module is not to be heard, even by a late reader
        self.writers = {topic: latched_publisher(
            node, type(self.msgs[topic]), topics.relay_topic(index, topic), qos.LATCHED,
            lambda topic=topic: self.last(topic)) for topic in frames}
        self.reading = {}  # (Topic, module) -> its reader (DDS or LocalBus)

    @property
    def context(self):
        return self.node.context

    # writing --------------------------------------------------------------------------------
    def last(self, topic):
        """The last value sent on the ``topic`` relay, for a reader that has just matched; None
        before the first or while inactive."""
        if not self.active or topic not in self.values:
            return None
        return self.msg(topic)

    def msg(self, topic):
        """The ``topic`` relay's message, filled with the last value sent on it."""
        msg = self.msgs[topic]
        stamp, vector = self.values[topic]
        msg.header.stamp = time_of(stamp)
        if topic in NAMED:
            msg.position = [float(v) for v in vector]
        else:
            msg.point.x, msg.point.y, msg.point.z = (*vector, 0.0)[:3]  # planar: z = 0
        return msg

    def send(self, send):
        """One relay value, or a sign of life (no frame, no value)."""
        writer = self.writers[send.topic]
        msg = None
        if send.vector is None:
            msg = type(self.msgs[send.topic])(
                header=Header(stamp=self.node.get_clock().now().to_msg()))
            value = ('', ns_of(msg.header.stamp), *(0.0,) * self.dim)
        else:
            self.values[send.topic] = (send.stamp, send.vector)
            value = (self.msgs[send.topic].header.frame_id, send.stamp, *send.vector)
        if self.bus.carries(self.index):
            self.bus.post(topics.relay_topic(self.index, send.topic), value)
            if writer.readers == 0:  # as of the last matched event: a reader just matched
                return  # gets the last value from that event (latched_publisher)
        writer.publish(msg if msg is not None else self.msg(send.topic))

    def forget(self):
        """This process's modules stop hearing this one's relays (they route around it)."""
        if self.bus.carries(self.index):
            for topic in self.writers:
                self.bus.forget(topics.relay_topic(self.index, topic))

    # reading --------------------------------------------------------------------------------
    def subscribe(self, decision):
        topic, j = decision.key
        if topic == JOINT:  # a dead neighbour's joint: from the joint states read already
            self.reading[decision.key] = self.bus.subscribe(
                topics.joint_state_topic(j),
                lambda stamp, theta, j=j: self.heard('on_joint', j, ns_of(stamp), theta))
        elif self.bus.carries(j):  # in this process
            self.reading[decision.key] = self.bus.subscribe(
                topics.relay_topic(j, topic),
                lambda frame, stamp, *point, topic=topic, j=j: self.heard(
                    'on_relay', topic, j, frame, stamp, point))
        else:
            self.reading[decision.key] = self.node.create_subscription(
                JointState if topic in NAMED else PointStamped, topics.relay_topic(j, topic),
                lambda msg, topic=topic, j=j: self.on_relay(topic, j, msg), qos.LATCHED)

    @ends_quietly_at_shutdown
    def on_relay(self, topic, module, msg):
        if topic in NAMED:
            values = tuple(msg.position) if list(msg.name) == list(NAMED[topic]) or (
                not msg.header.frame_id) else ()  # names that differ: no value of this relay
        else:
            values = (msg.point.x, msg.point.y, msg.point.z)
        self.heard('on_relay', topic, module, msg.header.frame_id, ns_of(msg.header.stamp),
                   values)

    def unsubscribe(self, decision):
        self._drop(self.reading.pop(decision.key))

    def stop_reading(self):
        """Every reader the protocol asked for, gone."""
        for reader in self.reading.values():
            self._drop(reader)
        self.reading = {}

    def _drop(self, reader):
        if isinstance(reader, LocalReader):
            reader.destroy()
        else:
            self.node.destroy_subscription(reader)

    def destroy(self):
        """Undo the writers (``cleanup``)."""
        self.stop_reading()
        for writer in self.writers.values():
            self.node.destroy_publisher(writer)
        self.writers = {}
