"""The PyBullet chain world (no ROS): convention, units, exact and motor stepping, brakes."""

import numpy as np
import pytest
from test_urdf import spatial_frames  # the spatial convention, written out

from mdc_ros.core import Chain, mdc_field, simulate
from mdc_ros.sim import ChainWorld
from mdc_ros.sim.world import MAX_LINKS

ENGINE_PRECISION = 8 * float(np.finfo(np.float32).eps)
"""Of the reach: PyBullet reports link frames in single precision (seen: up to 3 eps)."""


@pytest.fixture
def world():
    w = ChainWorld([100.0, 100.0, 100.0], initial=np.radians([-1.0, 0.0, 0.0]))
    yield w
    w.close()


@pytest.mark.parametrize('theta_deg', [[0, 0, 0], [30, 20, -10], [-90, 45, 170], [180, 0, 5]])
def test_engine_effector_matches_paper_kinematics(world, theta_deg):
    theta = np.radians(theta_deg)
    world.reset(theta)
    np.testing.assert_allclose(world.effector(), Chain([100.0] * 3).effector(theta), atol=1e-4)


def test_positive_angle_is_clockwise_seen_from_above(world):
    world.reset(np.radians([90.0, 0.0, 0.0]))
    np.testing.assert_allclose(world.effector(), [300.0, 0.0], atol=1e-4)  # +y turned to +x


def test_exact_stepping_reproduces_eq1_bit_for_bit(world):
    chain, goal = Chain([100.0] * 3), [0.0, 100.0]
    run = simulate(chain, np.radians([-1.0, 0.0, 0.0]), goal, 1.0, 0.01, record_eigs=False)
    gaps = []  # each step's engine gap, as a share of the step commanded
    for k in range(run.steps):
        command = mdc_field(chain, world.theta, goal)
        gaps.append(world.step_exact(command, 0.01) / (0.01 * np.max(np.abs(command))))
        assert np.array_equal(world.theta, run.theta[k + 1])
    assert np.array_equal(world.measured()[0], run.theta[-1])
    assert 0.0 < max(gaps) <= TRACKING[0]  # the servos alone lag: that is why we pin


def test_velocity_motors_track_a_constant_command(world):
    world.reset(np.zeros(3))
    for _ in range(100):
        world.step_velocity([0.5, -0.2, 0.1], 0.01)
    np.testing.assert_allclose(world.theta, [0.5, -0.2, 0.1], atol=2e-3)
    np.testing.assert_allclose(world.measured()[1], [0.5, -0.2, 0.1], atol=1e-3)


def test_brake_holds_a_joint(world):
    world.reset(np.zeros(3))
    world.brake([1])
    for _ in range(50):
        world.step_velocity([1.0, 1.0, 1.0], 0.01)
    assert abs(world.theta[1]) < 1e-3
    assert world.theta[0] == pytest.approx(0.5, abs=5e-3)
    world.step_exact([1.0, 1.0, 1.0], 0.01)
    assert abs(world.theta[1]) < 1e-3
    world.brake([])
    before = world.theta[1]
    world.step_exact([1.0, 1.0, 1.0], 0.01)
    assert world.theta[1] == pytest.approx(before + 0.01)


TRACKING = (0.15, 0.03, 0.01)
"""The servos' tracking figure: from rest, a constant command's step realised to within these
shares (relative error of the joint vector's step) in the first, second and third period."""


@pytest.mark.parametrize('n', [6, 24, 48])
def test_the_servos_track_a_command_within_a_period_or_two_at_every_size(n):
    commands = np.random.default_rng(n).uniform(-1.0, 1.0, n)  # rad/s, as the law commands
    with ChainWorld([100.0] * n) as world:
        errors = []
        for _ in TRACKING:
            before = world.theta.copy()
            world.step_velocity(commands, 0.01)
            errors.append(np.linalg.norm(world.theta - before - 0.01 * commands)
                          / np.linalg.norm(0.01 * commands))
    assert np.all(np.array(errors) <= TRACKING), errors
    assert errors[0] > 0.01  # a servo, not a pin: the first period lags


BRAKE_HOLD = 1e-3
"""rad: a braked planar joint keeps its angle to within this (a real brake's play), every other
joint driven at full speed."""


@pytest.mark.parametrize('n', [6, 24, 48])
def test_a_braked_joint_holds_its_angle_while_the_others_move_at_full_speed(n):
    full = 10.0  # rad/s, max_speed
    with ChainWorld([100.0] * n, initial=np.full(n, 0.2)) as world:
        held = n // 2
        world.brake([held])
        commands = np.where(np.arange(n) % 2 == 0, full, -full)
        slip = 0.0
        for k in range(200):  # 2 s, with some long periods among them (a loaded physics)
            world.step_velocity(commands, 0.035 if k % 7 == 0 else 0.01)
            slip = max(slip, abs(world.theta[held] - 0.2))
        assert slip < BRAKE_HOLD
        assert np.all(np.abs(world.measured()[1][np.arange(n) != held]) > 0.9 * full)


def test_a_brake_holds_the_angle_it_was_braked_at_not_a_later_one():
    with ChainWorld([100.0, 100.0]) as world:
        world.step_velocity([1.0, 1.0], 0.1)
        world.brake([0])
        angle = world.theta[0]
        for _ in range(20):
            world.brake([0])  # braked again: still the first angle
            world.step_velocity([1.0, 1.0], 0.01)
        assert abs(world.theta[0] - angle) < 1e-4


def test_a_saturated_servo_gives_its_torque_limit_and_no_more():
    from mdc_ros.sim.servo import Servo

    servo = Servo([0.01, 0.01], max_acceleration=10.0)
    mass = np.diag([0.01, 0.01])
    qddot, saturated = servo.accelerations(mass, np.zeros(2), np.zeros(2),
                                           np.array([5.0, 0.001]), 0.01)
    assert saturated.tolist() == [True, False]
    assert qddot[0] == pytest.approx(servo.limit[0] / (0.01 + servo.rotor[0]))  # 10 rad/s^2
    with pytest.raises(ValueError, match=r'carried inertia must be finite and > 0'):
        Servo([0.01, 0.0])
    with pytest.raises(ValueError, match=r'servo time constant must be finite and > 0'):
        Servo([0.01], time_constant=0.0)


def test_world_refuses_bad_input():
    with pytest.raises(ValueError, match='link lengths must be finite and > 0'):
        ChainWorld([100.0, -5.0])
    with pytest.raises(ValueError, match='masses'):
        ChainWorld([100.0], masses=0.0)
    with ChainWorld([100.0]) as w, pytest.raises(ValueError, match='finite'):
        w.step_velocity([np.nan], 0.01)
    with ChainWorld([100.0, 100.0]) as w:
        w.brake([0])
        for commands in ([np.nan, 0.0], 0.5, [0.5]):  # checked before the brakes, not broadcast
            with pytest.raises(ValueError, match=r'commands must be 2 finite rad/s'):
                w.step_exact(commands, 0.01)


def test_close_is_idempotent():
    w = ChainWorld([1.0, 2.0], length_scale=1.0)
    w.close()
    w.close()


def test_the_longest_chain_pybullet_moves_and_one_link_more_is_refused_by_name():
    with ChainWorld([10.0] * MAX_LINKS) as world:  # every joint is set, stepped and read
        world.reset(np.full(MAX_LINKS, 0.3))
        world.step_exact(np.full(MAX_LINKS, 0.1), 0.01)
        np.testing.assert_allclose(world.measured()[0], 0.301, atol=1e-12)
    with pytest.raises(ValueError, match=rf'at most {MAX_LINKS} links .*got {MAX_LINKS + 1}'):
        ChainWorld([10.0] * (MAX_LINKS + 1))


def test_pybullet_itself_loses_the_joints_past_max_links():
    # why MAX_LINKS is 121: the limit is pybullet's, and silent
    import pybullet
    from pybullet_utils.bullet_client import BulletClient

    n = MAX_LINKS + 1
    client = BulletClient(connection_mode=pybullet.DIRECT)
    try:
        box = client.createCollisionShape(pybullet.GEOM_BOX, halfExtents=[0.001, 0.005, 0.001])
        body = client.createMultiBody(
            0.0, -1, -1, [0, 0, 0], linkMasses=[0.1] * n, linkCollisionShapeIndices=[box] * n,
            linkVisualShapeIndices=[-1] * n, linkPositions=[[0, 0.01, 0]] * n,
            linkOrientations=[[0, 0, 0, 1]] * n, linkInertialFramePositions=[[0, 0, 0]] * n,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * n, linkParentIndices=list(range(n)),
            linkJointTypes=[pybullet.JOINT_REVOLUTE] * n, linkJointAxis=[[0, 0, 1]] * n,
        )
        for j in range(n):
            client.resetJointState(body, j, 0.3)
        angles = [client.getJointState(body, j)[0] for j in range(n)]
    finally:
        client.disconnect()
    assert angles[:MAX_LINKS] == pytest.approx([0.3] * MAX_LINKS)
    assert angles[MAX_LINKS] == 0.0


# the spatial chain: a yaw and a pitch joint per module ---------------------------------------
@pytest.fixture
def spatial():
    w = ChainWorld([100.0, 60.0, 30.0], dof_per_module=2)
    yield w
    w.close()


@pytest.mark.parametrize('n', [1, 3, 7])
def test_spatial_effector_matches_the_convention(n):
    rng = np.random.default_rng(n)
    lengths = rng.uniform(10.0, 200.0, n)
    with ChainWorld(lengths, dof_per_module=2) as world:
        assert (world.n, world.joints) == (n, 2 * n)
        for _ in range(10):
            q = rng.uniform(-2 * np.pi, 2 * np.pi, 2 * n)
            world.reset(q)
            assert np.array_equal(world.measured()[0], q)
            np.testing.assert_allclose(world.effector(), spatial_frames(lengths, q)[0][-1],
                                       rtol=0, atol=ENGINE_PRECISION * lengths.sum())


def test_spatial_arm_with_every_pitch_zero_is_the_planar_one():
    rng = np.random.default_rng(7)
    lengths = [100.0, 60.0, 30.0, 80.0]
    with ChainWorld(lengths) as planar, ChainWorld(lengths, dof_per_module=2) as world:
        for _ in range(10):
            yaw = rng.uniform(-np.pi, np.pi, 4)
            planar.reset(yaw)
            world.reset(np.ravel(np.column_stack([yaw, np.zeros(4)])))
            effector = world.effector()
            assert effector.shape == (3,) and effector[2] == 0.0
            np.testing.assert_allclose(effector[:2], planar.effector(), rtol=0,
                                       atol=ENGINE_PRECISION * 270.0)
            np.testing.assert_allclose(effector[:2], Chain(lengths).effector(yaw), rtol=0,
                                       atol=ENGINE_PRECISION * 270.0)


def test_spatial_gravity_is_off_unless_asked_for(spatial):
    def gravity(world):
        return world.client.getPhysicsEngineParameters()['gravityAccelerationZ']

    assert gravity(spatial) == 0.0  # about the pitch axes it would be a torque
    with ChainWorld([100.0]) as planar, ChainWorld([100.0], gravity=3.0,
                                                    dof_per_module=2) as asked:
        assert gravity(planar) == -9.81 and gravity(asked) == -3.0


def test_spatial_exact_stepping_pins_to_eq1(spatial):
    rng = np.random.default_rng(3)
    q = rng.uniform(-1.0, 1.0, 6)
    spatial.reset(q)
    gaps = []
    for _ in range(20):
        commands = rng.uniform(-1.0, 1.0, 6)
        gaps.append(spatial.step_exact(commands, 0.01))
        q = q + 0.01 * commands
        assert np.array_equal(spatial.theta, q)
        assert np.array_equal(spatial.measured()[0], q)
    assert 0.0 < max(gaps) <= TRACKING[0]  # what the servos alone would have lagged


def test_spatial_velocity_motors_track_a_constant_command(spatial):
    commands = [0.5, -0.2, 0.1, 0.3, -0.4, 0.2]
    for _ in range(100):
        spatial.step_velocity(commands, 0.01)
    np.testing.assert_allclose(spatial.theta, commands, atol=2e-3)


def test_spatial_brake_holds_a_yaw_and_a_pitch_joint(spatial):
    spatial.brake([1, 4])  # pitch_1, yaw_3
    for _ in range(50):
        spatial.step_velocity(np.ones(6), 0.01)
    assert np.all(np.abs(spatial.theta[[1, 4]]) < 1e-3)
    np.testing.assert_allclose(spatial.theta[[0, 2, 3, 5]], 0.5, atol=5e-3)
    before = spatial.theta.copy()
    spatial.step_exact(np.ones(6), 0.01)
    assert np.array_equal(spatial.theta[[1, 4]], before[[1, 4]])
    np.testing.assert_array_equal(spatial.theta[[0, 2, 3, 5]], before[[0, 2, 3, 5]] + 0.01)
    spatial.brake([])
    spatial.step_exact(np.ones(6), 0.01)
    np.testing.assert_array_equal(spatial.theta[[1, 4]], before[[1, 4]] + 0.01)


@pytest.mark.parametrize('call, message', [
    (lambda w: w.reset(np.zeros(3)), r'theta must have shape \(6,\), got shape \(3,\)'),
    (lambda w: w.reset(np.zeros((2, 6))), r'theta must have shape \(6,\), got shape \(2, 6\)'),
    (lambda w: w.reset([0.0, 0.0, np.nan, 0.0, 0.0, 0.0]), r'theta must be finite'),
    (lambda w: w.reset(['a'] * 6), r'theta must be numeric'),
    (lambda w: w.step_exact(np.zeros(3), 0.01), r'commands must be 6 finite rad/s'),
    (lambda w: w.step_exact(0.1, 0.01), r'commands must be 6 finite rad/s, got 0.1'),
    (lambda w: w.step_velocity([0.0] * 5 + [np.inf], 0.01), r'commands must be 6 finite'),
])
def test_spatial_world_refuses_bad_joint_vectors(spatial, call, message):
    with pytest.raises(ValueError, match=message):
        call(spatial)


def test_spatial_world_refuses_bad_initial_angles_and_joint_counts():
    with pytest.raises(ValueError, match=r'theta must have shape \(4,\)'):
        ChainWorld([100.0, 100.0], initial=[0.0, 0.0], dof_per_module=2)
    with pytest.raises(ValueError, match=r'dof_per_module must be 1 .* got 3'):
        ChainWorld([100.0], dof_per_module=3)


def test_the_longest_spatial_chain_pybullet_moves_and_one_module_more_is_refused_by_name():
    modules = MAX_LINKS // 2  # 60: a gimbal and a link each
    with ChainWorld([10.0] * modules, dof_per_module=2) as world:
        world.reset(np.full(2 * modules, 0.3))
        world.step_exact(np.full(2 * modules, 0.1), 0.01)
        np.testing.assert_allclose(world.measured()[0], 0.301, atol=1e-12)
    message = rf'at most {MAX_LINKS} links .*got {2 * modules + 2} \({modules + 1} modules of 2'
    with pytest.raises(ValueError, match=message):
        ChainWorld([10.0] * (modules + 1), dof_per_module=2)
