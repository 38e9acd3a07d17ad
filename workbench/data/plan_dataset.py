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

The configuration and a cell's result are `workbench.data.plan_config`; the per-cell work (build, plan,
re-check, play, record, store) is `workbench.data.plan_cell.CellWorker`; this module holds the resume
checks, the runner (local processes or Ray) and the report.

A resume reuses finished work only when it was done with the same configuration: the report
`<out>.report.json` records it (everything but `out` and `cells`, which only picks the cells to do),
and each stored episode records its bowl, volume, bowl_xy, cell seed and wrist rotation. Anything
that differs (seed, grid, poses, rotations, bowl, volume, ...) is refused before any work, naming
the field and its flag: use another `--out`, or the settings the file was built with.
"""

from __future__ import annotations

import time
from dataclasses import asdict

from workbench.data.plan_cell import CellWorker
from workbench.data.plan_combinations import by_combination
from workbench.data.plan_config import CellResult, PlanDatasetConfig
from workbench.errors import UserError
from workbench.resume import describe, differences, normalized, read_report, write_report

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
    store = EpisodeStore(config.out, config.env_args())  # validates the path and env_args up front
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
    return write_report(path, report)
