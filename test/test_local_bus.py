"""The container's in-process relay bus and the launcher's raw-stamp reading.

``LocalBus`` must deliver what a reliable, transient-local, depth-1 DDS reader would: every
value in order, the last one to a new reader, nothing after ``destroy``; and never inside the
poster's lock (a reader that posts in turn is delivered after it returns). ``header_stamp`` must
read the stamp rclpy serialized. ``JointFeed`` must hand each module its own joint's state out of
``/joint_states``, whatever the layout, and name what it cannot hand out.
"""

import math
import threading

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.serialization import serialize_message

from mdc_ros.interface.topics import joint_state_topic
from mdc_ros.launch.observer import header_stamp
from mdc_ros.nodes.local_bus import JointFeed, LocalBus
from mdc_ros.protocol.clock import SECOND


def test_values_arrive_in_order_and_a_new_reader_gets_the_last_one():
    bus = LocalBus([1, 2])
    heard = []
    bus.subscribe('a', lambda *v: heard.append(('first', v)))
    bus.post('a', (1, 'x'))
    bus.post('a', (2, 'y'))
    assert heard == []  # nothing before deliver: the poster may hold its lock
    bus.deliver()
    late = []
    bus.subscribe('a', lambda *v: late.append(v))
    bus.deliver()
    assert heard == [('first', (1, 'x')), ('first', (2, 'y'))]
    assert late == [(2, 'y')]  # transient local, depth 1
    assert bus.carries(2) and not bus.carries(3)


def test_a_destroyed_reader_hears_nothing_more_not_even_what_was_queued():
    bus = LocalBus([1])
    heard = []
    reader = bus.subscribe('a', lambda *v: heard.append(v))
    bus.post('a', (1,))
    reader.destroy()
    bus.post('a', (2,))
    bus.deliver()
    assert heard == []


def test_a_reader_that_posts_is_delivered_after_it_returns_in_order():
    # module i's relay reaches i + 1, which relays to i + 2 ...: a chain of posts, delivered
    # one after the other by the one deliver() call, never nested (a 121-module chain would
    # otherwise recurse 121 callbacks deep)
    bus = LocalBus(range(1, 201))
    depth, order = [0], []

    def hop(k):
        def reader(value):
            depth[0] += 1
            assert depth[0] == 1
            order.append(k)
            if k < 200:
                bus.post(f'relay_{k}', (value + 1,))
            depth[0] -= 1
        return reader

    for k in range(1, 201):
        bus.subscribe(f'relay_{k - 1}', hop(k))
    bus.post('relay_0', (0,))
    bus.deliver()
    assert order == list(range(1, 201))


def test_two_threads_posting_to_each_other_neither_deadlocks_nor_loses_a_value():
    bus = LocalBus([1, 2])
    locks = {1: threading.Lock(), 2: threading.Lock()}
    heard = {1: [], 2: []}

    def reader(me):
        def on_value(value):
            with locks[me]:  # as a module's callback takes its node lock
                heard[me].append(value)
        return on_value

    bus.subscribe('to_1', reader(1))
    bus.subscribe('to_2', reader(2))

    def poster(me, other):
        for k in range(2000):
            with locks[me]:  # posting under the node lock, delivering after it
                bus.post(f'to_{other}', (k,))
            bus.deliver()

    threads = [threading.Thread(target=poster, args=(1, 2)),
               threading.Thread(target=poster, args=(2, 1))]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=30)
    assert not any(thread.is_alive() for thread in threads), 'deadlock'
    bus.deliver()
    assert heard[1] == list(range(2000)) and heard[2] == list(range(2000))


@pytest.mark.parametrize('sec, nanosec', [(0, 0), (12, 345_678_901), (-3, 999_999_999),
                                          (2**31 - 1, 2**32 - 1)])
def test_header_stamp_reads_the_serialized_stamp(sec, nanosec):
    msg = DiagnosticArray()
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.header.frame_id = 'base_link'
    msg.status = [DiagnosticStatus(name='mdc: stability',
                                   values=[KeyValue(key='live', value='3')])]
    assert header_stamp(serialize_message(msg)) == sec * SECOND + nanosec  # ns


def test_header_stamp_refuses_what_is_not_little_endian_cdr():
    assert header_stamp(b'') is None
    assert header_stamp(b'\x00\x00' + bytes(10)) is None  # big-endian CDR: not read


def _states(names, positions, stamp=7):
    from builtin_interfaces.msg import Time
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Header

    return JointState(header=Header(stamp=Time(sec=stamp)), name=names, position=positions)


def test_the_joint_feed_hands_each_module_its_own_joint_whatever_the_layout():
    bus, warned = LocalBus(()), []
    feed = JointFeed(bus, 3, 1, lambda key, text: warned.append((key, text)), watched=(2,))
    heard = {j: [] for j in (1, 2, 3)}
    for j in heard:
        bus.subscribe(joint_state_topic(j), lambda stamp, theta, j=j: heard[j].append(
            (stamp.sec, theta)))
    feed.on_states(_states(['joint_3', 'joint_1', 'joint_2'], [0.3, 0.1, 0.2]))
    feed.on_states(_states(['joint_1', 'joint_2', 'joint_3'], [1.1, 1.2, 1.3], stamp=8))
    assert heard == {1: [(7, 0.1), (8, 1.1)], 2: [(7, 0.2), (8, 1.2)], 3: [(7, 0.3), (8, 1.3)]}
    late = []  # a reader that starts routing around a module now: its joint's last state at once
    bus.subscribe(joint_state_topic(3), lambda stamp, theta: late.append(theta))
    bus.deliver()
    assert late == [1.3] and warned == []


def test_the_joint_feed_names_what_it_cannot_hand_out_once_and_passes_values_as_sent():
    bus, warned = LocalBus(()), []
    feed = JointFeed(bus, 3, 1, lambda key, text: warned.append(text), watched=(2,))
    heard = []
    bus.subscribe(joint_state_topic(2), lambda stamp, theta: heard.append(theta))
    for _ in range(2):
        feed.on_states(_states(['joint_1', 'joint_3'], [0.1, 0.3]))
        feed.on_states(_states(['joint_1', 'joint_2', 'joint_3'], [0.1, 0.2]))
    assert warned == ["/joint_states has no position for ['joint_2']",
                      '/joint_states has 3 names but 2 positions']
    feed.on_states(_states(['joint_1', 'joint_2', 'joint_3'], [0.1, math.inf, 0.3]))
    assert heard == [math.inf]  # the module's protocol judges it (and names it)


def test_the_joint_feed_of_the_spatial_arm_hands_each_module_its_yaw_and_pitch():
    bus = LocalBus(())
    feed = JointFeed(bus, 2, 2, lambda key, text: pytest.fail(text))
    heard = []
    bus.subscribe(joint_state_topic(2), lambda stamp, theta: heard.append(theta))
    feed.on_states(_states(['joint_2_pitch', 'joint_1_yaw', 'joint_1_pitch', 'joint_2_yaw'],
                           [0.4, 0.1, 0.2, 0.3]))
    assert heard == [(0.3, 0.4)]
