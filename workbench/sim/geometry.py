"""The cell's geometry and the UR5's parameters: the one home of every dimension the simulation,
the planner, perception and the outcome share.

`workbench.sim.asset_builder` (a tool, run when a shape changes) writes `urdf/` from these numbers;
at run time nothing imports the builder (or trimesh). Metres, kilograms, radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from planners.limits import UR5_MAX_VELOCITY as UR5_MAX_VELOCITY  # re-exported: one home for the limits
from planners.limits import UR5_POSITION_LOWER, UR5_POSITION_UPPER

# --- UR5 (CB3) -----------------------------------------------------------------------------------
UR5_DH_D = (0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823)
UR5_DH_A = (0.0, -0.425, -0.39225, 0.0, 0.0, 0.0)
UR5_DH_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)
UR5_JOINT_NAMES = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
# Limits have one home, the planners' JointLimits (the leaf both the planner and the cell use).
UR5_LIMIT_LOWER = UR5_POSITION_LOWER
UR5_LIMIT_UPPER = UR5_POSITION_UPPER
UR5_EFFORT = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)
# Link masses from ros-industrial ur_description (ur5): base, shoulder, upper arm, forearm, wrists.
UR5_BASE_MASS = 4.0
UR5_LINK_MASSES = (3.7, 8.393, 2.275, 1.219, 1.219, 0.1879)

FT_SENSOR_MASS = 0.25  # a Robotiq FT-300-like puck
FT_SENSOR_THICKNESS = 0.0375

# --- Spoon -------------------------------------------------------------------------------------
SPOON_HANDLE_LENGTH = 0.16
SPOON_HANDLE_SECTION = (0.012, 0.006)  # width, thickness
SPOON_CUP_HALF_LENGTH = 0.032  # semi-axis along the handle
SPOON_CUP_HALF_WIDTH = 0.025
SPOON_CUP_DEPTH = 0.018
SPOON_WALL = 0.003
SPOON_MASS = 0.08


@dataclass(frozen=True)
class BowlShape:
    name: str
    rgba: tuple[float, float, float, float]
    bottom_radius: float  # inner radius at the floor
    top_radius: float  # inner radius at the rim
    depth: float  # inner depth, floor to rim
    wall: float = 0.005
    floor: float = 0.008


BOWLS = {
    "yellow": BowlShape("yellow", (0.95, 0.78, 0.10, 1.0), bottom_radius=0.040, top_radius=0.068, depth=0.050),
    "green": BowlShape("green", (0.20, 0.62, 0.25, 1.0), bottom_radius=0.036, top_radius=0.062, depth=0.060),
}
BOWL_MASS = 0.4

GRAIN_RADIUS = 0.005

TABLE_SIZE = (1.5, 1.9, 0.04)  # x, y, thickness; the top surface is the world's z = 0
TABLE_CENTER_XY = (0.35, -0.4)
TABLE_HEIGHT = 0.75
