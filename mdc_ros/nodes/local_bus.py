"""In-process relays and joint states for the module nodes of one process.

In the neighbour topology every module sends two relays per state to its neighbours. When both
neighbours live in the same container process, sending them through DDS means serialising,
looping through the UDP stack and deserialising a PointStamped inside one process, and one
executor then dispatches every relay of the chain: at n = 64 that took the container from 52 Hz
(global topology) down to 0.5 Hz. ``LocalBus`` hands such a relay straight to its reader's
callback instead, as rclcpp's intra-process communication does for components.

Joint states too, in every isolation: the physics publishes one ``/joint_states`` per state (not
n + 1 messages), and ``JointFeed`` reads it once per process (the container's, or a module
process's own) and posts each joint's state on the bus (``topics.joint_state_topic``), where a
module reads its own joint alone, as its encoder would give it (and a neighbour's while it
routes around that neighbour).

What a reader sees is what DDS would deliver under ``qos.LATCHED`` (reliable, transient local,
depth 1): every value in order, and on subscribing, the last value already sent on that topic.
The relay topics are still DDS publishers of the module nodes (``ros2 topic list`` and
``ros2 node info`` show them), and a module publishes on DDS whenever something outside the
container reads them (``ros2 topic echo``, a bag), so nothing is hidden from the ROS graph's
readers; only the container's own readers are not DDS subscriptions.

Order. Every module of the container runs on the executor thread, and a delivery may post
again (a relay answered by a relay): ``deliver`` runs the queue in posting order, and a post
made while a delivery runs is delivered by it, not by a nested call.
"""

import collections
import threading

from ..interface import topics


class LocalBus:
    """Relays between the modules ``hosted`` in this process (a set of 1-based indices); with
    ``joints``, also each joint's state (``topics.joint_state_topic``), posted by a ``JointFeed``
    from ``/joint_states``."""

    def __init__(self, hosted, joints=False):
        self.hosted = frozenset(int(i) for i in hosted)
        self.joints = bool(joints)
        self.readers = collections.defaultdict(list)  # topic -> [callback]
        self.last = {}  # topic -> the last value posted on it (transient local)
        self.queue = collections.deque()  # (callback, value)
        self.lock = threading.Lock()
        self.delivering = False

    def carries(self, module):
        """True when module ``module``'s relays travel on this bus (it is hosted here)."""
        return module in self.hosted

    def post(self, topic, value):
        """Queue ``value`` (a tuple) for every reader of ``topic``; delivered by ``deliver``."""
        with self.lock:
            self.last[topic] = value
            self.queue.extend((callback, value) for callback in self.readers[topic])

    def post_all(self, items):
        """``post`` each ``(topic, value)`` of ``items``, under one lock."""
        with self.lock:
            for topic, value in items:
                self.last[topic] = value
                readers = self.readers.get(topic)
                if readers:
                    self.queue.extend((callback, value) for callback in readers)

    def subscribe(self, topic, callback):
        """A reader of ``topic`` (``callback(*value)``); it is handed the last value at once (on
        the next ``deliver``), as a transient-local DDS reader would be."""
        reader = LocalReader(self, topic, callback)
        with self.lock:
            self.readers[topic].append(callback)
            if topic in self.last:
                self.queue.append((callback, self.last[topic]))
        return reader

    def forget(self, topic):
        """Drop the last value of ``topic``: its writer is gone (a destroyed module node), and
        a DDS reader matched after that would get nothing from it either."""
        with self.lock:
            self.last.pop(topic, None)

    def unsubscribe(self, topic, callback):
        with self.lock:
            if callback in self.readers[topic]:
                self.readers[topic].remove(callback)
            self.queue = collections.deque(item for item in self.queue if item[0] != callback)

    def deliver(self):
        """Run every queued delivery, in order, unless a delivery is under way already."""
        with self.lock:
            if self.delivering:
                return
            self.delivering = True
        try:
            while True:
                with self.lock:
                    if not self.queue:
                        self.delivering = False
                        return
                    callback, value = self.queue.popleft()
                callback(*value)
        except BaseException:
            with self.lock:
                self.delivering = False
            raise


class LocalReader:
    """A subscription on a ``LocalBus``; ``destroy`` ends it (as a node's
    ``destroy_subscription`` does for a DDS one)."""

    def __init__(self, bus, topic, callback):
        self.bus, self.topic, self.callback = bus, topic, callback

    def destroy(self):
        self.bus.unsubscribe(self.topic, self.callback)


class JointFeed:
    """``/joint_states`` onto a ``LocalBus``: ``on_states(msg)`` posts the state of each module
    of an ``n``-module chain (``dof`` joints each) whose joints the message names, as
    ``(stamp, angle)`` (the spatial arm's ``(stamp, (yaw, pitch))``) on
    ``topics.joint_state_topic(j)``, then delivers. The names are looked up once per layout.
    ``warn(key, text)`` hears what is wrong with a message, once per key: a layout whose names
    and positions differ in number (the message is skipped), a ``watched`` module's joints it
    lacks. Values are posted as sent, finite or not: the module's protocol judges them (and
    names a non-finite one)."""

    def __init__(self, bus, n, dof, warn, watched=()):
        self.bus, self.dof, self._warn = bus, dof, warn
        self.said = set()
        self.names = topics.joint_names(n, dof)
        self.watched = tuple(watched)  # the modules whose joints must be there
        self.layout, self.slots = None, []

    def on_states(self, msg):
        names = msg.name
        if names != self.layout:
            self._look_up(names)
        positions = msg.position
        if len(positions) != len(self.layout):
            self.warn('layout', f'/joint_states has {len(self.layout)} names but '
                      f'{len(positions)} positions')
            return
        stamp = msg.header.stamp
        if self.dof == 1:
            self.bus.post_all((topic, (stamp, positions[k])) for k, topic in self.slots)
        else:
            self.bus.post_all((topic, (stamp, (positions[yaw], positions[pitch])))
                              for (yaw, pitch), topic in self.slots)
        self.bus.deliver()

    def warn(self, key, text):
        if key not in self.said:
            self.said.add(key)
            self._warn(key, text)

    def _look_up(self, names):
        index = {name: k for k, name in enumerate(names)}
        self.layout, self.slots = list(names), []
        for j in range(1, len(self.names) // self.dof + 1):
            own = topics.module_joints(self.names, j, self.dof)
            if all(name in index for name in own):
                slot = index[own[0]] if self.dof == 1 else tuple(index[name] for name in own)
                self.slots.append((slot, topics.joint_state_topic(j)))
            elif j in self.watched:
                self.warn(('missing', j), f'/joint_states has no position for {own}')
