"""The live view: ``mdc-launch --foxglove PORT`` serves the running arm to a Foxglove WebSocket
client, and ``foxglove_node`` refuses a port it cannot serve on.

One lockstep run of four modules to a goal that is not the default, kept running; a client of
its own (the ``websockets`` package, the SDK's subprotocol) checks the advertised channels,
subscribes to all and decodes them as the Foxglove app would (protobuf with the schema the
channel carries, JSON with ``json.loads``): the joint states, the scene and the URDF's frames of
one state agree with the chain's kinematics, the goal is the launch goal, the eigenvalue series
has a mode per module. A client that connects later still gets the goal and the URDF, published
once at the start.
"""

import json
import socket
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from contextlib import ExitStack

import numpy as np
import psutil
import pytest
from foxglove_helpers import advertised_class, composed, message_frame, xyz
from ros_helpers import ROOT, Launch, free_domain_id, ros_env, wait_until
from websockets.exceptions import InvalidHandshake, WebSocketException
from websockets.sync.client import connect

from mdc_ros.core import Chain
from mdc_ros.interface.live_view import SUBPROTOCOL

pytestmark = pytest.mark.ros

N = 4
GOAL = (120.0, 150.0)
SCALE = 0.001  # length_scale: the scene and the frames are in metres
CHANNELS = {  # topic: (encoding, schema name), as a Foxglove user reads them in the app
    '/mdc/scene': ('protobuf', 'foxglove.SceneUpdate'),
    '/tf': ('protobuf', 'foxglove.FrameTransforms'),
    '/robot_description': ('json', 'std_msgs/msg/String'),
    '/joint_states': ('protobuf', 'foxglove.JointStates'),
    '/mdc/effector': ('protobuf', 'foxglove.Point3InFrame'),
    '/mdc/current_goal': ('protobuf', 'foxglove.Point3InFrame'),
    '/mdc/eigs': ('json', 'mdc.Eigenvalues'),
    '/mdc/stability': ('json', 'mdc.Stability'),
    '/diagnostics': ('json', 'diagnostic_msgs/msg/DiagnosticArray'),
}


def free_port():
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


class Client:
    """A Foxglove WebSocket client: the advertised channels, subscriptions, decoded messages."""

    def __init__(self, port):
        self.connection = ExitStack()  # websockets wants its connection closed as a context
        self.socket = self.connection.enter_context(
            connect(f'ws://127.0.0.1:{port}', subprotocols=[SUBPROTOCOL], open_timeout=5))
        self.channels = {}  # topic -> advertised channel
        self.by_subscription = {}
        self.messages = {}  # topic -> [decoded message, ...]

    def next(self, deadline):
        """The next frame, or None at ``deadline``."""
        try:
            return self.socket.recv(timeout=max(deadline - time.monotonic(), 0.01))
        except TimeoutError:
            return None

    def advertised(self, timeout=10.0):
        deadline = time.monotonic() + timeout
        while set(self.channels) < set(CHANNELS) and time.monotonic() < deadline:
            text = self.next(deadline)
            if isinstance(text, str) and json.loads(text)['op'] == 'advertise':
                self.channels.update({c['topic']: c for c in json.loads(text)['channels']})
        return self.channels

    def subscribe(self, topics):
        subscriptions = []
        for k, topic in enumerate(topics):
            channel = self.channels[topic]
            decode = (json.loads if channel['encoding'] == 'json'
                      else advertised_class(channel).FromString)
            self.by_subscription[k] = (topic, decode)
            subscriptions.append({'id': k, 'channelId': channel['id']})
        self.socket.send(json.dumps({'op': 'subscribe', 'subscriptions': subscriptions}))

    def receive(self, enough, timeout):
        """Decode messages until ``enough(self.messages)`` or ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while not enough(self.messages) and time.monotonic() < deadline:
            frame = self.next(deadline)
            if isinstance(frame, bytes):
                subscription, _, payload = message_frame(frame)
                topic, decode = self.by_subscription[subscription]
                self.messages.setdefault(topic, []).append(decode(payload))
        return self.messages

    def close(self):
        self.connection.close()


def connected(port):
    try:
        return Client(port)
    except (OSError, InvalidHandshake, WebSocketException, TimeoutError):
        return None


def stamp_of(timestamp):
    return (timestamp.seconds, timestamp.nanos)


def one_state(messages):
    """A stamp the joint states, the scene and the frames all have (one state's three views)."""
    stamps = [{stamp_of(m.timestamp) for m in messages.get('/joint_states', [])},
              {stamp_of(m.entities[0].timestamp) for m in messages.get('/mdc/scene', [])},
              {stamp_of(m.transforms[0].timestamp) for m in messages.get('/tf', [])}]
    common = set.intersection(*stamps)
    return max(common) if common else None


def by_stamp(messages, topic, stamp, timestamp_of):
    return next(m for m in messages[topic] if stamp_of(timestamp_of(m)) == stamp)


def test_the_live_view_serves_the_running_arm(tmp_path):
    port = free_port()
    launch = Launch(tmp_path, free_domain_id(), '--foxglove', port, '--modules', N,
                    '--goal', *GOAL, '--keep-running', '--duration', 150)
    clients = []
    try:
        client = wait_until(lambda: connected(port), 90, f'the Foxglove server on port {port}',
                            interval=0.5)
        clients.append(client)
        advertised = client.advertised()
        assert {t: (c['encoding'], c['schemaName']) for t, c in advertised.items()} == CHANNELS
        client.subscribe(CHANNELS)

        def enough(messages):
            return set(messages) == set(CHANNELS) and one_state(messages) is not None

        messages = client.receive(enough, 90)
        assert set(messages) == set(CHANNELS), f'nothing on {set(CHANNELS) - set(messages)}'
        stamp = one_state(messages)
        assert stamp is not None, 'no state whose joint states, scene and frames all came'

        # one state, three views: the angles, the scene's polyline, the URDF's frames
        states = by_stamp(messages, '/joint_states', stamp, lambda m: m.timestamp)
        assert [j.name for j in states.joints] == [f'joint_{i}' for i in range(1, N + 1)]
        theta = np.array([j.position for j in states.joints])
        points = np.zeros((N + 1, 3))
        points[:, :2] = Chain([100.0] * N).points(theta) * SCALE
        scene = by_stamp(messages, '/mdc/scene', stamp, lambda m: m.entities[0].timestamp)
        arm = next(e for e in scene.entities if e.id == 'arm')
        assert np.allclose([xyz(p) for p in arm.lines[0].points], points, atol=1e-9)
        goal_entity = next(e for e in scene.entities if e.id == 'goal')
        assert np.allclose(xyz(goal_entity.spheres[0].pose.position),
                           [GOAL[0] * SCALE, GOAL[1] * SCALE, 0.0])
        frames = by_stamp(messages, '/tf', stamp, lambda m: m.transforms[0].timestamp)
        assert np.allclose(composed(frames.transforms, f'link_{N}_tip'), points[-1], atol=1e-9)

        goal = messages['/mdc/current_goal'][0]
        assert (goal.frame_id, xyz(goal.point).tolist()) == ('base_link', [*GOAL, 0.0])
        effector = messages['/mdc/effector'][-1]
        assert effector.frame_id == 'base_link'
        assert 0.0 < np.linalg.norm(xyz(effector.point)) <= 100.0 * N + 1e-9
        eigs = messages['/mdc/eigs'][-1]
        assert eigs['modes'] == N  # law p, nothing braked: a mode per module
        assert set(eigs) == {'modes'} | {f'{part}_{k}' for part in ('re', 'im')
                                         for k in range(1, N + 1)}
        assert all(isinstance(eigs[f're_{k}'], float) for k in range(1, N + 1))
        summary = messages['/mdc/stability'][-1]
        assert summary['values']['distance'] >= 0.0 and summary['values']['live'] == N
        assert summary['level'] in (0, 1, 2) and summary['t'] > 0.0
        statuses = [s for m in messages['/diagnostics'] for s in m['status']]
        assert statuses and all(s['name'].startswith('mdc/') for s in statuses)
        urdf = ET.fromstring(messages['/robot_description'][0]['data'])
        assert [j.get('name') for j in urdf.iter('joint') if j.get('type') == 'continuous'] == [
            f'joint_{i}' for i in range(1, N + 1)]
        client.close()

        # a late client still gets what was published once, at the start
        late = connected(port)
        clients.append(late)
        late.advertised()
        late.subscribe(['/mdc/current_goal', '/robot_description'])
        got = late.receive(lambda m: len(m) == 2, 10)
        assert set(got) == {'/mdc/current_goal', '/robot_description'}, set(got)
        assert xyz(got['/mdc/current_goal'][0].point).tolist() == [*GOAL, 0.0]
        assert got['/robot_description'][0]['data'].startswith('<?xml')

        # the bridge only reads: the physics does not wait for it, the URL was shown
        physics = launch.child_pid('physics')
        wait_for = next(a for a in psutil.Process(physics).cmdline() if a.startswith('wait_for'))
        assert 'foxglove' not in wait_for
        assert f'live view: open ws://127.0.0.1:{port}' in launch.stderr()
    finally:
        for c in clients:
            c.close()
        launch.stop()


def run_node(*args, timeout=60):
    domain = free_domain_id()
    command = [sys.executable, '-m', 'mdc_ros.nodes.foxglove', '--ros-args',
               '-r', '__ns:=/mdc', *args]
    return subprocess.run(command, cwd=ROOT, env=ros_env(domain), capture_output=True,
                          text=True, timeout=timeout)


def test_the_node_refuses_a_port_in_use_and_one_out_of_range():
    with socket.socket() as held:
        held.bind(('127.0.0.1', 0))
        held.listen()
        port = held.getsockname()[1]
        busy = run_node('-p', f'foxglove_port:={port}')
    assert busy.returncode == 2, busy.stderr
    assert (f'foxglove: bad parameter: cannot serve on 127.0.0.1:{port} (foxglove_host, '
            'foxglove_port)') in busy.stderr
    assert 'Address already in use' in busy.stderr and 'Traceback' not in busy.stderr
    out_of_range = run_node('-p', 'foxglove_port:=70000')
    assert out_of_range.returncode == 2, out_of_range.stderr
    assert 'foxglove_port must be in [1, 65535], got 70000' in out_of_range.stderr
