"""The bench observer: achieved rate and state->command latency of modules, from their commands.

Run in its own process next to the system being measured. It subscribes to
``/mdc/module_<i>/command`` (stamped with the state each answers) of the modules it is told to
watch and to ``/joint_states``, and reads the DDS message info of every sample:

- rate: the publisher's sequence number advances by one per command, so the rate of module i
  is (sequence numbers advanced over the window) / window, which stays right even if this
  observer drops samples under load;
- latency: the command's stamp is the stamp of the joint state it answered, and the DDS
  source timestamp is the instant the module published it, so
  ``publish latency = source_timestamp - stamp`` is state->command time measured on the modules'
  side (no observer queueing in it); ``receive latency = received_timestamp - stamp`` adds the
  delivery to this observer; ``turnaround = source_timestamp - the state's own source
  timestamp`` (the state found by its stamp) is the same from publish to publish, and needs no
  wall-clock stamp, so it also works in lockstep (sim-time stamps).

Protocol on stdout, one JSON object a line: ``{"event": "ready", ...}`` once every watched module
has been heard (or ``--ready-timeout`` passed), ``{"event": "start"}`` when the window opens after
``--warmup`` s, and ``{"event": "result", ...}`` at its end, after which it exits.
"""

import argparse
import json
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ..interface import topics
from ..nodes import qos
from ..nodes.common import ns_of
from ..nodes.executors import EXECUTORS, make_executor

PUBLISHED_KEPT = 2000
"""States whose publish time is kept to match commands against (20 s at 100 Hz)."""


class Stream:
    """Sequence numbers and latencies of one topic's samples, from their message info."""

    def __init__(self, published=None):
        self.last_seq = None
        self.window_seq = None
        self.window_start = None
        self.latency_publish = []
        self.latency_receive = []
        self.turnaround = []
        self.measuring = False
        self.published = published  # stamp (ns) -> source timestamp (ns) of the states

    def on_sample(self, stamp, info):
        self.last_seq = info['publication_sequence_number']
        if self.measuring and self.window_seq is None:
            # nothing heard before the window opened: count from this first sample, over the
            # time since it (counting from sequence 0 would credit the whole run to the window)
            self.window_seq, self.window_start = self.last_seq, time.monotonic()
        if self.measuring:
            stamp_ns = ns_of(stamp)
            self.latency_publish.append(info['source_timestamp'] - stamp_ns)
            self.latency_receive.append(info['received_timestamp'] - stamp_ns)
            state_published = self.published.get(stamp_ns) if self.published else None
            if state_published is not None:
                self.turnaround.append(info['source_timestamp'] - state_published)

    def open(self):
        self.window_seq, self.window_start = self.last_seq, time.monotonic()
        self.measuring = True

    def close(self, seconds):
        """Figures of the window: rate (Hz), samples seen, latencies (ns lists)."""
        self.measuring = False
        if self.window_seq is not None:  # heard from late: the part of the window it was heard
            seconds = min(seconds, time.monotonic() - self.window_start)
        return {
            # None: never heard, which a rate of 0.0 would hide (a 48-process baseline whose
            # watched echo was not matched within the ready timeout once read 0.0 Hz)
            'rate_hz': (None if self.window_seq is None else 0.0 if seconds <= 0.0
                        else (self.last_seq - self.window_seq) / seconds),
            'samples': len(self.latency_publish),
            'publish_ns': self.latency_publish,
            'receive_ns': self.latency_receive,
            'turnaround_ns': self.turnaround,
        }


class Observer(Node):
    """Watch the commands of modules ``indices`` and the joint states."""

    def __init__(self, indices):
        super().__init__('bench_observer', namespace='/mdc')
        self.published = {}
        self.modules = {i: Stream(self.published) for i in indices}
        self.states = Stream()
        for i, stream in self.modules.items():
            self.create_subscription(
                JointState, topics.command_topic(i),
                lambda msg, info, s=stream: s.on_sample(msg.header.stamp, info), qos.EVERY_SAMPLE,
            )
        self.create_subscription(JointState, topics.JOINT_STATES, self.on_state, qos.EVERY_SAMPLE)
        # the neighbour topology's information ages, as the first and last module report them
        self.n = max(indices)
        self.ages = {}
        self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS_TOPIC, self.on_diagnostics,
                                 qos.TOOLS_DEFAULT)

    def on_diagnostics(self, msg):
        """Keep module 1's effector age and module n's goal age (p50, p99 ms), the newest."""
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            for index, side, name in ((1, 'effector', 'effector_at_1'),
                                      (self.n, 'goal', 'goal_at_n')):
                if status.name == f'mdc/module_{index}' and f'{side}_age_p50_ms' in values:
                    self.ages[name] = {q: float(values[f'{side}_age_{q}_ms'])
                                       for q in ('p50', 'p99')}

    def on_state(self, msg, info):
        stamp = msg.header.stamp
        self.published[ns_of(stamp)] = info['source_timestamp']
        if len(self.published) > PUBLISHED_KEPT:
            del self.published[next(iter(self.published))]  # the oldest (dicts keep order)
        self.states.on_sample(stamp, info)

    def heard(self):
        return sum(s.last_seq is not None for s in self.modules.values())

    def streams(self):
        return [self.states, *self.modules.values()]


def emit(event, **fields):
    print(json.dumps({'event': event, **fields}), flush=True)


def spin_for(executor, seconds, until=None):
    """Spin for ``seconds`` of wall time, or until ``until()`` is true."""
    end = time.monotonic() + seconds
    while time.monotonic() < end and not (until and until()):
        executor.spin_once(timeout_sec=0.05)


def main(args=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('indices', type=int, nargs='+', help='watch these modules, 1-based')
    parser.add_argument('--warmup', type=float, default=2.0, help='s after ready')
    parser.add_argument('--window', type=float, default=5.0, help='measured window, s')
    parser.add_argument('--ready-timeout', type=float, default=60.0, help='s')
    parser.add_argument('--executor', choices=EXECUTORS, default='events')
    options, ros_args = parser.parse_known_args(args)
    rclpy.init(args=ros_args)
    node = Observer(options.indices)
    executor = make_executor(options.executor)
    executor.add_node(node)
    try:
        started = time.monotonic()
        spin_for(executor, options.ready_timeout,
                 until=lambda: node.heard() == len(node.modules))
        emit('ready', heard=node.heard(), after_s=time.monotonic() - started)
        spin_for(executor, options.warmup)
        for stream in node.streams():
            stream.open()
        opened = time.monotonic()
        emit('start')
        spin_for(executor, options.window)
        seconds = time.monotonic() - opened
        emit(
            'result',
            window_s=seconds,
            states=node.states.close(seconds),
            modules={str(i): s.close(seconds) for i, s in node.modules.items()},
            ages_ms=node.ages,
        )
    except KeyboardInterrupt:
        sys.exit(1)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
