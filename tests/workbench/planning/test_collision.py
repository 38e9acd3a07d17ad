"""The planning world: what collides, what does not, and that it never touches a running simulation."""

from __future__ import annotations

import math

import numpy as np
import pybullet
import pytest
from pybullet_utils import bullet_client

from planners import JointLimits, Trajectory, time_parameterize
from workbench.planning.collision import CollisionWorld, PlanningScene, check_trajectory
from workbench.planning.ik import IKConfig, SpoonIK
from workbench.sim.arm import READY_Q
from workbench.sim.assets import asset_path

BOWL_XY = (0.5, 0.0)


def head_rotation(pitch: float, drag=(0.0, 1.0)) -> np.ndarray:
    """Spoon head axes (columns x, y, z): x along the drag tipped down by `pitch`, z the cup opening."""
    d = np.array([drag[0], drag[1], 0.0])
    up = np.array([0.0, 0.0, 1.0])
    x = math.cos(pitch) * d - math.sin(pitch) * up
    z = math.sin(pitch) * d + math.cos(pitch) * up
    return np.stack([x, np.cross(z, x), z], axis=1)


@pytest.fixture(scope="module")
def world():
    w = CollisionWorld(PlanningScene(bowl="yellow", bowl_xy=BOWL_XY))
    yield w
    w.close()


@pytest.fixture(scope="module")
def ik(world):
    return SpoonIK(world)


def spoon_at(ik, z: float, y: float = 0.0, pitch: float = math.radians(30)) -> np.ndarray:
    above = ik.solve(np.array([BOWL_XY[0], y, 0.15]), head_rotation(pitch), READY_Q)
    sol = ik.solve(np.array([BOWL_XY[0], y, z]), head_rotation(pitch), above.q)
    assert sol.success, (sol.position_error, sol.angle_error)
    return sol.q


def test_ready_pose_is_free_and_only_reference_overlaps_are_excluded(world):
    assert world.is_valid(READY_Q)
    assert world.collisions(READY_Q) == []
    excluded = {frozenset(p) for p in world.excluded}
    # the simplified cylinders overlap around these joints in every pose; nothing else is excluded
    assert frozenset({"shoulder_lift_link", "base_link"}) in excluded
    assert all("bowl" not in p and "master" not in "".join(p) for p in world.excluded)
    assert len(world.excluded) <= 5


def test_self_collision_spoon_and_obstacles_are_detected(world):
    folded = READY_Q.copy()
    folded[2] = 3.1  # elbow folded all the way: forearm into the upper arm
    assert not world.is_valid(folded)
    assert world.collisions(folded)
    down = READY_Q.copy()
    down[1] = -0.6  # shoulder down: the arm and spoon go through the table
    assert any("table" in c for c in world.collisions(down))


def test_spoon_may_enter_the_bowl_but_not_its_floor_or_walls(world, ik):
    assert world.is_valid(spoon_at(ik, 0.035))  # cup in the bowl's interior, in the barley
    assert world.collisions(spoon_at(ik, 0.022)) == ["tool_link-bowl"]  # the cup's tip in the floor
    assert "tool_link-bowl" in world.collisions(spoon_at(ik, 0.035, y=0.03))  # into the far wall


def test_moving_the_bowl_moves_its_collision_shape(world, ik):
    q = spoon_at(ik, 0.035)
    try:
        world.set_bowl((BOWL_XY[0], 0.3))
        assert world.is_valid(spoon_at(ik, 0.022))  # nothing under the spoon now
        world.set_bowl((BOWL_XY[0], 0.0))
        assert world.is_valid(q)
        assert not world.is_valid(spoon_at(ik, 0.022))
    finally:
        world.set_bowl(BOWL_XY)


def test_master_arm_is_an_obstacle(world):
    reach = READY_Q.copy()
    reach[:3] = (math.pi / 2, -0.8, 0.3)  # slave turned towards -y, its spoon in the master's upper arm
    assert world.collisions(reach) == ["tool_link-master:2"]
    away = READY_Q.copy()
    away[0] = 0.0  # the master turned away (its arm along -x)
    world.set_master_q(away)
    try:
        assert world.is_valid(reach)
    finally:
        world.set_master_q(READY_Q)


def test_planning_world_does_not_disturb_another_simulation(world):
    sim = bullet_client.BulletClient(pybullet.DIRECT)
    try:
        body = sim.loadURDF(asset_path("ur5_slave.urdf"), useFixedBase=True)
        for j in range(6):
            sim.resetJointState(body, j, float(READY_Q[j]))
        before = [s[0] for s in sim.getJointStates(body, list(range(6)))]
        for q in np.random.default_rng(0).uniform(-3, 3, size=(20, 6)):
            world.is_valid(q)
        after = [s[0] for s in sim.getJointStates(body, list(range(6)))]
        assert before == after
    finally:
        sim.disconnect()


def test_matches_brute_force_closest_points(world):
    """performCollisionDetection + filters gives the same verdict as getClosestPoints over every pair."""
    c = world.client
    excluded = set()
    for a, b in world.excluded:
        excluded |= {(a, b), (b, a)}
    names = world._link_names
    links = list(names)

    def adjacent(i, j):
        parent = {j: c.getJointInfo(world.slave, j)[16] for j in range(c.getNumJoints(world.slave))}
        return parent.get(i) == j or parent.get(j) == i

    def brute(q) -> bool:
        world.set_q(q)
        for i in links:
            for j in links:
                if (i < j and not adjacent(i, j) and (names[i], names[j]) not in excluded
                        and any(p[8] < 0 for p in c.getClosestPoints(world.slave, world.slave, 0.0, i, j))):
                    return False
        for body, label in ((world.table, "table"), (world.bowl, "bowl"), (world.master, "master")):
            for i in links:
                pts = [p for p in c.getClosestPoints(world.slave, body, 0.0, i) if p[8] < 0]
                if label == "table":
                    pts = [p for p in pts if (names[i], "table") not in excluded]
                if pts:
                    return False
        return True

    rng = np.random.default_rng(1)
    qs = np.concatenate([READY_Q + rng.normal(0, 0.6, size=(60, 6)), rng.uniform(-3, 3, size=(60, 6))])
    verdicts = [(world.is_valid(q), brute(q)) for q in qs]
    agree = sum(a == b for a, b in verdicts)
    assert agree >= len(qs) - 2, verdicts  # touching contacts (distance ~0) may differ by rounding
    assert any(a for a, _ in verdicts) and not all(a for a, _ in verdicts)


def test_ik_reaches_poses_within_tolerance(world, ik):
    target = world.tcp_matrix(READY_Q + np.array([0.2, 0.1, -0.1, 0.1, 0.2, -0.3]))
    sol = ik.solve(target[:3, 3], target[:3, :3], READY_Q)
    assert sol.success
    assert sol.position_error < 0.002 and sol.angle_error < math.radians(2)
    got = world.tcp_matrix(sol.q)
    assert np.linalg.norm(got[:3, 3] - target[:3, 3]) < 0.002


def test_ik_reports_unreachable_targets(world, ik):
    sol = ik.solve(np.array([1.5, 0.0, 0.3]), head_rotation(0.3), READY_Q)
    assert not sol.success and sol.position_error > 0.1
    with pytest.raises(ValueError, match="positive"):
        IKConfig(position_tol=0)


def test_check_trajectory_finds_limit_and_collision_problems(world):
    limits = JointLimits.ur5()
    free = time_parameterize(np.stack([READY_Q, READY_Q + [0.3, 0, 0, 0, 0, 0]]), limits, dt=0.01)
    assert check_trajectory(free, world.is_valid, limits) == []
    fast = Trajectory(free.t, free.q, free.qd * 10, free.qdd)
    assert any("velocity" in p for p in check_trajectory(fast, world.is_valid, limits))
    down = READY_Q.copy()
    down[1] = -0.6
    crash = time_parameterize(np.stack([READY_Q, down]), limits, dt=0.01)
    assert any("collision" in p for p in check_trajectory(crash, world.is_valid, limits))
