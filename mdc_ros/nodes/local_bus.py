"""In-process relays between the module nodes of one container (``--isolation threads``).

In the neighbour topology every module sends two relays per state to its neighbours. When both
neighbours live in the same container process, sending them through DDS means serialising,
looping through the UDP stack and deserialising a PointStamped inside one process, and one
executor then dispatches every relay of the chain: at n = 64 that took the container from 52 Hz
(global topology) down to 0.5 Hz. ``LocalBus`` hands such a relay straight to its reader's
callback instead, as rclcpp's intra-process communication does for components.

Joint states too: the container reads ``/joint_states`` once and posts each joint's state on
the bus, so the physics sends one message per state instead of n (``joint_state_topics``
false) and each module still gets its own joint's state alone, as its encoder would give it.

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


class LocalBus:
    """Relays between the modules ``hosted`` in this process (a set of 1-based indices); with
    ``joints``, also each joint's state (``module_<i>/joint_state``), posted by the container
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
