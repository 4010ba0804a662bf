"""The chain's URDF (no ROS): read back by an independent parser (yourdfpy), it is the core's
chain; the mdc-urdf command writes it; the PyBullet world is loaded from it."""

import io
import re
import subprocess
import sys

import numpy as np
import pytest
import yourdfpy
from hypothesis import given, settings
from hypothesis import strategies as st

from mdc_ros.core import Chain
from mdc_ros.launch.urdf_cli import main
from mdc_ros.protocol.neighbour import frame_before
from mdc_ros.sim import ChainWorld
from mdc_ros.sim.servo import GEARING
from mdc_ros.urdf import GIMBAL_SHARE, WIDTH_SHARE, carried_inertia, chain_urdf, joint_names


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


def spatial_frames(lengths, q):
    """The spatial chain's convention written out: with ``R_0 = I``, module i's frame is
    ``R_i = R_{i-1} Rz(-yaw_i) Rx(pitch_i)`` and its tip ``p_i = p_{i-1} + l_i R_i y``, ``q =
    [yaw_1, pitch_1, ..]``. Returns the points ``p_0`` (the base) .. ``p_n`` (the effector),
    (n+1, 3), and the rotations ``R_1`` .. ``R_n``, (n, 3, 3)."""
    def rz(angle):
        c, s = np.cos(angle), np.sin(angle)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def rx(angle):
        c, s = np.cos(angle), np.sin(angle)
        return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])

    q = np.asarray(q, dtype=float)
    rotation, points, rotations = np.eye(3), [np.zeros(3)], []
    for length, yaw, pitch in zip(lengths, q[0::2], q[1::2], strict=True):
        rotation = rotation @ rz(-yaw) @ rx(pitch)
        rotations.append(rotation)
        points.append(points[-1] + length * rotation @ [0.0, 1.0, 0.0])
    return np.array(points), np.array(rotations)


def test_straight_arm_along_plus_y_and_positive_angles_clockwise_seen_from_above():
    robot = parse(chain_urdf([1.0, 2.0, 3.0], length_scale=1.0))
    np.testing.assert_allclose(frame_points(robot, 3, np.zeros(3), 1.0),
                               [[0, 0], [0, 1], [0, 3], [0, 6]], atol=1e-12)
    np.testing.assert_allclose(frame_points(robot, 3, [np.pi / 2, 0.0, 0.0], 1.0),
                               [[0, 0], [1, 0], [3, 0], [6, 0]], atol=1e-12)  # +y turned to +x


def test_spatial_convention_yaw_clockwise_from_above_and_pitch_lifts_to_plus_z():
    robot = parse(chain_urdf([1.0, 2.0], length_scale=1.0, dof_per_module=2))
    for q, effector in (([0.0, 0.0, 0.0, 0.0], [0, 3, 0]),
                        ([np.pi / 2, 0.0, 0.0, 0.0], [3, 0, 0]),  # +y turned to +x
                        ([0.0, np.pi / 2, 0.0, 0.0], [0, 0, 3]),  # lifted to +z
                        ([0.0, 0.0, 0.0, -np.pi / 2], [0, 1, -2]),
                        # link 1 up; yaw 2 is about link 1's local -z, now world +x
                        ([np.pi / 2, np.pi / 2, np.pi / 2, 0.0], [0, -2, 1])):
        robot.update_cfg(np.array(q))
        np.testing.assert_allclose(robot.get_transform('link_2_tip', 'base_link')[:3, 3],
                                   effector, atol=1e-12)
        np.testing.assert_allclose(spatial_frames([1.0, 2.0], q)[0][-1], effector, atol=1e-12)


# yourdfpy's scene graph (trimesh) stores a joint transform within 1e-8 of the identity as the
# identity, so angles of 0 < |q| < 1e-6 would test trimesh, not the URDF
angles = st.floats(-4 * np.pi, 4 * np.pi).filter(lambda a: a == 0.0 or abs(a) >= 1e-6)
chains = st.integers(1, 12).flatmap(lambda n: st.tuples(
    st.lists(st.floats(1e-2, 1e3), min_size=n, max_size=n),
    st.lists(angles, min_size=n, max_size=n),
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


spatial_chains = st.integers(1, 12).flatmap(lambda n: st.tuples(
    st.lists(st.floats(1e-2, 1e3), min_size=n, max_size=n),
    st.lists(angles, min_size=2 * n, max_size=2 * n),
    st.sampled_from([0.001, 0.01, 1.0]),
))


@settings(max_examples=60, deadline=None)
@given(spatial_chains)
def test_parsed_spatial_urdf_kinematics_equal_the_convention(case):
    lengths, q, scale = case
    n, reach = len(lengths), float(np.sum(lengths))
    robot = parse(chain_urdf(lengths, length_scale=scale, dof_per_module=2))
    assert robot.actuated_joint_names == joint_names(n, 2)
    robot.update_cfg(q)
    points, rotations = spatial_frames(lengths, q)
    for i in range(1, n + 1):
        for frame, point in ((f'link_{i}_gimbal', points[i - 1]), (f'link_{i}', points[i - 1]),
                             (f'link_{i}_tip', points[i])):
            transform = robot.get_transform(frame, 'base_link')
            np.testing.assert_allclose(transform[:3, 3] / scale, point, rtol=1e-9,
                                       atol=1e-9 * reach)
            if frame != f'link_{i}_gimbal':  # the gimbal has yawed, not yet pitched
                np.testing.assert_allclose(transform[:3, :3], rotations[i - 1], atol=1e-9)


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


def test_spatial_joints_links_and_frames_are_the_chain():
    lengths = [100.0, 50.0, 25.0, 80.0]
    robot = parse(chain_urdf(lengths, 0.2, 0.001, max_joint_speed=3.5, max_joint_force=7.0,
                             dof_per_module=2))
    assert robot.validate()
    joints = {j.name: j for j in robot.robot.joints}
    moving = [j for j in robot.robot.joints if j.type != 'fixed']
    assert [j.name for j in moving] == joint_names(4, 2) == robot.actuated_joint_names
    assert joint_names(4, 2)[:4] == ['joint_1_yaw', 'joint_1_pitch', 'joint_2_yaw',
                                     'joint_2_pitch']
    for i in range(1, 5):
        yaw, pitch = joints[f'joint_{i}_yaw'], joints[f'joint_{i}_pitch']
        parent = 'base_link' if i == 1 else f'link_{i - 1}'
        assert (yaw.parent, yaw.child) == (parent, f'link_{i}_gimbal')
        assert (pitch.parent, pitch.child) == (f'link_{i}_gimbal', f'link_{i}')
        np.testing.assert_array_equal(yaw.axis, [0.0, 0.0, -1.0])  # the planar joint's
        np.testing.assert_array_equal(pitch.axis, [1.0, 0.0, 0.0])
        before = 0.0 if i == 1 else lengths[i - 2] * 0.001
        np.testing.assert_array_equal(yaw.origin, _translation(0.0, before))
        np.testing.assert_array_equal(pitch.origin, np.eye(4))
        for joint in (yaw, pitch):
            assert joint.type == 'continuous'
            assert (joint.limit.effort, joint.limit.velocity) == (7.0, 3.5)
            assert joint.limit.lower is None and joint.limit.upper is None
            assert float(joint.dynamics.damping) == float(joint.dynamics.friction) == 0.0
        tip = joints[f'link_{i}_tip_joint']
        assert (tip.type, tip.parent, tip.child) == ('fixed', f'link_{i}', f'link_{i}_tip')
        np.testing.assert_array_equal(tip.origin, _translation(0.0, lengths[i - 1] * 0.001))
    assert len(robot.link_map) == 1 + 3 * 4  # base, and per module a gimbal, a link, a tip
    for index in range(1, 5):
        assert frame_before(index) in robot.link_map


def test_spatial_links_are_the_planar_ones_and_the_gimbals_weigh_a_small_share():
    lengths, masses = [100.0, 50.0, 20.0], [0.1, 0.2, 0.3]
    planar, spatial = parse(chain_urdf(lengths, masses)), parse(
        chain_urdf(lengths, masses, dof_per_module=2))
    width = 2 * WIDTH_SHARE * 0.020
    for i, mass in enumerate(masses, start=1):
        link, same = spatial.link_map[f'link_{i}'], planar.link_map[f'link_{i}']
        assert link.inertial.mass == mass  # the link masses as given
        np.testing.assert_array_equal(link.inertial.inertia, same.inertial.inertia)
        for shape, planar_shape in ((link.visuals[0], same.visuals[0]),
                                    (link.collisions[0], same.collisions[0])):
            np.testing.assert_array_equal(shape.geometry.box.size, planar_shape.geometry.box.size)
            np.testing.assert_array_equal(shape.origin, planar_shape.origin)
        gimbal = spatial.link_map[f'link_{i}_gimbal']
        assert not gimbal.visuals and not gimbal.collisions
        assert gimbal.inertial.mass == pytest.approx(GIMBAL_SHARE * mass)
        np.testing.assert_array_equal(gimbal.inertial.origin, np.eye(4))  # at the joints
        cube = GIMBAL_SHARE * mass * width**2 / 6  # a uniform cube as wide as the links
        np.testing.assert_allclose(gimbal.inertial.inertia, cube * np.eye(3), rtol=1e-12)
    total = sum(link.inertial.mass for link in spatial.link_map.values() if link.inertial)
    assert total == pytest.approx((1 + GIMBAL_SHARE) * sum(masses))


def test_the_planar_urdf_is_unchanged_by_the_spatial_option():
    for lengths in ([100.0] * 3, [100.0, 50.0, 25.0, 80.0]):
        planar = chain_urdf(lengths, 0.2)
        assert chain_urdf(lengths, 0.2, dof_per_module=1) == planar
        assert 'gimbal' not in planar and 'yaw' not in planar and 'pitch' not in planar
    assert joint_names(3, 1) == joint_names(3) == ['joint_1', 'joint_2', 'joint_3']


@pytest.mark.parametrize('dof', [0, 3, -1, 2.5, '2', True, None])
def test_other_joint_counts_per_module_are_refused_by_value(dof):
    message = rf'dof_per_module must be 1 .* or 2 .*, got {re.escape(repr(dof))}'
    with pytest.raises(ValueError, match=message):
        joint_names(3, dof)
    with pytest.raises(ValueError, match=message):
        chain_urdf([1.0], dof_per_module=dof)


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
    ({'lengths': [1.0, 2.0], 'max_joint_force': [1.0, 2.0, 3.0]},
     r'max_joint_force must be finite and > 0 N m, one value or 2, got \[1.0, 2.0, 3.0\]'),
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


def test_the_command_writes_the_spatial_chain(capsys):
    assert main(['--modules', '3', '--dof-per-module', '2']) == 0
    robot = parse(capsys.readouterr().out)
    continuous = [j.name for j in robot.robot.joints if j.type == 'continuous']
    assert continuous == joint_names(3, 2) == robot.actuated_joint_names  # 2n of them
    assert main(['--modules', '3', '--dof-per-module', '1']) == 0
    assert capsys.readouterr().out == chain_urdf([100.0] * 3)
    with pytest.raises(SystemExit) as refused:
        main(['--dof-per-module', '3'])
    assert refused.value.code == 2
    assert '--dof-per-module: invalid choice: 3' in capsys.readouterr().err


def test_the_command_reads_a_ros_params_file(tmp_path):
    params = tmp_path / 'run.yaml'
    params.write_text('/**:\n  ros__parameters:\n    n_modules: 2\n    lengths: [30.0, 20.0]\n'
                      '/mdc/physics:\n  ros__parameters:\n    link_mass: 0.5\n'
                      '    max_joint_speed: 2.0\n')
    done = subprocess.run(
        [sys.executable, '-m', 'mdc_ros.launch.urdf_cli', '--params-file', str(params),
         '--length-scale', '0.01'], capture_output=True, text=True, timeout=60, check=False,
    )
    assert done.returncode == 0, done.stderr
    robot = parse(done.stdout)
    assert robot.actuated_joint_names == joint_names(2)
    assert robot.link_map['link_2'].inertial.mass == 0.5
    assert robot.joint_map['joint_1'].limit.velocity == 2.0
    np.testing.assert_allclose(robot.get_transform('link_2_tip', 'base_link')[1, 3], 0.5)
    refused = subprocess.run(
        [sys.executable, '-m', 'mdc_ros.launch.urdf_cli', '--params-file', str(params),
         '--modules', '3', '--lengths', '10', '20'],
        capture_output=True, text=True, timeout=60, check=False,
    )
    assert refused.returncode == 2
    assert 'lengths must have n_modules = 3 entries' in refused.stderr


def test_the_world_is_loaded_from_the_urdf():
    lengths, masses = [100.0, 60.0, 30.0, 10.0], [0.1, 0.2, 0.3, 0.4]
    chain = Chain(lengths)
    with ChainWorld(lengths, masses, max_acceleration=400.0, max_speed=2.5) as world:
        efforts = world.servo.limit
        np.testing.assert_allclose(efforts, 400.0 * (1 + GEARING) * carried_inertia(lengths,
                                                                                     masses))
        assert world.urdf == chain_urdf(lengths, masses, 0.001, 2.5, efforts)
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


def test_the_spatial_world_is_loaded_from_the_urdf():
    lengths, masses = [100.0, 60.0, 30.0], [0.1, 0.2, 0.3]
    with ChainWorld(lengths, masses, max_acceleration=400.0, max_speed=2.5,
                    dof_per_module=2) as world:
        assert world.urdf == chain_urdf(lengths, masses, 0.001, 2.5, world.servo.limit,
                                        dof_per_module=2)
        c, body = world.client, world.body
        info = [c.getJointInfo(body, j) for j in range(c.getNumJoints(body))]
        assert [i[1].decode() for i in info] == joint_names(3, 2)  # the gimbals stay links
        assert all(i[2] == c.JOINT_REVOLUTE for i in info)
        assert [i[13] for i in info] == [(0.0, 0.0, -1.0), (1.0, 0.0, 0.0)] * 3
        assert [i[12].decode() for i in info] == [
            name for i in range(1, 4) for name in (f'link_{i}_gimbal', f'link_{i}')]
        robot = parse(world.urdf)
        for j, joint in enumerate(info):
            mass, _, inertia = c.getDynamicsInfo(body, j)[:3]
            urdf_inertial = robot.link_map[joint[12].decode()].inertial
            assert mass == urdf_inertial.mass
            np.testing.assert_allclose(inertia, np.diag(urdf_inertial.inertia), rtol=1e-12)


def test_the_module_loads_neither_ros_nor_pybullet():
    code = ('import sys, mdc_ros.urdf; mdc_ros.urdf.chain_urdf([1.0]); '
            'bad = sorted(m for m in sys.modules if m.split(".")[0] in '
            '("rclpy", "rcl_interfaces", "rosidl_parser", "pybullet")); '
            'print(bad); sys.exit(1 if bad else 0)')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=60, check=False)
    assert done.returncode == 0, f'importing mdc_ros.urdf loads {done.stdout}{done.stderr}'


@pytest.mark.parametrize('dof', [1, 2])
def test_the_carried_inertia_is_the_engines_mass_matrix_diagonal_at_zero(dof):
    lengths, masses = [100.0, 60.0, 30.0, 10.0], [0.1, 0.2, 0.3, 0.4]
    with ChainWorld(lengths, masses, dof_per_module=dof) as world:
        engine = np.diag(world.client.calculateMassMatrix(world.body, [0.0] * world.joints))
    np.testing.assert_allclose(carried_inertia(lengths, masses, dof_per_module=dof), engine,
                               rtol=1e-10)


def test_each_joints_effort_is_what_its_servo_can_give():
    lengths = [100.0, 50.0, 20.0]
    robot = parse(chain_urdf(lengths, 0.1, 0.001, 3.0, [3.0, 2.0, 1.0]))
    assert [robot.joint_map[name].limit.effort for name in joint_names(3)] == [3.0, 2.0, 1.0]
    done = subprocess.run(
        [sys.executable, '-m', 'mdc_ros.launch.urdf_cli', '--lengths', *map(str, lengths)],
        capture_output=True, text=True, timeout=60, check=False,
    )
    assert done.returncode == 0, done.stderr
    efforts = [parse(done.stdout).joint_map[name].limit.effort for name in joint_names(3)]
    np.testing.assert_allclose(efforts, 1000.0 * (1 + GEARING) * carried_inertia(lengths),
                               rtol=1e-12)
