"""Joint-space motion planning (OMPL) and time parameterisation (TOPP-RA) over plain callables.

Depends on numpy, ompl and toppra only; never on a simulator. Importing `planners` is cheap: OMPL
and TOPP-RA load on first use.

    from planners import JointLimits, Trajectory, plan_joint_path, time_parameterize
    result = plan_joint_path(q_start, q_goal, is_valid, JointLimits.ur5())
    traj = time_parameterize(result.unwrap(), JointLimits.ur5(), dt=1 / 240)
"""

from planners.interpolate import densify, first_invalid, is_path_valid, path_length
from planners.joint_planner import PLANNER_NAMES, PlanningError, PlanResult, plan_joint_path
from planners.limits import JointLimits
from planners.timing import TimeParameterizationError, retime_segments, time_parameterize
from planners.trajectory import Trajectory

__all__ = [
    "PLANNER_NAMES",
    "JointLimits",
    "PlanResult",
    "PlanningError",
    "TimeParameterizationError",
    "Trajectory",
    "densify",
    "first_invalid",
    "is_path_valid",
    "path_length",
    "plan_joint_path",
    "retime_segments",
    "time_parameterize",
]
