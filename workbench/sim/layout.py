"""Where everything stands in the cell: arm bases, the bowl workspace, the 7 named positions, the grid.

World frame: z up, the table's top surface at z = 0, the slave's base at the origin facing +x. The
master stands beside it at `MASTER_BASE_XY` with the same orientation, so the same joint angles put
both hands in the same place relative to their bases. The bowl workspace lies in front of the slave;
the Kinect looks down on it from above, and its 130x130 crop covers the whole workspace.

Named positions (the paper's s1..s7; their exact layout is not published, this one is ours):
s1 at the workspace centre and s2..s7 on a hexagon of radius 6 cm around it, counter-clockwise from
+x (s2 farthest from the robot). The 10x10 grid spans `GRID_X` x `GRID_Y`; cell (i, j) has its centre
at x = GRID_X[0] + (i + 0.5) * dx, y = GRID_Y[0] + (j + 0.5) * dy, with i, j = 0..9.

Position names say where they are, whatever grid produced them: `grid_cell_name` names a cell
(`grid_I_J` on the 10x10 grid, `gridNxN_I_J` on an N x N grid over the same extent) and
`position_xy` resolves any name ('s1'..'s7' or a grid cell) to its (x, y); `position_cell` turns any position
name (those, or a free placement `xy_X_Y`) into the `CellConfig` keywords that place the bowl there.
"""

from __future__ import annotations

import math
import re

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

_GRID_NAME = re.compile(r"^grid(?:(\d+)x(\d+))?_(\d+)_(\d+)$")
# A free placement, "xy_X_Y" in metres (e.g. xy_0.515_-0.02): validation positions off every grid.
_FREE = re.compile(r"^xy_(-?\d+(?:\.\d+)?)_(-?\d+(?:\.\d+)?)$")
POSITION_FORMS = "s1..s7, grid_I_J (the 10x10 grid), gridNxN_I_J (an N x N grid over it) or xy_X_Y (metres)"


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


def grid_cell_name(i: int, j: int, size: int = GRID_SIZE) -> str:
    """The position name of grid cell (i, j) of a `size` x `size` grid: 'grid_I_J' on the 10x10 grid (the
    names existing data and the command line use), 'gridNxN_I_J' on any other, so that a name means one
    place. Raises UserError outside the grid."""
    grid_cell_xy(i, j, size)
    return f"grid_{i}_{j}" if size == GRID_SIZE else f"grid{size}x{size}_{i}_{j}"


def parse_grid_name(name: str) -> tuple[int, int, int] | None:
    """(i, j, grid size) of a grid cell's name (see `grid_cell_name`), or None when `name` is not one."""
    m = _GRID_NAME.match(name)
    if m is None:
        return None
    rows, cols, i, j = m.groups()
    if rows is not None and rows != cols:
        return None  # grids are square
    return int(i), int(j), GRID_SIZE if rows is None else int(rows)


def position_xy(name: str) -> tuple[float, float]:
    """World (x, y) in metres of a position name: 's1'..'s7', 'grid_I_J' (10x10), 'gridNxN_I_J' or a free
    placement 'xy_X_Y'.

    Raises:
        UserError: 'xy' (a free placement: read the episode's `bowl_xy`), or a name of no known form.
    """
    cell = parse_grid_name(name)
    if cell is not None:
        return grid_cell_xy(cell[0], cell[1], cell[2])
    free = _FREE.match(name)
    if free:
        return (float(free[1]), float(free[2]))
    if name == "xy":
        raise UserError("position 'xy' is a free placement and names no place: use the episode's bowl_xy")
    return named_position_xy(name)


def position_cell(position: str) -> dict:
    """The `CellConfig` placement of a position name: {"position": "s3"}, {"grid_cell": (i, j)} for the 10x10
    grid, {"bowl_xy": (x, y)} for another grid's cell or a free placement. UserError for any other name."""
    if position in NAMED_POSITIONS:
        return {"position": position}
    cell = parse_grid_name(position)
    if cell is not None:
        i, j, size = cell
        return {"grid_cell": (i, j)} if size == GRID_SIZE else {"bowl_xy": position_xy(position)}
    if _FREE.match(position):
        return {"bowl_xy": position_xy(position)}
    raise UserError(f"unknown position {position!r}: use {POSITION_FORMS}")
