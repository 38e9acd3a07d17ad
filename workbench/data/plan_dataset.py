"""The augmentation dataset: planned scoops over a grid of bowl positions (the paper's experiment 3).

For every grid cell: build the cell with the bowl there (its own seed), settle the barley, plan a
scoop (`workbench.planning.scoop`, parameters varied per cell), re-check it densely against collisions and the
joint limits, play it in the cell, and record RGB-D crops with joint angles at `poses` instants evenly
spread over the scoop, each at `rotations` wrist rotation angles. One episode per cell and rotation
angle (key `planner/<cell name>/rot_R`, `grid_I_J` on the 10x10 grid) goes through
`learners.episodes.store.EpisodeStore`, so every episode is written atomically, workers write
concurrently, and a killed run resumes where it stopped; the planned trajectory is stored with each episode.

Bowls and volumes: `bowl`/`volume` name one, or "both"; with several combinations each cell still plans
ONE scoop, with the combination `workbench.data.plan_combinations` assigns it (a checkerboard for two,
(i + floor(5 j / 2)) mod 4 for four; extra positions cycle), spread evenly over the grid, so the total
stays the paper's grid² x poses x rotations instead of being multiplied by the number of combinations.

The per-cell work (build, plan, re-check, play, record, store) is `workbench.data.plan_cell.CellWorker`;
this module holds the configuration, the runner (local processes or Ray) and the report.

A resume reuses finished work only when it was done with the same configuration: the report
`<out>.report.json` records it (everything but `out` and `cells`, which only picks the cells to do),
and each stored episode records its bowl, volume, bowl_xy, cell seed and wrist rotation. Anything
that differs (seed, grid, poses, rotations, bowl, volume, ...) is refused before any work, naming
the field and its flag: use another `--out`, or the settings the file was built with.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from workbench.data.plan_combinations import by_combination, combination_index, combinations
from workbench.errors import UserError
from workbench.resume import describe, differences, normalized, read_report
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


_FLAGS = {"grid": "--grid", "poses": "--poses", "rotations": "--rotations", "rotation_step": "--rotation-step",
          "rotation_angles": "--rotation-step", "bowl": "--bowl", "volume": "--volume", "seed": "--seed",
          "vary": "--no-vary"}


def _resumable_config(config: PlanDatasetConfig) -> dict:
    """What determines the dataset's episodes: the config without `out` and `cells`, JSON-normalised."""
    fields = {k: v for k, v in asdict(config).items() if k not in ("out", "cells")}
    return normalized({**fields, "rotation_angles": config.rotation_angles()})


def check_resumable(config: PlanDatasetConfig, previous: dict, store=None) -> None:
    """Raise UserError when `config.out` holds work done with another configuration: the previous
    report's config (`previous`), or (given the `EpisodeStore`) a stored episode with another bowl,
    volume, bowl_xy, seed or wrist rotation than `config` would give it."""
    if "config" in previous:
        diffs = differences({k: v for k, v in previous["config"].items() if k not in ("out", "cells")},
                            _resumable_config(config))
        if diffs:
            flags = sorted({_FLAGS[d.split(":")[0]] for d in diffs if d.split(":")[0] in _FLAGS})
            raise UserError(f"{config.out} was built with other settings ({describe(diffs)}"
                            f"{'; flags ' + ', '.join(flags) if flags else ''}): use another --out, or the "
                            f"settings it was built with to resume it")
    if store is None:
        return
    angles = config.rotation_angles()
    for position, x, y in config.tasks():
        seed = config.cell_seed(position)
        bowl, volume = config.combination(position)
        for r, angle in enumerate(angles):
            stored = store.stored_attrs(config.episode_key(position, r))
            if stored is None:
                continue
            now = {"bowl": bowl, "volume": volume, "bowl_xy": [round(x, 9), round(y, 9)],
                   "seed": seed, "wrist_rotation": round(angle, 9)}
            was = {"bowl": stored.bowl, "volume": stored.volume, "seed": stored.seed,
                   "bowl_xy": [round(float(v), 9) for v in stored.bowl_xy],
                   "wrist_rotation": round(float(stored.extra.get("wrist_rotation", angle)), 9)}
            diffs = differences(was, now)
            if diffs:
                raise UserError(f"{config.out} holds episode {config.episode_key(position, r)} recorded with other "
                                f"settings ({describe(diffs)}): use another --out, or the settings it was built with")


def _env_args(config: PlanDatasetConfig) -> dict:
    from workbench.data.env_args import env_args_from_cell
    from workbench.sim.cell import CellConfig

    bowl, volume = config.combinations()[0]  # env_args hold no bowl or volume: those are per episode
    return env_args_from_cell(CellConfig(bowl=bowl, volume=volume), source="planner",
                              frames="planner poses", poses=config.poses, rotations=config.rotation_angles(),
                              grid=config.grid, collection_seed=config.seed, vary=config.vary)


# --- running -------------------------------------------------------------------------------------
def run_dataset(config: PlanDatasetConfig, workers: int = 1, backend: str = "local",
                progress: bool = True, remove_parts: bool = False) -> dict:
    """Build (or resume) the dataset; returns the report (also written to `<out>.report.json`).

    Args:
        config: what to build.
        workers: processes (local) or Ray tasks in flight (ray).
        backend: "local" (multiprocessing; 1 worker runs in this process) or "ray".
        progress: show a tqdm progress bar.
        remove_parts: delete the `<out>.parts/` shards once they are in `<out>`.
    """
    from tqdm import tqdm

    from learners.episodes.store import EpisodeStore

    if workers < 1:
        raise UserError(f"workers must be at least 1, got {workers}")
    if backend not in ("local", "ray"):
        raise UserError(f"unknown backend {backend!r}: use local or ray")
    tasks = config.tasks()
    report_path = config.out + ".report.json"
    previous = read_report(report_path)
    check_resumable(config, previous)  # before any work: never mix two configurations in one file
    store = EpisodeStore(config.out, _env_args(config))  # validates the path and env_args up front
    check_resumable(config, {}, store)
    store.remove_stale_temporaries()
    failed_before = {p for p, r in previous.get("cells", {}).items() if r["status"] != "ok"}
    results: dict[str, CellResult] = {}
    todo = []
    for task in tasks:
        if task[0] in failed_before:
            bowl, volume = config.combination(task[0])  # as recorded: the report's config is this one
            results[task[0]] = CellResult(**{**previous["cells"][task[0]], "skipped": True, "bowl": bowl,
                                             "volume": volume})
        else:
            todo.append(task)
    start = time.perf_counter()
    bar = tqdm(total=len(tasks), initial=len(tasks) - len(todo), desc="plan-dataset", unit="cell",
               disable=not progress)
    done = ok = 0
    try:
        for result in _results(config, todo, workers, backend):
            results[result.position] = result
            done, ok = done + 1, ok + (result.status == "ok")
            # as collect's and compare's bars: a running count over this run, and the last cell
            bar.set_postfix_str(f"ok={ok}/{done}, last={result.position} {result.status}")
            bar.update(1)
            _write_report(report_path, config, results, time.perf_counter() - start)
    finally:
        bar.close()
    episodes = store.consolidate(remove_parts=remove_parts) if store.keys() else 0
    total = 0
    if episodes:
        import h5py

        with h5py.File(config.out, "r") as f:
            total = int(f["data"].attrs["total"])
    return _write_report(report_path, config, results, time.perf_counter() - start,
                         final={"episodes": episodes, "images_in_file": total})


def _results(config: PlanDatasetConfig, todo: list, workers: int, backend: str):
    """Cells as they finish, each planned by a `CellWorker` (its own planner and cells) per process or Ray actor
    (with Ray, the cluster of RAY_ADDRESS when set, whose nodes must share the output folder)."""
    from workbench.data.plan_cell import CellWorker
    from workbench.workerpool import worker_results

    yield from worker_results(CellWorker, (config,), todo, workers, backend)


def _write_report(path: str, config: PlanDatasetConfig, results: dict[str, CellResult], seconds: float,
                  final: dict | None = None) -> dict:
    cells = {p: asdict(r) for p, r in sorted(results.items())}
    done = [r for r in results.values() if r.status == "ok"]
    rejected: dict[str, int] = {}
    for r in results.values():
        for reason, n in r.rejected.items():
            rejected[reason] = rejected.get(reason, 0) + n
    nominal = len(config.tasks()) * config.poses * config.rotations
    report = {
        "nominal_images": nominal,
        "kept_images_this_run": sum(r.kept for r in done if not r.skipped),
        **(final or {}),
        "rejected_images": rejected,
        "cells": cells,
        "cells_ok": len(done),
        "cells_failed": len(results) - len(done),
        "scoop_success_this_run": sum(r.success for r in done if not r.skipped),
        "combinations": by_combination(cells),
        "seconds_this_run": round(seconds, 2),
        "config": {**asdict(config), "rotation_angles": config.rotation_angles()},
    }
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "w") as f:
        json.dump(report, f, indent=1)
    os.replace(tmp, path)
    return report
