"""The planned scoop: its geometry, its failure reports, its timing, and that it scoops in the cell."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planners import JointLimits, TimeParameterizationError
from workbench.planning.collision import check_trajectory
from workbench.planning.scoop import (
    ScoopParams,
    ScoopPlanner,
    ScoopPlanningError,
    execute,
    head_rotation,
    true_barley_surface_z,
)
from workbench.sim.arm import READY_Q
from workbench.sim.layout import grid_cell_xy


@pytest.fixture(scope="module")
def planner():
    p = ScoopPlanner(bowl="yellow", bowl_xy=(0.5, 0.0))
    yield p
    p.close()


def test_plan_is_timed_checked_and_follows_the_phases(planner):
    plan = planner.plan(READY_Q, ScoopParams(), surface_z=0.045, seed=0)
    traj = plan.trajectory
    assert [name for name, _, _ in plan.phases] == ["transit", "insert", "drag", "tilt", "lift"]
    assert plan.phases[-1][2] == len(traj) - 1
    np.testing.assert_allclose(np.diff(traj.t), planner.dt, atol=1e-12)
    np.testing.assert_allclose(traj.start, READY_Q)
    assert traj.is_at_rest()
    assert check_trajectory(traj, planner.world.is_valid, JointLimits.ur5(), max_step=0.005) == []
    # the spoon ends lifted above the bowl with its cup turned towards level
    head = planner.world.tcp_matrix(traj.end)
    rim = planner.shape.floor + planner.shape.depth
    assert head[2, 3] > rim + 0.04
    assert np.hypot(head[0, 3] - 0.5, head[1, 3]) < planner.shape.top_radius
    assert head[2, 2] > math.cos(ScoopParams().pitch - ScoopParams().tilt + 0.05)


def test_drag_happens_below_the_surface_and_above_the_floor(planner):
    plan = planner.plan(READY_Q, ScoopParams(), surface_z=0.045)
    _, a, b = next(p for p in plan.phases if p[0] == "drag")
    heads = np.array([planner.world.tcp_matrix(q)[:3, 3] for q in plan.trajectory.q[a:b + 1:10]])
    assert (heads[:, 2] < 0.045).all() and (heads[:, 2] > planner.shape.floor).all()
    travel = np.linalg.norm(heads[-1, :2] - heads[0, :2])
    assert travel == pytest.approx(ScoopParams().drag_length, abs=0.004)


def _spoon_bottom_z(world, q: np.ndarray) -> float:
    """The spoon's lowest point at `q`, m: the bottom of its links' bounding boxes (slightly padded by PyBullet)."""
    world.set_q(q)
    return min(world.client.getAABB(world.slave, link)[0][2] for link in (world.tool_link, world.tcp_link))


def test_same_seed_same_plan_and_every_grid_cell_gets_a_valid_scoop(planner):
    a = planner.plan(READY_Q, ScoopParams(), surface_z=0.04, seed=3)
    b = planner.plan(READY_Q, ScoopParams(), surface_z=0.04, seed=3)
    np.testing.assert_array_equal(a.trajectory.q, b.trajectory.q)
    rng = np.random.default_rng(0)
    surface, shape, world = 0.04, planner.shape, planner.world
    try:
        for i, j in [(0, 0), (9, 9), (0, 9), (9, 0), (5, 5)]:  # the corners and the centre of the grid
            bowl = np.array(grid_cell_xy(i, j))
            planner.set_bowl(tuple(bowl))
            traj = planner.plan(READY_Q, ScoopParams().varied(rng), surface_z=surface).trajectory
            # collision-free under a dense re-check, within the UR5's position, velocity and acceleration limits
            assert check_trajectory(traj, world.is_valid, JointLimits.ur5(), max_step=0.005) == [], (i, j)
            # the spoon goes at least 1 cm into the barley, inside the bowl
            depth, k = min((_spoon_bottom_z(world, q), k) for k, q in enumerate(traj.q[::5]))
            assert depth < surface - 0.01, (i, j, depth)
            assert np.hypot(*(world.tcp_matrix(traj.q[5 * k])[:2, 3] - bowl)) < shape.top_radius, (i, j)
            # and ends at rest, lifted above the rim over the bowl
            head = world.tcp_matrix(traj.end)
            assert traj.is_at_rest() and head[2, 3] > shape.floor + shape.depth + 0.04, (i, j)
            assert np.hypot(*(head[:2, 3] - bowl)) < shape.top_radius, (i, j)
    finally:
        planner.set_bowl((0.5, 0.0))


def test_unreachable_bowl_is_an_ik_failure_not_a_crash(planner):
    with pytest.raises(ScoopPlanningError) as err:
        planner.plan(READY_Q, ScoopParams(), surface_z=0.04, bowl_xy=(1.1, 0.0))
    planner.set_bowl((0.5, 0.0))
    assert err.value.stage == "ik" and "unreachable" in str(err.value)


def test_colliding_start_is_reported(planner):
    down = READY_Q.copy()
    down[1] = -0.6
    with pytest.raises(ScoopPlanningError) as err:
        planner.plan(down, ScoopParams(), surface_z=0.04)
    assert err.value.stage == "collision" and "table" in str(err.value)


def test_no_timing_is_a_timing_failure_and_a_bug_propagates(planner, monkeypatch):
    import workbench.planning.scoop as scoop

    def no_timing(*args, **kwargs):
        raise TimeParameterizationError("TOPP-RA found no feasible timing for a 12-knot path")

    monkeypatch.setattr(scoop, "time_parameterize", no_timing)
    with pytest.raises(ScoopPlanningError) as err:
        planner.plan(READY_Q, ScoopParams(), surface_z=0.045, seed=0)
    assert err.value.stage == "timing" and "no feasible timing" in str(err.value)

    def bug(*args, **kwargs):
        raise TypeError("time_parameterize() got an unexpected keyword argument")

    monkeypatch.setattr(scoop, "time_parameterize", bug)
    with pytest.raises(TypeError, match="unexpected keyword"):  # not a domain outcome: the README's "a bug"
        planner.plan(READY_Q, ScoopParams(), surface_z=0.045, seed=0)


def test_params_are_validated_with_a_fix():
    with pytest.raises(ValueError, match="depth=0.2 is outside"):
        ScoopParams(depth=0.2)
    with pytest.raises(ValueError, match="positive speed"):
        ScoopParams(drag_speed=0.0)
    varied = ScoopParams().varied(np.random.default_rng(1))
    assert varied != ScoopParams() and varied.depth > 0


def test_head_rotation_is_a_rotation():
    R = head_rotation(np.array([0.0, 1.0]), 0.7, 0.2)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_planned_scoop_in_the_cell_scoops_grains(cell_factory):
    from workbench.sim.outcome import scoop_outcome

    cell = cell_factory(bowl="yellow", volume="high", grid_cell=(3, 6), seed=2)
    planner = ScoopPlanner(bowl="yellow", bowl_xy=cell.bowl_xy, dt=cell.config.physics.time_step)
    try:
        surface = true_barley_surface_z(cell.grain_positions(), cell.bowl_xy, "yellow")
        plan = planner.plan(cell.slave.get_q(), ScoopParams(), surface_z=surface)
        tracking = execute(cell, plan.trajectory)
    finally:
        planner.close()
    assert tracking < 0.05  # rad: the position controller follows the timed trajectory
    outcome = scoop_outcome(cell)
    assert outcome.success, outcome
    assert outcome.in_spoon >= 5 and outcome.spilled <= 5
