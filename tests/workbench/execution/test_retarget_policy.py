"""The retarget policy: a demonstrated scoop retargeted to a bowl elsewhere (workbench.planning.retarget), the
demonstrations read through an LSTM checkpoint's provenance, the planner as the fallback, and one real run.

The "demonstration" here is a planned scoop at s1 sampled at 10 Hz: a shape with a known path, so the
retargeted path has a known answer (the demonstrated one plus the bowl's offset).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from planners import JointLimits
from workbench.errors import UserError
from workbench.execution.retarget_policy import RetargetPolicy, choose_demonstration, load_demonstrations
from workbench.planning.collision import check_trajectory
from workbench.planning.ik import IKConfig, rotation_angle
from workbench.planning.retarget import (
    SLOWDOWN,
    Demonstration,
    peak_acceleration,
    plan_retargeted,
    retarget_poses,
    scoop_end,
    scoop_entry,
    solve_scoop,
    time_demonstrated,
)
from workbench.planning.scoop import ScoopPlanner, ScoopPlanningError
from workbench.sim.arm import READY_Q
from workbench.sim.geometry import BOWLS
from workbench.sim.layout import NAMED_POSITIONS

S1 = np.array(NAMED_POSITIONS["s1"])
RATE_HZ = 10.0


@pytest.fixture(scope="module")
def planned_demo():
    """(a Demonstration of a planned scoop at s1 in the yellow bowl, the sample index where its transit ends)."""
    planner = ScoopPlanner(bowl="yellow", bowl_xy=tuple(S1))
    try:
        plan = planner.plan(READY_Q)
    finally:
        planner.close()
    traj = plan.trajectory
    t = np.arange(0.0, traj.duration + 1e-9, 1.0 / RATE_HZ)
    joints = traj.sample(t)
    transit_end = plan.phases[0][2]
    demo = Demonstration("planned.h5:demo_0", "yellow", "high", tuple(S1), 20, True, joints, RATE_HZ)
    return demo, int(round(traj.t[transit_end] * RATE_HZ))


@pytest.fixture()
def planner_at():
    made = []

    def make(xy):
        made.append(ScoopPlanner(bowl="yellow", bowl_xy=tuple(xy)))
        return made[-1]

    yield make
    for p in made:
        p.close()


def test_retarget_poses_moves_the_path_rigidly_with_the_bowl():
    rng = np.random.default_rng(0)
    poses = np.tile(np.eye(4), (5, 1, 1))
    poses[:, :3, 3] = rng.uniform(0.3, 0.6, (5, 3))
    offset = np.array([0.04, -0.03])
    moved = retarget_poses(poses, S1, S1 + offset)
    assert np.allclose(moved[:, :3, 3], poses[:, :3, 3] + [*offset, 0.0])
    assert np.allclose(moved[:, :3, :3], poses[:, :3, :3])
    turned = retarget_poses(poses, S1, S1 + offset, yaw=math.radians(30))
    radius = np.hypot(*(poses[:, :2, 3] - S1).T)
    assert np.allclose(np.hypot(*(turned[:, :2, 3] - (S1 + offset)).T), radius)  # same distance from the axis
    assert np.allclose(turned[:, 2, 3], poses[:, 2, 3])  # same heights
    assert all(math.isclose(rotation_angle(a, b), math.radians(30), abs_tol=1e-9)
               for a, b in zip(poses[:, :3, :3], turned[:, :3, :3], strict=True))


def test_the_scoop_starts_where_the_demonstration_pauses_above_the_bowl(planned_demo, planner_at):
    demo, transit_end = planned_demo
    planner = planner_at(S1)
    heads = np.array([planner.world.tcp_matrix(q)[:3, 3] for q in demo.joints])
    shape = BOWLS["yellow"]
    assert abs(scoop_entry(heads, S1, shape.floor + shape.depth, shape.top_radius) - transit_end) <= 1


def test_the_scoop_ends_where_the_demonstrator_stops_moving():
    moving = np.column_stack([np.linspace(0.0, 0.1, 11), np.zeros(11), np.zeros(11)])  # 10 cm/s at 10 Hz
    drift = moving[-1] + np.column_stack([np.zeros(6), np.zeros(6), 0.0005 * np.arange(1, 7)])  # 5 mm/s
    held = np.vstack([moving, drift])
    assert scoop_end(held, rate_hz=10.0) == 11  # up to sample 10, where the spoon stops; the drift is left out
    assert scoop_end(moving, rate_hz=10.0) == 11  # no hold: the whole recording
    assert scoop_end(held, rate_hz=10.0, hold_speed=0.001) == len(held)  # a stricter hold: the drift moves
    assert scoop_end(np.zeros((5, 3)), rate_hz=10.0) == 5  # never moved: nothing to cut


def test_a_scoop_shifted_by_an_offset_lands_at_the_shifted_bowl(planned_demo, planner_at):
    demo, transit_end = planned_demo
    offset = np.array([0.04, -0.03])
    planner = planner_at(S1 + offset)
    poses = np.array([planner.world.tcp_matrix(q) for q in demo.joints])
    poses = poses[transit_end:scoop_end(poses[:, :3, 3], RATE_HZ)]  # the scoop, without a closing hold
    path, lifts = solve_scoop(planner.world, planner.ik, retarget_poses(poses, S1, S1 + offset),
                              demo.joints[transit_end])
    reached = np.array([planner.world.tcp_matrix(q) for q in path])
    tol = IKConfig()
    errors = np.linalg.norm(reached[:, :3, 3] - (poses[:, :3, 3] + [*offset, 0.0]), axis=1)
    assert errors.max() <= tol.position_tol
    assert max(rotation_angle(a, b) for a, b in zip(reached[:, :3, :3], poses[:, :3, :3], strict=True)) <= tol.angle_tol
    assert not lifts.any()  # the planned shape clears the bowl: nothing to raise

    scoop = plan_retargeted(planner, demo, S1 + offset, READY_Q)
    traj = scoop.trajectory
    assert np.allclose(traj.q[0], READY_Q) and scoop.yaw == 0.0
    end = planner.world.tcp_matrix(traj.q[-1])[:3, 3]
    assert np.linalg.norm(end - (poses[-1, :3, 3] + [*offset, 0.0])) <= tol.position_tol
    # the demonstrated time law, SLOWDOWN x slower (the planned one is within the limits already)
    assert traj.duration - scoop.scoop_start_s == pytest.approx((len(poses) - 1) / RATE_HZ * SLOWDOWN, abs=0.01)
    # collision-free, within the position and velocity limits, no joint accelerating harder than the demonstration's
    hardest = max(math.pi, peak_acceleration(demo.joints[transit_end:], RATE_HZ))
    limits = replace(JointLimits.ur5(), acceleration=(hardest,) * 6)
    assert check_trajectory(traj, planner.world.is_valid, limits, tol=1e-3) == []


def test_the_demonstrated_time_law_is_kept_and_slowed_only_as_far_as_needed():
    limits = JointLimits.ur5()
    s = np.linspace(0.0, 1.0, 21)
    path = (0.5 * (10 * s**3 - 15 * s**4 + 6 * s**5))[:, None] * np.ones(6)  # 0.5 rad, minimum jerk, 21 samples
    traj = time_demonstrated(path, 10.0, limits, max_acceleration=math.pi, dt=0.01)  # 2 s: gentle
    assert traj.duration == pytest.approx(2.0, abs=1e-9) and traj.is_at_rest(1e-9)
    assert np.allclose(traj.sample(np.arange(21) / 10.0), path, atol=1e-9)  # through the demonstrated samples
    assert time_demonstrated(path, 10.0, limits, math.pi, 0.01, slowdown=1.5).duration == pytest.approx(3.0, abs=1e-9)
    fast = time_demonstrated(path, 40.0, limits, max_acceleration=math.pi, dt=0.01)  # 0.5 s: too hard for pi rad/s^2
    assert 0.5 < fast.duration <= 1.0 and fast.check_limits(limits, tol=1e-3) == []
    with pytest.raises(ScoopPlanningError, match="timing"):
        time_demonstrated(path, 100.0, limits, max_acceleration=math.pi, dt=0.01)


def test_a_bowl_out_of_reach_is_infeasible_at_every_yaw(planned_demo, planner_at):
    demo, _ = planned_demo
    with pytest.raises(ScoopPlanningError) as err:
        plan_retargeted(planner_at(S1), demo, (1.3, 0.0), READY_Q)  # beyond the arm and spoon's reach
    assert err.value.stage == "ik" and err.value.message.count("yaw ") == 7 and "unreachable" in err.value.message


class StubLearned:
    def reset(self):
        pass

    def act(self, observation):
        from workbench.execution.policy import Action

        return Action(np.asarray(observation.joint_pos), "learned")


def test_infeasible_retargeting_falls_back_to_the_planner_and_says_so(planned_demo):
    from workbench.execution.planner import PlannerPolicy
    from workbench.execution.policy import Observation
    from workbench.sim.cell import CellConfig, ScoopCell

    demo, _ = planned_demo
    misplaced = replace(demo, bowl_xy=(S1[0] - 0.6, S1[1]))  # a bowl_xy recorded wrong: its scoop is not in it
    green_only = replace(demo, bowl="green")
    with ScoopCell(CellConfig(bowl="yellow", volume="low", position="s4", seed=0)) as cell:
        observation = Observation(t=0.0, **cell.sense())
        camera = cell.camera.calibration
    for demos, reason in (([misplaced], "retargeted scoop infeasible: demonstration: "),
                          ([green_only], "no successful demonstration in the yellow bowl")):
        policy = RetargetPolicy(None, PlannerPolicy(camera), demos)
        try:
            action = policy.act(observation)
            assert action.source == "planner" and policy.planner.plan is not None
            (switch,) = policy.switches
            assert (switch.from_policy, switch.to_policy) == ("retargeted", "planner")
            assert switch.reason.startswith(reason) and policy.diagnostics()["fallback"] == switch.reason
            assert policy.diagnostics()["mode"] == "planner"
        finally:
            policy.close()
    # A protective stop during the retargeted scoop hands over too: an open-loop replay would press again.
    policy = RetargetPolicy(None, PlannerPolicy(camera), [demo])
    try:
        assert policy.act(observation).source == "retargeted"
        assert policy.act(replace(observation, t=0.1, protective_stops=1)).source == "planner"
        assert policy.switches[0].reason.startswith("protective stop during the retargeted scoop")
        assert policy.switches[0].kind == "protective_stop"
    finally:
        policy.close()
    # With learned_within, a bowl that near a demonstrated position is the learned policy's.
    policy = RetargetPolicy(StubLearned(), PlannerPolicy(camera), [replace(demo, bowl_xy=NAMED_POSITIONS["s4"])],
                         learned_within=0.02)
    try:
        assert policy.act(observation).source == "learned" and policy.diagnostics()["mode"] == "learned"
    finally:
        policy.close()
    with pytest.raises(UserError, match="needs the learned policy"):
        RetargetPolicy(None, PlannerPolicy(camera), [demo], learned_within=0.02)


def test_a_real_run_scoops_a_bowl_the_demonstration_never_saw(planned_demo):
    """One retargeted scoop in the simulator (~15 s wall): s1's scoop at s4, without any fallback."""
    from workbench.execution.loop import LoopConfig, run_episode
    from workbench.execution.planner import PlannerPolicy
    from workbench.sim.cell import CellConfig, ScoopCell

    demo, _ = planned_demo
    with ScoopCell(CellConfig(bowl="yellow", volume="high", position="s4", seed=3)) as cell:
        policy = RetargetPolicy(None, PlannerPolicy(cell.camera.calibration), [demo])
        try:
            result = run_episode(cell, policy, LoopConfig(max_seconds=13.0))
        finally:
            policy.close()
    assert result.ticks_by_policy == {"retargeted": len(result.log)} and result.switches == []
    assert result.info["mode"] == "retargeted" and result.info["retargeted"]["demonstration"] == demo.uid
    assert not result.safety["protective_stops"]
    assert result.outcome.success, result.outcome


def test_demonstrations_are_read_through_the_checkpoints_provenance(tmp_path, planned_demo):
    from learners.synthetic import disk_frames, store_episodes

    demo, _ = planned_demo
    rgb, depth = disk_frames(len(demo.joints))
    attrs = {"bowl": "yellow", "volume": "high", "position": "s1", "bowl_xy": tuple(S1), "source": "scripted",
             "success": True, "grains_scooped": 20}
    (tmp_path / "models").mkdir()
    store_episodes(tmp_path / "models" / "demos.h5", [({"rgb": rgb, "depth": depth, "joint_pos": demo.joints}, attrs)])
    # trained elsewhere: the recorded path no longer exists, the file sits beside the checkpoint
    meta = {"provenance": {"train_episodes": ["old/place/demos.h5:demo_0"], "held_out_episodes": [], "files": {}}}
    (loaded,) = load_demonstrations(meta, tmp_path / "models" / "lstm.pt")
    assert (loaded.uid, loaded.bowl, loaded.bowl_xy, loaded.grains, loaded.rate_hz) == (
        "old/place/demos.h5:demo_0", "yellow", tuple(S1), 20, 10.0)
    assert np.allclose(loaded.joints, demo.joints, atol=1e-6)
    assert choose_demonstration([loaded, replace(loaded, grains=30, success=False)], "yellow") is loaded
    assert choose_demonstration([loaded], "green") is None
    with pytest.raises(UserError, match="missing"):
        load_demonstrations(meta, tmp_path / "elsewhere" / "lstm.pt")
    with pytest.raises(UserError, match="no training episodes"):
        load_demonstrations({"provenance": {}}, tmp_path / "lstm.pt")


def test_retarget_is_a_policy_by_name_and_needs_the_lstm():
    from workbench.execution.build import POLICIES, make_policy

    assert "retarget" in POLICIES and "mixed" not in POLICIES
    with pytest.raises(UserError, match="LSTM checkpoint"):
        make_policy("retarget", camera=None)
    with pytest.raises(UserError, match="called retarget now .*use retarget"):
        make_policy("mixed", camera=None)
