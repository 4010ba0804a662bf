"""The Foxglove bridge's conversions (``interface.live_view``), decoded as a client decodes
them, and the launcher's refusal of a bad ``--foxglove`` port; no ROS."""

import json
import math
import socket

import foxglove
import numpy as np
import pytest
from foxglove_helpers import composed, decoded, xyz

from mdc_ros.core import Chain, SpatialChain
from mdc_ros.interface import live_view
from mdc_ros.interface.params import ConfigError
from mdc_ros.launch import main as launch_main
from mdc_ros.launch.config import check_port_free
from mdc_ros.urdf import chain_urdf

SCALE = 0.001


def test_the_scene_draws_links_joints_braked_and_goal_in_metres():
    chain = Chain([100.0, 50.0, 25.0])
    theta = np.array([math.pi / 2, 0.0, -math.pi / 2])
    scene = decoded(live_view.scene_update(chain.points(theta), chain.reach, SCALE, braked={1},
                                           goal=(10.0, 120.0), stamp_ns=2_500_000_001))
    arm, goal = scene.entities
    assert (arm.id, arm.frame_id, goal.id) == ('arm', 'base_link', 'goal')
    assert (arm.timestamp.seconds, arm.timestamp.nanos) == (2, 500_000_001)
    # straight along +x for 150 mm, then 25 mm along +y (the paper's convention)
    expected = [[0, 0, 0], [0.1, 0, 0], [0.15, 0, 0], [0.15, 0.025, 0]]
    assert np.allclose([xyz(p) for p in arm.lines[0].points], expected)
    centres = [xyz(s.pose.position) for s in arm.spheres]
    assert np.allclose(centres, expected)  # a sphere on every joint, and the effector's
    red = [s.color.r > 0.5 and s.color.b < 0.5 for s in arm.spheres[:-1]]
    assert red == [False, True, False]  # module 2 braked
    assert np.allclose(xyz(goal.spheres[0].pose.position), [0.01, 0.12, 0.0])
    assert arm.lines[0].thickness == pytest.approx(0.03 * 175.0 * SCALE)


def test_the_scene_of_the_spatial_arm_keeps_its_z_and_has_no_goal_entity_without_a_goal():
    chain = SpatialChain([100.0, 100.0])
    q = np.array([0.0, math.pi / 2, 0.0, 0.0])  # module 1 pitched up: the arm along +z
    scene = decoded(live_view.scene_update(chain.points(q), chain.reach, SCALE))
    [arm] = scene.entities
    assert np.allclose([xyz(p) for p in arm.lines[0].points],
                       [[0, 0, 0], [0, 0, 0.1], [0, 0, 0.2]], atol=1e-12)


def test_points_of_a_wrong_shape_are_refused_by_shape():
    with pytest.raises(ValueError, match=r'\(n\+1, 2\) or \(n\+1, 3\), got shape \(3,\)'):
        live_view.arm_points([0.0, 1.0, 2.0], SCALE)


def test_joint_states_keep_names_positions_and_speeds():
    states = decoded(live_view.joint_states(['joint_1', 'joint_2'], [0.5, -1.0], [0.1, 0.0],
                                            stamp_ns=7))
    assert [(j.name, j.position, j.velocity) for j in states.joints] == [
        ('joint_1', 0.5, 0.1), ('joint_2', -1.0, 0.0)]
    assert states.timestamp.nanos == 7
    without = decoded(live_view.joint_states(['joint_1'], [0.5], None))
    assert not without.joints[0].HasField('velocity')


def test_a_point_is_in_base_link_with_z_zero_for_a_planar_one():
    point = decoded(live_view.point_in_frame((100.0, 150.0), stamp_ns=3_000_000_000))
    assert (point.frame_id, point.timestamp.seconds) == ('base_link', 3)
    assert xyz(point.point).tolist() == [100.0, 150.0, 0.0]


def test_eigen_series_names_every_mode_and_is_strict_json():
    rows = [[-0.0, 0.0], [-1.3, 0.5], [-1.3, -0.5], [math.nan, 0.0]]
    series = live_view.eigen_series(np.ravel(rows))  # as /mdc/eigs' data comes
    assert series == {'modes': 4, 're_1': 0.0, 'im_1': 0.0, 're_2': -1.3, 'im_2': 0.5,
                      're_3': -1.3, 'im_3': -0.5, 're_4': None, 'im_4': 0.0}
    json.dumps(series, allow_nan=False)  # a Foxglove client's JSON.parse takes no NaN


def test_the_stability_summary_has_plottable_values():
    summary = live_view.stability_summary(
        1, 'unreachable', [('distance', '12.5'), ('goal_reached', 'False'), ('law', 'p'),
                           ('live', '3'), ('max_multiplier', 'nan')], 4_250_000_000)
    assert summary == {'t': 4.25, 'level': 1, 'message': 'unreachable', 'values': {
        'distance': 12.5, 'goal_reached': False, 'law': 'p', 'live': 3, 'max_multiplier': None}}
    json.dumps(summary, allow_nan=False)


def test_diagnostics_keep_the_message_layout():
    array = live_view.diagnostic_array(
        [(0, 'mdc/physics', 'ok', 'mdc', [('state_rate', '100.0')])], 1_000_000_005)
    assert array == {'header': {'stamp': {'sec': 1, 'nsec': 5}, 'frame_id': ''},
                     'status': [{'level': 0, 'name': 'mdc/physics', 'message': 'ok',
                                 'hardware_id': 'mdc',
                                 'values': [{'key': 'state_rate', 'value': '100.0'}]}]}


@pytest.mark.parametrize('dof', [1, 2])
def test_the_urdf_frames_put_every_joint_where_the_kinematics_does(dof):
    lengths = [100.0, 70.0, 40.0]
    chain = (Chain if dof == 1 else SpatialChain)(lengths)
    rng = np.random.default_rng(23)
    q = rng.uniform(-math.pi, math.pi, chain.joints)
    names = [f'joint_{i}' for i in (1, 2, 3)] if dof == 1 else [
        f'joint_{i}_{turn}' for i in (1, 2, 3) for turn in ('yaw', 'pitch')]
    joints = live_view.urdf_joints(chain_urdf(lengths, length_scale=SCALE, dof_per_module=dof))
    frames = decoded(live_view.frame_transforms(joints, dict(zip(names, q, strict=True)), 9))
    points = live_view.arm_points(chain.points(q), SCALE)
    assert np.allclose(composed(frames.transforms, 'link_3_tip'), points[-1], atol=1e-12)
    for i in (1, 2, 3):  # link i turns at the tip of link i - 1
        assert np.allclose(composed(frames.transforms, f'link_{i}'), points[i - 1], atol=1e-12)
    assert {t.timestamp.nanos for t in frames.transforms} == {9}


def test_each_channel_is_opened_with_its_schema_and_encoding():
    context = foxglove.Context()
    for spec in live_view.CHANNELS:
        channel = live_view.open_channel(spec, context)
        assert (channel.topic(), channel.schema_name(), channel.message_encoding) == (
            spec.topic, spec.schema_name, spec.encoding)
        if spec.encoding == 'json':
            schema = json.loads(channel.schema().data)
            assert (schema['title'], schema['type']) == (spec.schema_name, 'object')
            assert channel.schema().encoding == 'jsonschema'
        else:
            assert channel.schema().encoding == 'protobuf'


def test_a_port_out_of_range_or_in_use_is_refused_by_name():
    with pytest.raises(ConfigError, match=r'--foxglove must be a TCP port in 1\.\.65535, got 0'):
        check_port_free('127.0.0.1', 0, '--foxglove')
    with socket.socket() as held:
        held.bind(('127.0.0.1', 0))
        held.listen()
        port = held.getsockname()[1]
        with pytest.raises(ConfigError, match=f'cannot listen on 127.0.0.1:{port}: Address '
                                              'already in use'):
            check_port_free('127.0.0.1', port, '--foxglove')
    check_port_free('127.0.0.1', port, '--foxglove')  # free again once it is closed


@pytest.mark.parametrize('port', ['70000', '-1'])
def test_the_launcher_refuses_a_bad_port_before_it_starts_anything(port, capsys):
    assert launch_main(['--foxglove', port]) == 2
    assert f'--foxglove must be a TCP port in 1..65535, got {port}' in capsys.readouterr().err
