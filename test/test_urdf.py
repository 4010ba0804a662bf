"""The chain's URDF (no ROS): read back by an independent parser (yourdfpy), it is the core's
chain; the mdc-urdf command writes it; the PyBullet world is loaded from it."""

import io
import subprocess
import sys

import numpy as np
import pytest
import yourdfpy
from hypothesis import given, settings
from hypothesis import strategies as st

from mdc_ros.core import Chain
from mdc_ros.protocol.neighbour import frame_before
from mdc_ros.sim import ChainWorld
from mdc_ros.urdf import WIDTH_SHARE, chain_urdf, joint_names, main


def parse(text):
    """The URDF as yourdfpy reads it (no meshes to load: the links are boxes)."""
    return yourdfpy.URDF.load(io.StringIO(text), build_collision_scene_graph=False,
                              load_meshes=False)


def frame_points(robot, n, theta, scale):
    """Origins of link_1 .. link_n (the joints, joint 1 on the base) and of link_n_tip (the
    effector) from the parser's forward kinematics, chain unit, (n+1, 2): ``Chain.points``."""
    robot.update_cfg(np.asarray(theta, dtype=float))
    frames = [f'link_{i}' for i in range(1, n + 1)] + [f'link_{n}_tip']
    return np.array([robot.get_transform(f, 'base_link')[:2, 3] for f in frames]) / scale


def _translation(x, y):
    transform = np.eye(4)
    transform[:2, 3] = x, y
    return transform


def test_straight_arm_along_plus_y_and_positive_angles_clockwise_seen_from_above():
    robot = parse(chain_urdf([1.0, 2.0, 3.0], length_scale=1.0))
    np.testing.assert_allclose(frame_points(robot, 3, np.zeros(3), 1.0),
                               [[0, 0], [0, 1], [0, 3], [0, 6]], atol=1e-12)
    np.testing.assert_allclose(frame_points(robot, 3, [np.pi / 2, 0.0, 0.0], 1.0),
                               [[0, 0], [1, 0], [3, 0], [6, 0]], atol=1e-12)  # +y turned to +x


chains = st.integers(1, 12).flatmap(lambda n: st.tuples(
    st.lists(st.floats(1e-2, 1e3), min_size=n, max_size=n),
    st.lists(st.floats(-4 * np.pi, 4 * np.pi), min_size=n, max_size=n),
    st.sampled_from([0.001, 0.01, 1.0]),
))


@settings(max_examples=60, deadline=None)
@given(chains)
def test_parsed_urdf_kinematics_equal_the_core_chain(case):
    lengths, theta, scale = case
    chain = Chain(lengths)
    robot = parse(chain_urdf(lengths, length_scale=scale))
    assert robot.actuated_joint_names == joint_names(chain.n)
    points = frame_points(robot, chain.n, theta, scale)
    expected = chain.points(np.array(theta))
    np.testing.assert_allclose(points, expected, rtol=1e-9, atol=1e-9 * chain.reach)
    # every tip frame is the next joint, and the last is the effector
    for i in range(1, chain.n + 1):
        tip = robot.get_transform(f'link_{i}_tip', 'base_link')[:2, 3] / scale
        np.testing.assert_allclose(tip, expected[i], rtol=1e-9, atol=1e-9 * chain.reach)


def test_joints_links_and_frames_are_the_chain():
    lengths = [100.0, 50.0, 25.0, 80.0]
    robot = parse(chain_urdf(lengths, 0.2, 0.001, max_joint_speed=3.5, max_joint_force=7.0))
    assert robot.validate()
    joints = {j.name: j for j in robot.robot.joints}
    moving = [j for j in robot.robot.joints if j.type != 'fixed']
    assert [j.name for j in moving] == joint_names(4) == robot.actuated_joint_names
    parents = ['base_link', 'link_1', 'link_2', 'link_3']
    for i, joint in enumerate(moving, start=1):
        assert joint.type == 'continuous'  # the paper's joints turn without end
        assert joint.parent == parents[i - 1] and joint.child == f'link_{i}'
        np.testing.assert_array_equal(joint.axis, [0.0, 0.0, -1.0])
        assert (joint.limit.effort, joint.limit.velocity) == (7.0, 3.5)
        assert joint.limit.lower is None and joint.limit.upper is None
        assert float(joint.dynamics.damping) == float(joint.dynamics.friction) == 0.0
        before = 0.0 if i == 1 else lengths[i - 2] * 0.001
        np.testing.assert_array_equal(joint.origin, _translation(0.0, before))
        tip = joints[f'link_{i}_tip_joint']
        assert (tip.type, tip.parent, tip.child) == ('fixed', f'link_{i}', f'link_{i}_tip')
        np.testing.assert_array_equal(tip.origin, _translation(0.0, lengths[i - 1] * 0.001))
    assert robot.base_link == 'base_link'
    # the frames the neighbour relays are expressed in are all in the description
    for index in range(1, 5):
        assert frame_before(index) in robot.link_map


def test_links_are_boxes_with_their_mass_at_the_joint():
    lengths, masses = [100.0, 50.0, 20.0], [0.1, 0.2, 0.3]
    robot = parse(chain_urdf(lengths, masses))
    width = 2 * WIDTH_SHARE * 0.020
    materials = []
    for i, (length, mass) in enumerate(zip(lengths, masses, strict=True), start=1):
        link = robot.link_map[f'link_{i}']
        metres = length * 0.001
        (visual,), (collision,) = link.visuals, link.collisions
        for shape in (visual, collision):
            np.testing.assert_allclose(shape.geometry.box.size, [width, metres, width])
            np.testing.assert_allclose(shape.origin, _translation(0.0, metres / 2))
        materials.append(visual.material.name)
        inertial = link.inertial
        assert inertial.mass == mass
        np.testing.assert_array_equal(inertial.origin, np.eye(4))  # at the joint
        box = mass / 12 * np.array([metres**2 + width**2, 2 * width**2, metres**2 + width**2])
        np.testing.assert_allclose(inertial.inertia, np.diag(box), rtol=1e-12)
        assert robot.link_map[f'link_{i}_tip'].inertial.mass == 0.0  # a frame, no body
    assert materials[0] == materials[2] != materials[1]
    assert robot.link_map['base_link'].inertial is None


@pytest.mark.parametrize('kwargs, message', [
    ({'lengths': [100.0, -5.0]}, r'link lengths must be finite and > 0, got \[100.0, -5.0\]'),
    ({'lengths': [100.0, float('nan')]}, r'link lengths must be finite and > 0, got \[100.0, nan'),
    ({'lengths': [0.0]}, r'link lengths must be finite and > 0, got \[0.0\]'),
    ({'lengths': []}, r'n >= 1 modules, got 0 link lengths'),
    ({'lengths': ['a']}, r'link lengths must be numbers'),
    ({'lengths': [1.0], 'masses': 0.0}, r'link masses must be finite and > 0 kg'),
    ({'lengths': [1.0, 2.0], 'masses': [1.0, 2.0, 3.0]},
     r'link masses must be finite and > 0 kg, one value or 2, got \[1.0, 2.0, 3.0\]'),
    ({'lengths': [1.0], 'length_scale': float('inf')}, r'length_scale must be finite and > 0'),
    ({'lengths': [1e-300], 'length_scale': 1e-300}, r'times length_scale must be finite and > 0'),
    ({'lengths': [1.0], 'max_joint_speed': -1.0}, r'max_joint_speed must be finite and > 0 rad/s'),
    ({'lengths': [1.0], 'max_joint_force': 'strong'}, r"max_joint_force must be .* 'strong'"),
    ({'lengths': [1.0], 'name': ' '}, r'robot name must be a non-empty string'),
])
def test_bad_input_is_refused_by_name(kwargs, message):
    with pytest.raises(ValueError, match=message):
        chain_urdf(**kwargs)


def test_the_command_writes_a_file_the_parser_reads(tmp_path, capsys):
    out = tmp_path / 'chain.urdf'
    assert main(['--modules', '4', '--link-mass', '0.3', '-o', str(out)]) == 0
    robot = parse(out.read_text())
    assert robot.actuated_joint_names == joint_names(4)
    assert robot.link_map['link_4'].inertial.mass == 0.3
    np.testing.assert_allclose(robot.get_transform('link_4_tip', 'base_link')[1, 3], 0.4)
    assert main(['--lengths', '10', '-5']) == 2
    assert 'mdc-urdf: lengths' in capsys.readouterr().err


def test_the_command_reads_a_ros_params_file(tmp_path):
    params = tmp_path / 'run.yaml'
    params.write_text('/**:\n  ros__parameters:\n    n_modules: 2\n    lengths: [30.0, 20.0]\n'
                      '/mdc/physics:\n  ros__parameters:\n    link_mass: 0.5\n'
                      '    max_joint_speed: 2.0\n')
    done = subprocess.run(
        [sys.executable, '-m', 'mdc_ros.urdf', '--params-file', str(params), '--length-scale',
         '0.01'], capture_output=True, text=True, timeout=60, check=False,
    )
    assert done.returncode == 0, done.stderr
    robot = parse(done.stdout)
    assert robot.actuated_joint_names == joint_names(2)
    assert robot.link_map['link_2'].inertial.mass == 0.5
    assert robot.joint_map['joint_1'].limit.velocity == 2.0
    np.testing.assert_allclose(robot.get_transform('link_2_tip', 'base_link')[1, 3], 0.5)
    refused = subprocess.run(
        [sys.executable, '-m', 'mdc_ros.urdf', '--params-file', str(params), '--modules', '3',
         '--lengths', '10', '20'],
        capture_output=True, text=True, timeout=60, check=False,
    )
    assert refused.returncode == 2
    assert 'lengths must have n_modules = 3 entries' in refused.stderr


def test_the_world_is_loaded_from_the_urdf():
    lengths, masses = [100.0, 60.0, 30.0, 10.0], [0.1, 0.2, 0.3, 0.4]
    chain = Chain(lengths)
    with ChainWorld(lengths, masses, max_force=4.0, max_speed=2.5) as world:
        assert world.urdf == chain_urdf(lengths, masses, 0.001, 2.5, 4.0)
        c, body = world.client, world.body
        info = [c.getJointInfo(body, j) for j in range(c.getNumJoints(body))]
        assert [i[1].decode() for i in info] == joint_names(4)  # the tips merged into links
        assert all(i[2] == c.JOINT_REVOLUTE for i in info)
        assert all(i[13] == (0.0, 0.0, -1.0) for i in info)
        robot = parse(world.urdf)
        for j in range(4):
            mass, _, inertia, inertial_position = c.getDynamicsInfo(body, j)[:4]
            urdf_inertial = robot.link_map[f'link_{j + 1}'].inertial
            assert mass == urdf_inertial.mass
            np.testing.assert_allclose(inertia, np.diag(urdf_inertial.inertia), rtol=1e-12)
            assert inertial_position == (0.0, 0.0, 0.0)
        for theta in ([0.0, 0.0, 0.0, 0.0], [0.3, -1.2, 2.0, 0.5], [np.pi, 0.1, -3.0, 7.0]):
            world.reset(theta)
            np.testing.assert_allclose(world.effector(), chain.effector(np.array(theta)),
                                       atol=1e-4)
            joints = [c.getLinkState(body, j, computeForwardKinematics=True)[4][:2]
                      for j in range(4)]
            np.testing.assert_allclose(np.array(joints) / 0.001,
                                       chain.points(np.array(theta))[:4], atol=1e-4)


def test_the_module_loads_neither_ros_nor_pybullet():
    code = ('import sys, mdc_ros.urdf; mdc_ros.urdf.chain_urdf([1.0]); '
            'bad = sorted(m for m in sys.modules if m.split(".")[0] in '
            '("rclpy", "rcl_interfaces", "rosidl_parser", "pybullet")); '
            'print(bad); sys.exit(1 if bad else 0)')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=60, check=False)
    assert done.returncode == 0, f'importing mdc_ros.urdf loads {done.stdout}{done.stderr}'
