"""``nodes.common.latched_publisher``: a latched value is published again to each new reader.

Fast DDS 2.14 does not always hand a late-joining reader its transient-local sample
(eProsima/Fast-DDS#3822); the runtime's latched joint states and relays therefore publish their
last value again when a reader matches. One rclpy participant in a subprocess, in a domain of
its own: a reader that joins late hears the value, and the publisher was asked for it again.
"""

import json
import subprocess
import sys

from ros_helpers import ROOT, free_domain_id

from mdc_ros.launch.rosenv import ros_env

SCRIPT = r"""
import json, time
import rclpy
from std_msgs.msg import String
from mdc_ros.nodes import qos
from mdc_ros.nodes.common import latched_publisher

rclpy.init()
writer, reader = rclpy.create_node('latched_writer'), rclpy.create_node('late_reader')
asked, heard = [], []
value = String(data='the last value')
ready = []
again = String(data='sent again')
pub = latched_publisher(writer, String, 'latched_probe', qos.LATCHED,
                        lambda: asked.append(1) or (again if ready else None))
ready.append(1)
pub.publish(value)
executor = rclpy.executors.SingleThreadedExecutor()
executor.add_node(writer)
executor.add_node(reader)
end = time.monotonic() + 0.3
while time.monotonic() < end:
    executor.spin_once(timeout_sec=0.05)
before = len(asked)
reader.create_subscription(String, 'latched_probe', lambda m: heard.append(m.data), qos.LATCHED)
end = time.monotonic() + 10.0
while time.monotonic() < end and not (heard and len(asked) > before):
    executor.spin_once(timeout_sec=0.05)
end = time.monotonic() + 0.3
while time.monotonic() < end:
    executor.spin_once(timeout_sec=0.05)
print(json.dumps({'asked_before': before, 'asked': len(asked), 'heard': heard}))
rclpy.try_shutdown()
"""


def test_a_late_reader_is_sent_the_latched_value_again():
    env = ros_env(free_domain_id())
    env['PYTHONPATH'] = str(ROOT)
    done = subprocess.run([sys.executable, '-c', SCRIPT], env=env, capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result['asked_before'] == 0  # no reader yet: nothing to send again
    assert result['asked'] == 1  # one reader matched: asked once
    # the one sent again always arrives; the copy from the writer's history when Fast DDS
    # delivers it, before it
    assert result['heard'][-1] == 'sent again'
    assert result['heard'][:-1] in ([], ['the last value'])
