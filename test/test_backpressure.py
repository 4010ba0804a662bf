"""Backpressure on the running system: asked for more states than the modules can answer, the
physics slows down to what they answer; nobody is braked, the run reaches the goal.

The state rate asked for, 2000 Hz for six modules in the neighbour topology, is 72 000 messages
a second through the relay: rclpy handles a few thousand on any machine of this kind (about
200 us to publish one and 180 us to take one here, docs/topology.md), so the modules cannot
keep up wherever this runs, and what is asserted is behaviour, not speed.
"""

import re

import pytest
from ros_helpers import launch_to_end

pytestmark = pytest.mark.ros


def test_more_states_than_the_modules_can_answer_slow_the_physics_and_brake_nobody(tmp_path):
    launch, code = launch_to_end(tmp_path, '--modules', 6, '--mode', 'realtime',
                                 '--state-rate', 2000, '--duration', 90, '--quiet',
                                 timeout=150)
    out, physics = launch.stdout(), launch.log('physics')
    assert code == 0, out[-3000:] + launch.stderr()[-3000:]
    assert 'mdc-launch: goal reached' in out
    # it slowed down: the pacer's first step down names the share the modules answered
    paced = re.findall(r'states at ([\d.]+) Hz \(state_rate 2000\): the modules answered '
                       r'(\d+) %', physics)
    assert paced and min(float(rate) for rate, _ in paced) < 2000.0
    assert all(int(share) < 90 for _, share in paced[:1])
    # and judged nobody dead: no brake, no route-around of a live module
    [counts] = re.findall(r'brakes (\d+), late holds (\d+), refused answers (\d+)',
                          launch.stderr() + physics)
    assert counts[0] == '0', physics[-3000:]
    assert 'every joint braked' not in out
    assert 'overloaded in ' in out  # the summary says it ran behind, with numbers
