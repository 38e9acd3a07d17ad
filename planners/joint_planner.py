"""Joint-space motion planning with OMPL (2.x Python bindings) around a plain validity callable.

`plan_joint_path(start, goal, is_valid, limits)` returns a `PlanResult`: an exact, collision-free,
piecewise-linear path of waypoints (rad) or a failure with a reason. An approximate OMPL solution is
a failure, never a path: OMPL 2.0.1's `solve()` is truthy for approximate solutions, so we ask
`haveExactSolutionPath()`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from planners.interpolate import as_path, path_length
from planners.limits import JointLimits

ValidityFn = Callable[[np.ndarray], bool]

# Single-query planners that work with a plain Python validity callback. Multi-threaded planners
# are left out on purpose (they call back into Python from several threads).
PLANNER_NAMES = ("RRTConnect", "RRT", "RRTstar", "BKPIECE1", "LBKPIECE1", "KPIECE1", "PRM", "BITstar",
                 "AORRTC")


class PlanningError(RuntimeError):
    """Planning failed; `reason` is one of the PlanResult reasons."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


@dataclass(frozen=True, eq=False)
class PlanResult:
    """The outcome of one planning query.

    Attributes:
        path: (N, dof) waypoints from start to goal, rad, or None on failure. Consecutive
            waypoints are joined by straight joint-space segments checked at `max_step`.
        reason: "" on success; otherwise "start invalid", "goal invalid", "start outside joint
            limits", "goal outside joint limits" or "no exact solution in X s".
        planner: the planner's name ("direct" when the straight segment was already valid).
        planning_time: wall time of the whole query, seconds.
        validity_checks: number of `is_valid` calls.
    """

    path: np.ndarray | None
    reason: str
    planner: str
    planning_time: float
    validity_checks: int

    @property
    def success(self) -> bool:
        return self.path is not None

    def __bool__(self) -> bool:
        return self.success

    @property
    def length(self) -> float:
        """Joint-space length of the path, rad (inf on failure)."""
        return path_length(self.path) if self.path is not None else float("inf")

    def unwrap(self) -> np.ndarray:
        """The path; raises PlanningError(reason) on failure."""
        if self.path is None:
            raise PlanningError(self.reason)
        return self.path


_QUIET = [False]


def _ompl():
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    if not _QUIET[0]:  # OMPL logs every solve at INFO level
        ou.setLogLevel(ou.LOG_WARN)
        _QUIET[0] = True
    return ob, og, ou


def seed_ompl(seed: int) -> None:
    """Seed OMPL's global RNG so that planners created afterwards sample deterministically."""
    _, _, ou = _ompl()
    previous = ou.getLogLevel()
    # OMPL logs an error when reseeding after its first RNG was made; reseeding still works
    # (planners and samplers built afterwards draw their seeds from the new seed), so hush it.
    ou.setLogLevel(ou.LOG_NONE)
    try:
        ou.RNG.setSeed(int(seed) & 0x7FFFFFFF or 1)
    finally:
        ou.setLogLevel(previous)


def make_planner(name: str, si):
    """An OMPL geometric planner by name; ValueError lists the valid names."""
    _, og, _ = _ompl()
    if name not in PLANNER_NAMES or not hasattr(og, name):
        valid = [n for n in PLANNER_NAMES if hasattr(og, n)]
        raise ValueError(f"unknown planner {name!r}: choose one of {', '.join(valid)}")
    return getattr(og, name)(si)


def plan_joint_path(
    start: np.ndarray,
    goal: np.ndarray,
    is_valid: ValidityFn,
    limits: JointLimits,
    planner: str = "RRTConnect",
    timeout: float = 1.0,
    seed: int | None = 0,
    simplify: bool = True,
    max_step: float = 0.02,
    try_direct: bool = True,
    simplify_timeout: float = 0.1,
    planner_range: float | None = 1.0,
) -> PlanResult:
    """Plan a collision-free joint-space path from `start` to `goal`.

    Args:
        start, goal: (dof,) joint positions, rad.
        is_valid: `is_valid(q) -> bool` for a (dof,) float array; True when q is collision-free.
        limits: joint limits; their position bounds are the planning space's bounds.
        planner: OMPL planner name (see PLANNER_NAMES); RRTConnect by default.
        timeout: planning time budget, seconds (simplification not included).
        seed: seeds OMPL's RNG before planning (None leaves it alone).
        simplify: shortcut and smooth the path with OMPL's PathSimplifier.
        max_step: motion validation resolution, rad (Euclidean joint-space distance between checked
            states along every segment).
        try_direct: first check the straight segment start -> goal and return it when it is valid.
        simplify_timeout: simplification budget, seconds (it stops earlier once nothing improves).
        planner_range: longest edge a tree planner adds, rad (None: OMPL's default, 20 % of the
            space's extent, ~5.8 rad here; 1 rad measured 4x faster on scoop transits, see
            docs/planning.md).

    Returns:
        A PlanResult; `path` is None and `reason` says why when no exact solution was found.
    """
    t0 = time.perf_counter()
    if timeout <= 0 or max_step <= 0:
        raise ValueError(f"timeout and max_step must be positive, got {timeout} s and {max_step} rad")
    start = as_path(start, limits.dof)[0]
    goal = as_path(goal, limits.dof)[0]
    calls = [0]

    def check(q: np.ndarray) -> bool:
        calls[0] += 1
        return bool(is_valid(q))

    def fail(reason: str, name: str = planner) -> PlanResult:
        return PlanResult(None, reason, name, time.perf_counter() - t0, calls[0])

    if planner not in PLANNER_NAMES:
        make_planner(planner, None)  # raises the ValueError that lists the valid names
    for label, q in (("start", start), ("goal", goal)):
        if not limits.contains(q):
            return fail(f"{label} outside joint limits")
        if not check(q):
            return fail(f"{label} invalid")

    if try_direct:
        n = max(1, int(np.ceil(np.linalg.norm(goal - start) / max_step)))
        if all(check(start + (goal - start) * k / n) for k in range(1, n)):
            return PlanResult(np.stack([start, goal]), "", "direct", time.perf_counter() - t0, calls[0])

    ob, og, _ = _ompl()
    if seed is not None:
        seed_ompl(seed)
    dof = limits.dof
    space = ob.RealVectorStateSpace(dof)
    bounds = ob.RealVectorBounds(dof)
    for j in range(dof):
        bounds.setLow(j, limits.lower[j])
        bounds.setHigh(j, limits.upper[j])
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(lambda s: check(np.fromiter((s[j] for j in range(dof)), float, dof)))
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(max_step / space.getMaximumExtent())
    s_start, s_goal = space.allocState(), space.allocState()
    for j in range(dof):
        s_start[j] = float(start[j])
        s_goal[j] = float(goal[j])
    ss.setStartAndGoalStates(s_start, s_goal)
    ompl_planner = make_planner(planner, si)
    if planner_range is not None and hasattr(ompl_planner, "setRange"):
        ompl_planner.setRange(float(planner_range))
    ss.setPlanner(ompl_planner)
    ss.solve(float(timeout))
    if not ss.haveExactSolutionPath():
        return fail(f"no exact solution in {timeout:g}s")
    if simplify:
        ss.simplifySolution(float(simplify_timeout))
    states = ss.getSolutionPath().getStates()
    path = np.array([[s[j] for j in range(dof)] for s in states])
    path[0], path[-1] = start, goal  # exact endpoints (OMPL copies them, this guards rounding)
    return PlanResult(path, "", planner, time.perf_counter() - t0, calls[0])
