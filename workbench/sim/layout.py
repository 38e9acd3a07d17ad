"""Where everything stands in the cell: arm bases, the bowl workspace, the 7 named positions, the grid.

World frame: z up, the table's top surface at z = 0, the slave's base at the origin facing +x. The
master stands beside it at `MASTER_BASE_XY` with the same orientation, so the same joint angles put
both hands in the same place relative to their bases. The bowl workspace lies in front of the slave;
the Kinect looks down on it from above, and its 130x130 crop covers the whole workspace.

Named positions (the paper's s1..s7; their exact layout is not published, this one is ours):
s1 at the workspace centre and s2..s7 on a hexagon of radius 6 cm around it, counter-clockwise from
+x (s2 farthest from the robot). The 10x10 grid spans `GRID_X` x `GRID_Y`; cell (i, j) has its centre
at x = GRID_X[0] + (i + 0.5) * dx, y = GRID_Y[0] + (j + 0.5) * dy, with i, j = 0..9.
"""

from __future__ import annotations

import math

# The bowls and volumes are part of the episode contract (re-exported: the cell uses the same names).
from learners.episodes.spec import BOWL_NAMES as BOWL_NAMES
from learners.episodes.spec import VOLUMES as VOLUMES
from workbench.errors import UserError

SLAVE_BASE_XY = (0.0, 0.0)
MASTER_BASE_XY = (0.0, -0.85)

WORKSPACE_CENTER_XY = (0.50, 0.0)
HEX_RADIUS = 0.06
NAMED_POSITIONS: dict[str, tuple[float, float]] = {"s1": WORKSPACE_CENTER_XY}
for _k in range(6):
    _a = math.radians(60 * _k)
    NAMED_POSITIONS[f"s{_k + 2}"] = (
        round(WORKSPACE_CENTER_XY[0] + HEX_RADIUS * math.cos(_a), 4),
        round(WORKSPACE_CENTER_XY[1] + HEX_RADIUS * math.sin(_a), 4),
    )

GRID_SIZE = 10
GRID_X = (0.40, 0.60)  # metres, world x extent of the grid (cell centres 2 cm apart)
GRID_Y = (-0.10, 0.10)



def grid_cell_xy(i: int, j: int, size: int = GRID_SIZE) -> tuple[float, float]:
    """Centre of grid cell (i, j) in world metres. Raises ValueError naming the valid range."""
    if not (0 <= i < size and 0 <= j < size):
        raise UserError(f"grid cell ({i}, {j}) is outside the {size}x{size} grid: use 0 <= i, j <= {size - 1}")
    dx = (GRID_X[1] - GRID_X[0]) / size
    dy = (GRID_Y[1] - GRID_Y[0]) / size
    return (round(GRID_X[0] + (i + 0.5) * dx, 6), round(GRID_Y[0] + (j + 0.5) * dy, 6))


def named_position_xy(name: str) -> tuple[float, float]:
    if name not in NAMED_POSITIONS:
        raise UserError(f"unknown position {name!r}: choose one of {', '.join(NAMED_POSITIONS)}")
    return NAMED_POSITIONS[name]


def parse_grid_cell(text: str, size: int = GRID_SIZE) -> tuple[int, int]:
    """Parse 'I,J' (as typed on the command line) into a validated cell."""
    try:
        i, j = (int(v) for v in text.split(","))
    except ValueError:
        raise UserError(f"grid cell {text!r} is not of the form I,J (e.g. 3,7)") from None
    grid_cell_xy(i, j, size)
    return i, j
