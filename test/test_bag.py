"""Recording: ``mdc-launch --bag DIR`` writes a rosbag2 directory (MCAP storage, metadata.yaml)
that holds the run from state 0, and ``mdc-plot`` draws the run from it.

One lockstep run of four modules to the goal, with ``--record`` beside ``--bag``; the bag is read
back with a reader independent of the one that wrote it (the ``mcap`` package and
``mcap-ros2-support``, not rosbags) and must equal the launcher's CSV record to the bit. A probe
sends the goal the run already has on ``/mdc/goal`` (a no-op for the run), so that a person's goal
request is in the bag too. Then the refusals (an existing non-empty directory: exit code 2, from
the launcher and from the node) and the clean close on SIGTERM.
"""

import csv
import signal
import subprocess
import sys
import time

import pytest
import yaml
from geometry_msgs.msg import Point, PointStamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from ros_helpers import ROOT, Launch, Probe, free_domain_id, kill_pids, ros_env, wait_until
from std_msgs.msg import Header

from mdc_ros.interface import topics
from mdc_ros.nodes import qos
from mdc_ros.protocol.clock import seconds

pytestmark = pytest.mark.ros

N = 4
DT = 0.01
GOAL = (0.0, 100.0)
JOINT_STATE = 'sensor_msgs/msg/JointState'
TYPES = {
    '/joint_states': JOINT_STATE,
    '/mdc/eigs': 'std_msgs/msg/Float64MultiArray',
    '/mdc/stability': 'diagnostic_msgs/msg/DiagnosticArray',
    '/mdc/goal': 'geometry_msgs/msg/PointStamped',
    '/mdc/current_goal': 'geometry_msgs/msg/PointStamped',
    '/mdc/braked': JOINT_STATE,
    '/robot_description': 'std_msgs/msg/String',
    **{f'/mdc/module_{i}/command': JOINT_STATE for i in range(1, N + 1)},
}
def ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def send_goal_request(probe):
    """Publish the run's own goal on /mdc/goal once the physics and the recorder read it."""
    publisher = probe.publisher(PointStamped, '/mdc/goal', qos.TOOLS_DEFAULT)

    def readers():
        names = {i.node_name for i in probe.node.get_subscriptions_info_by_topic('/mdc/goal')}
        return {'physics', 'recorder'} <= names and publisher.get_subscription_count() >= 2

    wait_until(readers, 60, 'the physics and the recorder reading /mdc/goal')
    publisher.publish(PointStamped(header=Header(frame_id=topics.BASE_FRAME),
                                   point=Point(x=GOAL[0], y=GOAL[1])))


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('bag')
    domain = free_domain_id()
    probe = Probe(domain)
    began = time.monotonic()
    # command_timeout 2 s: a module descheduled on a loaded machine is not braked (every state
    # then has every module's answer)
    launch = Launch(tmp, domain, '--modules', N, '--bag', tmp / 'run.bag', '--record',
                    tmp / 'run.csv', '--command-timeout', 2.0, '--duration', 120, '--quiet')
    try:
        send_goal_request(probe)
        code = launch.wait(150)
    finally:
        launch.stop()
        probe.close()
    elapsed = time.monotonic() - began
    assert code == 0, launch.stderr()[-3000:]
    bag = tmp / 'run.bag'
    size = sum(f.stat().st_size for f in bag.iterdir())
    print(f'run with --bag: {elapsed:.1f} s wall, bag {size / 1e6:.2f} MB')
    return tmp, launch


def read_bag(directory):
    """``(metadata, schemas, {topic: [(log_time, decoded message)]})`` with mcap's reader."""
    metadata = yaml.safe_load((directory / 'metadata.yaml').read_text())
    info = metadata['rosbag2_bagfile_information']
    (name,) = info['relative_file_paths']
    messages, schemas = {}, {}
    with open(directory / name, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            schemas[channel.topic] = (schema.name, schema.encoding, channel.message_encoding)
            messages.setdefault(channel.topic, []).append((message.log_time, decoded))
    return info, schemas, messages


def read_csv(path):
    """``{t: (theta_1..theta_n)}`` of the launcher's record, floats as written (repr)."""
    with open(path, newline='') as stream:
        rows = list(csv.DictReader(stream))
    return {float(r['t']): tuple(float(r[f'theta_{i}']) for i in range(1, N + 1)) for r in rows}


def test_the_bag_is_a_jazzy_mcap_bag_with_the_topics_types_and_counts(recorded):
    tmp, launch = recorded
    info, schemas, messages = read_bag(tmp / 'run.bag')
    assert info['storage_identifier'] == 'mcap' and info['version'] == 9
    assert info['relative_file_paths'][0].endswith('.mcap')
    listed = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert set(listed) == set(TYPES), 'every recorded topic, nothing else'
    for topic, entry in listed.items():
        meta = entry['topic_metadata']
        assert meta['type'] == TYPES[topic] and meta['serialization_format'] == 'cdr'
        assert meta['type_description_hash'].startswith('RIHS01_')
        assert entry['message_count'] == len(messages[topic]) > 0, topic
        assert schemas[topic] == (TYPES[topic], 'ros2msg', 'cdr')
        offered = meta['offered_qos_profiles']
        assert offered and all(q['reliability'] == 'reliable' for q in offered), topic
    assert info['message_count'] == sum(len(m) for m in messages.values())
    for latched in ('/mdc/current_goal', '/mdc/braked', '/robot_description'):
        durability = {q['durability'] for q in listed[latched]['topic_metadata'][
            'offered_qos_profiles']}
        assert durability == {'transient_local'}
    counts = {topic: len(m) for topic, m in sorted(messages.items())}
    print(f'bag: {info["message_count"]} messages: {counts}')
    assert f'recorded bag {tmp / "run.bag"} ({info["message_count"]} messages' in launch.stdout()
    assert 'recorder exited with code 0' in launch.stdout()


def published_steps(messages):
    """Stamps (ns) of every state the physics published, 0 .. the last the bag holds."""
    last = round(1e-9 * ns(messages['/joint_states'][-1][1].header.stamp) / DT)
    return [round(k * DT * 1e9) for k in range(last + 1)]


def test_the_bag_holds_the_states_from_0_equal_to_the_csv_record(recorded):
    tmp, _ = recorded
    _, _, messages = read_bag(tmp / 'run.bag')
    states = messages['/joint_states']
    times = [log_time for log_time, _ in states]
    assert times == sorted(times)  # receive time, ns, in order
    steps = [ns(msg.header.stamp) for _, msg in states]
    published = published_steps(messages)
    assert steps[0] == 0 and steps == sorted(set(steps)) and set(steps) <= set(published)
    missing = sorted(set(published) - set(steps))
    bag = {}
    for _, msg in states:
        index = {name: k for k, name in enumerate(msg.name)}
        bag[seconds(ns(msg.header.stamp))] = tuple(msg.position[index[f'joint_{i}']]
                                                 for i in range(1, N + 1))
    record = read_csv(tmp / 'run.csv')
    common = bag.keys() & record.keys()
    print(f'states: {len(published)} published, {len(bag)} in the bag (missing {missing}), '
          f'{len(record)} in the CSV, {len(common)} in both')
    # nothing lost, in the bag or the CSV: the recorder and the launcher are outside the loop,
    # and the writers keep enough history (qos.EVERY_SAMPLE) to resend what a descheduled reader's
    # UDP buffer dropped (keeping 10 lost a few in about one run of ten)
    assert missing == []
    assert record.keys() <= bag.keys() and len(record) > 400
    assert [round(t / DT) for t in sorted(record)] == list(range(len(record)))
    assert all(bag[t] == record[t] for t in common)  # same stamps, same angles to the bit


def test_the_bag_has_one_command_per_module_per_state(recorded):
    tmp, _ = recorded
    _, _, messages = read_bag(tmp / 'run.bag')
    published = published_steps(messages)
    for i in range(1, N + 1):
        commands = messages[f'/mdc/module_{i}/command']
        assert all(list(msg.name) == [f'joint_{i}'] and len(msg.velocity) == 1
                   for _, msg in commands)
        answered = [ns(msg.header.stamp) for _, msg in commands]
        assert len(answered) == len(set(answered)), f'module_{i} answered a state twice'
        # lockstep: the physics steps once every module answered, so each state but the last
        # (out when the run was stopped) has its answer
        assert set(answered) <= set(published)
        missing = set(published[:-1]) - set(answered)
        assert not missing, f'module_{i}: {sorted(missing)}'


def test_the_bag_has_the_analysis_and_the_goal(recorded):
    tmp, _ = recorded
    _, _, messages = read_bag(tmp / 'run.bag')
    published = published_steps(messages)
    eigs = messages['/mdc/eigs']
    assert all([d.size for d in msg.layout.dim] == [N, 2] for _, msg in eigs)
    analysed = [ns(msg.header.stamp) for _, msg in messages['/mdc/stability']]
    assert analysed[0] == 0 and set(analysed) <= set(published)
    # the monitor analyses every state, in order; it may be stopped before the last few
    assert analysed == published[:len(analysed)] and len(analysed) >= 0.98 * len(published)
    assert abs(len(eigs) - len(analysed)) <= 1
    (_, current), *_ = messages['/mdc/current_goal']
    assert (current.point.x, current.point.y) == GOAL
    (_, request), = messages['/mdc/goal']
    assert (request.point.x, request.point.y) == GOAL


def test_mdc_plot_draws_the_run_from_the_bag(recorded):
    tmp, _ = recorded
    png = tmp / 'from-bag.png'
    result = subprocess.run([sys.executable, '-m', 'mdc_ros.launch.bag', str(tmp / 'run.bag'),
                             '-o', str(png)], cwd=ROOT, capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 10_000
    assert f'mdc-plot: wrote {png}' in result.stdout


def test_an_existing_non_empty_bag_directory_is_refused_before_anything_starts(tmp_path):
    taken = tmp_path / 'taken'
    taken.mkdir()
    (taken / 'metadata.yaml').write_text('an earlier bag\n')
    domain = free_domain_id()
    result = subprocess.run([sys.executable, '-m', 'mdc_ros.launch', '--domain-id', str(domain),
                             '--bag', str(taken)], cwd=ROOT, env=ros_env(domain),
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stderr
    assert (f'mdc-launch: bad configuration: bag {taken} exists and is not an empty directory'
            in result.stderr)
    assert (taken / 'metadata.yaml').read_text() == 'an earlier bag\n'
    # the node refuses it too, when started on its own
    result = subprocess.run([sys.executable, '-m', 'mdc_ros.nodes.recorder', '--ros-args',
                             '-r', '__ns:=/mdc', '-p', f'bag:={taken}'], cwd=ROOT,
                            env=ros_env(domain), capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stderr
    assert f'recorder: bad parameter: bag {taken} exists and is not an empty directory' in (
        result.stderr)


def test_the_recorder_closes_its_bag_on_sigterm(tmp_path):
    bag = tmp_path / 'alone'
    log = tmp_path / 'recorder.log'
    domain = free_domain_id()
    with open(log, 'wb') as out:
        process = subprocess.Popen([sys.executable, '-m', 'mdc_ros.nodes.recorder', '--ros-args',
                                    '-r', '__ns:=/mdc', '-p', f'bag:={bag}'], cwd=ROOT,
                                   env=ros_env(domain), stdout=out, stderr=subprocess.STDOUT,
                                   stdin=subprocess.DEVNULL)
    try:
        wait_until(lambda: (bag / 'alone.mcap').exists(), 30, 'the bag opened')
        process.send_signal(signal.SIGTERM)
        assert process.wait(15) == 0, log.read_text()
    finally:
        kill_pids([process])
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == 0 and info['storage_identifier'] == 'mcap'
    assert f'[recorder] 0 messages on 0 topics written to {bag}' in log.read_text()
