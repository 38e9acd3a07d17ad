"""Joint-space planning around plain-numpy obstacles: exact paths, clear failures, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from planners import JointLimits, PlanningError, densify, is_path_valid, path_length, plan_joint_path
from planners.joint_planner import PLANNER_NAMES

LIMITS = JointLimits.ur5()
CENTRE = np.zeros(6)
HALF = np.array([0.6, 0.6, 0.6, 0.6, 0.6, 0.6])


def outside_box(q: np.ndarray) -> bool:
    """Valid unless q lies in the joint-space box CENTRE +- HALF."""
    return not bool(np.all(np.abs(np.asarray(q) - CENTRE) < HALF))


START = np.array([-1.0, 0, 0, 0, 0, 0])
GOAL = np.array([1.0, 0, 0, 0, 0, 0])


def test_plans_around_a_box_with_an_exact_valid_path():
    assert not is_path_valid(np.stack([START, GOAL]), outside_box, 0.01)  # the straight line is blocked
    result = plan_joint_path(START, GOAL, outside_box, LIMITS, timeout=2.0, seed=1, max_step=0.005)
    assert result.success, result.reason
    assert result.reason == ""
    path = result.path
    np.testing.assert_allclose(path[0], START)
    np.testing.assert_allclose(path[-1], GOAL)
    dense = densify(path, 0.005)
    assert all(outside_box(q) for q in dense)
    assert all(LIMITS.contains(q) for q in dense)
    assert result.length >= 2.0 and result.validity_checks > 0


def test_direct_segment_is_returned_when_free():
    result = plan_joint_path(START + [0, 0, 0, 0, 0, 1.0], GOAL + [0, 0, 0, 0, 0, 1.0], outside_box, LIMITS)
    assert result.success and result.planner == "direct"
    assert result.path.shape == (2, 6)


def test_goal_inside_the_obstacle_fails_clearly():
    result = plan_joint_path(START, CENTRE, outside_box, LIMITS, timeout=0.2)
    assert not result.success and result.path is None
    assert result.reason == "goal invalid"
    with pytest.raises(PlanningError, match="goal invalid"):
        result.unwrap()


def test_start_invalid_and_outside_limits():
    assert plan_joint_path(CENTRE, GOAL, outside_box, LIMITS).reason == "start invalid"
    far = GOAL.copy()
    far[2] = 4.0  # the elbow is limited to +-pi
    assert plan_joint_path(START, far, outside_box, LIMITS).reason == "goal outside joint limits"


def test_enclosed_goal_gives_no_path_even_if_planner_finds_an_approximate_one():
    goal = np.array([2.0, 0, 0, 0, 0, 0])

    def shell(q: np.ndarray) -> bool:
        d = np.abs(np.asarray(q) - goal).max()
        return not 0.3 < d < 0.5  # a closed shell around the goal

    result = plan_joint_path(START, goal, shell, LIMITS, timeout=0.3, seed=0)
    assert not result.success and result.path is None
    assert result.reason == "no exact solution in 0.3s"


@pytest.mark.parametrize("name", ["RRTConnect", "PRM", "LBKPIECE1"])
def test_planners_by_name(name):
    result = plan_joint_path(START, GOAL, outside_box, LIMITS, planner=name, timeout=3.0, seed=2, max_step=0.01)
    assert result.success, f"{name}: {result.reason}"
    # valid at the resolution it was checked at (OMPL checks the same interpolated states)
    assert is_path_valid(result.path, outside_box, 0.01)


def test_unknown_planner_lists_the_valid_names():
    with pytest.raises(ValueError, match="RRTConnect"):
        plan_joint_path(START, GOAL, outside_box, LIMITS, planner="RRTconnect")
    assert "RRTConnect" in PLANNER_NAMES


def test_same_seed_same_path():
    a = plan_joint_path(START, GOAL, outside_box, LIMITS, seed=7, simplify=False)
    b = plan_joint_path(START, GOAL, outside_box, LIMITS, seed=7, simplify=False)
    c = plan_joint_path(START, GOAL, outside_box, LIMITS, seed=8, simplify=False)
    np.testing.assert_array_equal(a.path, b.path)
    assert a.path.shape != c.path.shape or not np.array_equal(a.path, c.path)


def test_simplification_shortens_the_path():
    raw = plan_joint_path(START, GOAL, outside_box, LIMITS, seed=3, simplify=False)
    short = plan_joint_path(START, GOAL, outside_box, LIMITS, seed=3, simplify=True)
    assert path_length(short.path) <= path_length(raw.path) + 1e-9
