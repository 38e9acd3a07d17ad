"""What a plan dataset is: its configuration (`PlanDatasetConfig`) and what one grid cell gave (`CellResult`).

Shared by the per-cell work (`workbench.data.plan_cell.CellWorker`) and the runner and its report
(`workbench.data.plan_dataset`), which import it; it imports neither. See `workbench.data.plan_dataset` for
what the dataset holds.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

from workbench.data.plan_combinations import combination_index, combinations
from workbench.errors import UserError
from workbench.sim.layout import grid_cell_name, grid_cell_xy, parse_grid_name

REASONS = ("ik", "collision", "planner", "timing", "limits", "cell")


@dataclass(frozen=True)
class PlanDatasetConfig:
    """What `workbench plan-dataset` builds.

    Args:
        out: the consolidated episode file (its shards go to `<out>.parts/`).
        grid: the grid is grid x grid cells over layout.GRID_X x GRID_Y.
        poses: recorded instants per scoop.
        rotations: wrist rotation angles per instant (0, +step, -step, +2 step, ...).
        rotation_step: spacing of the wrist rotation angles, rad.
        bowl, volume: the bowl ("yellow", "green") and barley volume ("high", "low"), or "both": then each
            cell gets one of the combinations (`combination`, `workbench.data.plan_combinations`).
        seed: the collection seed (each cell's seed derives from it and the cell).
        vary: vary the scoop parameters per cell (`ScoopParams.varied`).
        hold_seconds: hold after the scoop before counting grains, s.
        extra_positions: additional (name, x, y) bowl placements (name used in keys and reports).
        cells: only these grid cells (None: all).
    """

    out: str
    grid: int = 10
    poses: int = 45
    rotations: int = 3
    rotation_step: float = math.radians(15)
    bowl: str = "yellow"
    volume: str = "high"
    seed: int = 0
    vary: bool = True
    hold_seconds: float = 0.1
    extra_positions: tuple[tuple[str, float, float], ...] = ()
    cells: tuple[tuple[int, int], ...] | None = None

    def __post_init__(self) -> None:
        if self.grid < 1:
            raise UserError(f"grid must be at least 1, got {self.grid}")
        if self.poses < 1 or self.rotations < 1:
            raise UserError(f"poses and rotations must be at least 1, got {self.poses}, {self.rotations}")
        widest = self.rotation_step * (self.rotations // 2)
        if self.rotations > 1 and not 0 < widest <= 0.6:
            raise UserError(f"wrist rotations reach {widest:.2f} rad: keep rotation_step * (rotations // 2) "
                             "within (0, 0.6] rad")
        object.__setattr__(self, "out", os.fspath(self.out))
        if self.cells is not None:
            object.__setattr__(self, "cells", tuple((int(i), int(j)) for i, j in self.cells))
            bad = [c for c in self.cells if not (0 <= c[0] < self.grid and 0 <= c[1] < self.grid)]
            if bad:
                raise UserError(f"cells {bad} are outside the {self.grid}x{self.grid} grid")
        object.__setattr__(self, "extra_positions",
                           tuple((str(n), float(x), float(y)) for n, x, y in self.extra_positions))
        combinations(self.bowl, self.volume)  # raises for an unknown bowl or volume
        if self.hold_seconds < 0:
            raise UserError("hold_seconds must be >= 0")

    def rotation_angles(self) -> list[float]:
        """Wrist rotation offsets, rad: 0, +step, -step, +2 step, -2 step, ..."""
        out = [0.0]
        k = 1
        while len(out) < self.rotations:
            out.append(k * self.rotation_step)
            if len(out) < self.rotations:
                out.append(-k * self.rotation_step)
            k += 1
        return out

    def tasks(self) -> list[tuple[str, float, float]]:
        """(position name, bowl x, bowl y) of every cell to do, in order."""
        cells = self.cells if self.cells is not None else [(i, j) for i in range(self.grid) for j in range(self.grid)]
        # named by the layout, so a name means one place whatever the grid size ('grid2x2_1_1' on a 2x2 grid)
        out = [(grid_cell_name(i, j, self.grid), *grid_cell_xy(i, j, self.grid)) for i, j in cells]
        return out + [(str(n), float(x), float(y)) for n, x, y in self.extra_positions]

    def combinations(self) -> list[tuple[str, str]]:
        """The (bowl, volume) pairs this dataset plans, in assignment order."""
        return combinations(self.bowl, self.volume)

    def combination(self, position: str) -> tuple[str, str]:
        """The (bowl, volume) of a grid cell or extra position (see `workbench.data.plan_combinations`)."""
        combos = self.combinations()
        if len(combos) == 1:
            return combos[0]
        extras = [name for name, _, _ in self.extra_positions]
        if position in extras:
            return combos[extras.index(position) % len(combos)]
        cell = parse_grid_name(position)
        if cell is None or cell[2] != self.grid:
            raise UserError(f"{position!r} is neither a cell of the {self.grid}x{self.grid} grid nor an extra position")
        return combos[combination_index(cell[0], cell[1], len(combos))]

    def episode_key(self, position: str, rotation: int) -> str:
        return f"planner/{position}/rot{rotation}"

    def cell_seed(self, position: str) -> int:
        """The cell's seed: a deterministic function of the collection seed and the position name."""
        digest = np.random.SeedSequence([self.seed, *position.encode()]).generate_state(1)[0]
        return int(digest % 1_000_000_007)

    def env_args(self) -> dict:
        """The dataset file's `env_args` (`workbench.data.env_args.env_args_from_cell`) with the plan's settings."""
        from workbench.data.env_args import env_args_from_cell
        from workbench.sim.cell import CellConfig

        bowl, volume = self.combinations()[0]  # env_args hold no bowl or volume: those are per episode
        return env_args_from_cell(CellConfig(bowl=bowl, volume=volume), source="planner",
                                  frames="planner poses", poses=self.poses, rotations=self.rotation_angles(),
                                  grid=self.grid, collection_seed=self.seed, vary=self.vary)


@dataclass
class CellResult:
    """What one grid cell gave.

    Attributes:
        position: the cell's name, "grid_I_J" / "gridNxN_I_J" (`layout.grid_cell_name`), or an extra
            position's name.
        bowl, volume: the cell's combination ("" in reports written before there could be several).
        status: "ok", or the failure stage (see REASONS) when the cell gave no episode.
        reason: the failure message ("" when ok).
        kept: images recorded (frames x rotations over its episodes).
        rejected: images not recorded, by reason.
        success, grains_scooped: the scoop outcome (ok cells only).
        seconds: wall time of the cell.
        skipped: already in the store (resumed).
    """

    position: str
    status: str
    reason: str = ""
    kept: int = 0
    rejected: dict[str, int] = field(default_factory=dict)
    success: bool = False
    grains_scooped: int = 0
    plan_seconds: float = 0.0
    seconds: float = 0.0
    skipped: bool = False
    bowl: str = ""
    volume: str = ""
