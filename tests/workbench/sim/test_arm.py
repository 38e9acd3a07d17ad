"""The UR5 URDF is UR's DH model; joint limits, speed cap and the wrist F/T sensor behave."""

from __future__ import annotations

import math

import numpy as np
import pybullet
import pytest
from pybullet_utils import bullet_client

from workbench.sim.arm import READY_Q, UR5Arm, dh_forward_kinematics


@pytest.fixture
def world():
    client = bullet_client.BulletClient(pybullet.DIRECT)
    client.setGravity(0, 0, -9.81)
    yield client
    client.disconnect()


def test_urdf_forward_kinematics_is_the_dh_model(world):
    arm = UR5Arm(world, "slave", (0.0, 0.0))
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(-math.pi, math.pi, 6)
        arm.reset_q(q)
        pos, quat = arm.link_pose(arm.ft_joint)  # the flange = the F/T sensor's frame
        T = dh_forward_kinematics(q)
        np.testing.assert_allclose(pos, T[:3, 3], atol=1e-5)
        R = np.array(world.getMatrixFromQuaternion(quat)).reshape(3, 3)
        np.testing.assert_allclose(R, T[:3, :3], atol=1e-5)


def test_joint_limits_and_speed_are_urs(world):
    arm = UR5Arm(world, "master", (0.0, 0.0))
    infos = [world.getJointInfo(arm.body, j) for j in arm.joint_indices]
    lower = [i[8] for i in infos]
    upper = [i[9] for i in infos]
    assert lower == pytest.approx([-2 * math.pi] * 2 + [-math.pi] + [-2 * math.pi] * 3)
    assert upper == pytest.approx([2 * math.pi] * 2 + [math.pi] + [2 * math.pi] * 3)
    assert [i[11] for i in infos] == pytest.approx([math.pi] * 6)  # 180 deg/s


def test_targets_are_clipped_to_the_joint_limits(world):
    arm = UR5Arm(world, "slave", (0.0, 0.0))
    arm.set_target(np.array([0.0, 0.0, 5.0, 0.0, 0.0, 0.0]))
    for _ in range(1000):
        world.stepSimulation()
    assert arm.get_q()[2] <= math.pi + 1e-3


def test_ft_sensor_reads_an_external_push_and_not_the_spoons_weight(world):
    arm = UR5Arm(world, "slave", (0.0, 0.0))
    arm.reset_q(READY_Q)
    for _ in range(240):
        world.stepSimulation()
    assert np.abs(arm.ft_world()[:3]).max() < 0.05  # at rest: the payload's weight is compensated
    pos, _ = arm.tcp_pose()
    for _ in range(120):
        world.applyExternalForce(arm.body, arm.tcp_link, [3.0, 0.0, 5.0], pos.tolist(), world.WORLD_FRAME)
        world.stepSimulation()
    world.applyExternalForce(arm.body, arm.tcp_link, [3.0, 0.0, 5.0], pos.tolist(), world.WORLD_FRAME)
    world.stepSimulation()
    np.testing.assert_allclose(arm.ft_world()[:3], [3.0, 0.0, 5.0], atol=0.2)


def test_unknown_role_is_rejected(world):
    with pytest.raises(ValueError, match="slave"):
        UR5Arm(world, "puppet", (0.0, 0.0))
