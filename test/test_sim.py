"""The PyBullet chain world (no ROS): convention, units, exact and motor stepping, brakes."""

import numpy as np
import pytest

from mdc_ros.core import Chain, mdc_field, simulate
from mdc_ros.sim import ChainWorld
from mdc_ros.sim.world import MAX_LINKS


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
    gaps = []
    for k in range(run.steps):
        gaps.append(world.step_exact(mdc_field(chain, world.theta, goal), 0.01))
        assert np.array_equal(world.theta, run.theta[k + 1])
    assert np.array_equal(world.measured()[0], run.theta[-1])
    assert 0.0 < max(gaps) < 1e-3  # the motors alone would drift: that is why we pin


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


def test_world_refuses_bad_input():
    with pytest.raises(ValueError, match='link lengths must be finite and > 0'):
        ChainWorld([100.0, -5.0])
    with pytest.raises(ValueError, match='masses'):
        ChainWorld([100.0], masses=0.0)
    with ChainWorld([100.0]) as w, pytest.raises(ValueError, match='finite'):
        w.step_velocity([np.nan], 0.01)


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
