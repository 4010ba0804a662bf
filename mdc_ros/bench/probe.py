"""The start-up probe: when the first joint state and each module's first answer arrive.

Run in its own process beside the system being started (``bench.startup``). It reads
``/joint_states`` and the commands of the modules it is given, and prints one JSON object a line
on stdout, times in wall-clock seconds (``time.time()``, the bench compares them with its own):

- ``{"event": "up"}`` once its node and readers exist;
- ``{"event": "state", "t": ...}`` for the first joint state;
- ``{"event": "answer", "module": k, "t": ...}`` for module k's first command, and again for
  its first command after a silence of ``GAP`` s (a restarted module's first answer).

Lines on stdin drive the threads-mode container: ``kill K`` and ``start K`` publish K on
``/mdc/container/kill_module`` and ``/mdc/container/start_module`` and print
``{"event": "sent", "what": ..., "module": K, "t": ...}`` with the time they went out.
"""

import argparse
import json
import sys
import threading
import time

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import UInt32

from ..interface import topics
from ..nodes import qos
from ..nodes.container import KILL_TOPIC, START_TOPIC
from ..nodes.executors import run_nodes

GAP = 0.15
"""s of silence after which a module's next command counts as a first answer again."""


def say(event, **values):
    print(json.dumps({'event': event, **values}), flush=True)


class Probe(Node):
    def __init__(self, modules):
        super().__init__('startup_probe', namespace='/mdc')
        self.lock = threading.Lock()
        self.state_seen = False
        self.last = {}  # module -> time of its last command
        self.create_subscription(JointState, topics.JOINT_STATES, self.on_state, qos.EVERY_SAMPLE)
        for k in modules:
            self.create_subscription(JointState, topics.command_topic(k),
                                     lambda msg, k=k: self.on_answer(k), qos.EVERY_SAMPLE)
        self.kill_pub = self.create_publisher(UInt32, KILL_TOPIC, 10)
        self.start_pub = self.create_publisher(UInt32, START_TOPIC, 10)

    def on_state(self, _msg):
        if not self.state_seen:
            self.state_seen = True
            say('state', t=time.time())

    def on_answer(self, k):
        now = time.time()
        with self.lock:
            last = self.last.get(k)
            self.last[k] = now
        if last is None or now - last > GAP:
            say('answer', module=k, t=now)

    def send(self, what, k):
        (self.kill_pub if what == 'kill' else self.start_pub).publish(UInt32(data=k))
        say('sent', what=what, module=k, t=time.time())


def read_commands(probe):
    """stdin, in a thread of its own: ``kill K`` / ``start K``."""
    for line in sys.stdin:
        words = line.split()
        if len(words) == 2 and words[0] in ('kill', 'start') and words[1].isdigit():
            probe.send(words[0], int(words[1]))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('modules', type=int, nargs='+', help='watch these modules, 1-based')
    options = parser.parse_args(argv)

    def build():
        probe = Probe(options.modules)
        threading.Thread(target=read_commands, args=(probe,), daemon=True).start()
        say('up')
        return [probe]

    run_nodes(build, 'single', [], name='startup_probe')  # SIGINT ends it cleanly
    return 0


if __name__ == '__main__':
    sys.exit(main())
