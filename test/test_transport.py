"""The transport choice: the UDP profile takes shared memory out, and its absence is caught.

Each case runs one rclpy participant in a subprocess with the environment ``transport_env``
gives, and asks ``check_no_shared_memory`` about it. The running system's processes are checked
in test_ros_runtime.py (``test_every_process_is_on_loopback_udp_with_no_shared_memory``).
"""

import os
import subprocess
import sys

import pytest
from ros_helpers import ROOT, free_domain_id

from mdc_ros.launch.supervisor import transport_env

pytestmark = pytest.mark.ros

PARTICIPANT = """
import sys, rclpy
from mdc_ros.launch.supervisor import check_no_shared_memory
rclpy.init()
node = rclpy.create_node('transport_probe')
try:
    check_no_shared_memory()
    print('no shared memory')
except RuntimeError as error:
    print(error)
node.destroy_node()
rclpy.try_shutdown()
"""


def participant(env):
    result = subprocess.run([sys.executable, '-c', PARTICIPANT], cwd=ROOT, env=env,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr[-2000:]
    return result.stdout.strip().splitlines()[-1]


@pytest.mark.parametrize(('transport', 'expected'), [
    ('udp', 'no shared memory'),
    ('shm', 'the UDP transport profile was not loaded: this process maps shared memory'),
])
def test_udp_maps_no_shared_memory_and_shm_is_caught(tmp_path, transport, expected):
    env = transport_env(dict(os.environ, ROS_DOMAIN_ID=str(free_domain_id())), transport,
                        tmp_path)
    assert participant(env).startswith(expected)


def test_the_udp_profile_is_written_and_whitelists_loopback(tmp_path):
    env = transport_env(dict(os.environ), 'udp', tmp_path)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    profile = (tmp_path / 'fastdds-udp-loopback.xml').read_text()
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(tmp_path / 'fastdds-udp-loopback.xml')
    assert '<useBuiltinTransports>false</useBuiltinTransports>' in profile
    assert '<address>127.0.0.1</address>' in profile
    network = transport_env(dict(os.environ), 'udp', tmp_path, network=True)
    assert '127.0.0.1' not in (tmp_path / 'fastdds-udp.xml').read_text()
    assert network['FASTRTPS_DEFAULT_PROFILES_FILE'].endswith('fastdds-udp.xml')
    shm = transport_env(network, 'shm', tmp_path)  # shm drops any profile it inherits
    assert shm['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert not {'FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE'} & set(shm)
