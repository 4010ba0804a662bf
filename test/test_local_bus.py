"""The container's in-process relay bus and the launcher's raw-stamp reading.

``LocalBus`` must deliver what a reliable, transient-local, depth-1 DDS reader would: every
value in order, the last one to a new reader, nothing after ``destroy``; and never inside the
poster's lock (a reader that posts in turn is delivered after it returns). ``header_stamp`` must
read the stamp rclpy serialized.
"""

import threading

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.serialization import serialize_message

from mdc_ros.launch.observer import header_stamp
from mdc_ros.nodes.local_bus import LocalBus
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
