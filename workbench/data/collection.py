"""Collecting the paper's demonstration sets with the scripted operator, in parallel, resumably.

Experiment 1: 20 sequences at one position, 5 for each bowl x volume. Experiment 2: 140 sequences,
20 at each of the 7 named positions (5 per bowl x volume). Each episode has a key
("exp2/s3/green/low/04") and a seed derived from it, so a collection is deterministic, its episodes
can be recorded in any order by any worker, and a killed collection resumes with the episodes it
has not finished (see `learners.episodes.store.EpisodeStore`). ``OUT.report.json`` keeps what the episode file does
not: each demonstration's peak contact force over every physics step (the quantity a run's ``peak_force`` and the
protective stop read; the file's ``obs/reflected_force`` samples it at the recording rate and misses short
impulses), grains, frames and seconds, merged over resumed sittings. An episode already in the file is
reused only when it was recorded as planned now (seed, bowl, volume, position, bowl_xy): a file
collected with another `--seed` is refused, naming the episode and the seed it was collected with.
"""

from __future__ import annotations

import itertools
import multiprocessing as mp
import time
import zlib
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from learners.episodes.spec import DEFAULT_RATE_HZ
from workbench.errors import MissingFileError, UserError
from workbench.sim.layout import BOWL_NAMES, NAMED_POSITIONS, VOLUMES
from workbench.text import plural

EXPERIMENT_1_POSITION = "s1"
REPETITIONS = 5
_SEED_MODULUS = 2**31 - 1  # prime: an episode's seed gives back the collection's base seed
_SEED_STEP = 7919


@dataclass(frozen=True)
class EpisodePlan:
    """One demonstration to record."""

    key: str
    bowl: str
    volume: str
    position: str
    seed: int


def experiment_plan(experiment: int, base_seed: int = 0, positions: list[str] | None = None,
                    repetitions: int = REPETITIONS) -> list[EpisodePlan]:
    """The demonstrations of the paper's experiment 1 or 2 (or a subset of positions)."""
    if experiment not in (1, 2):
        raise UserError(f"experiment {experiment} has no demonstration set: use 1 (one position) or 2 (seven)")
    if repetitions < 1:
        raise UserError(f"repetitions must be at least 1 (got {repetitions})")
    if positions is None:
        positions = [EXPERIMENT_1_POSITION] if experiment == 1 else list(NAMED_POSITIONS)
    for p in positions:
        if p not in NAMED_POSITIONS:
            raise UserError(f"unknown position {p!r}: choose from {', '.join(NAMED_POSITIONS)}")
    plan = []
    for position, bowl, volume, rep in itertools.product(positions, BOWL_NAMES, VOLUMES, range(repetitions)):
        key = f"exp{experiment}/{position}/{bowl}/{volume}/{rep:02d}"
        plan.append(EpisodePlan(key, bowl, volume, position, key_seed(key, base_seed)))
    return plan


def key_seed(key: str, base_seed: int) -> int:
    """An episode's seed from its plan key and the collection's base seed: stable (crc32 is the same in every
    process and Python version), and invertible (`_base_seed`)."""
    return (zlib.crc32(key.encode()) + _SEED_STEP * base_seed) % _SEED_MODULUS


def _base_seed(key: str, seed: int) -> int | None:
    """The `base_seed` whose plan gives episode `key` the seed `seed`, when it is a plausible one."""
    base = (seed - zlib.crc32(key.encode())) * pow(_SEED_STEP, -1, _SEED_MODULUS) % _SEED_MODULUS
    base = base - _SEED_MODULUS if base > _SEED_MODULUS // 2 else base
    return base if abs(base) < 10**6 else None


def check_recorded(plan: EpisodePlan, stored, out: Path) -> None:
    """Raise UserError unless the episode `stored` (its `EpisodeAttrs`) was recorded as `plan` says."""
    from workbench.sim.cell import CellConfig

    planned = {"seed": plan.seed, "bowl": plan.bowl, "volume": plan.volume, "position": plan.position,
               "bowl_xy": tuple(round(v, 9) for v in CellConfig(position=plan.position).resolved_bowl_xy),
               "source": "scripted"}
    recorded = {"seed": stored.seed, "bowl": stored.bowl, "volume": stored.volume, "position": stored.position,
                "bowl_xy": tuple(round(float(v), 9) for v in stored.bowl_xy), "source": stored.source}
    diffs = [f"{name} {recorded[name]!r} (this collection: {planned[name]!r})" for name in planned
             if recorded[name] != planned[name]]
    if not diffs:
        return
    base = _base_seed(plan.key, int(stored.seed)) if recorded["seed"] != planned["seed"] else None
    hint = f"; it was collected with --seed {base}" if base is not None else ""
    raise UserError(f"{out} already holds episode {plan.key} recorded with {', '.join(diffs)}{hint}: collect into "
                    f"another --out, or use the settings it was recorded with to resume it")


def record_one(plan: EpisodePlan, out: str, rate_hz: float) -> dict:
    """Record one planned demonstration into the store at `out`; returns its summary. Runs in workers."""
    from learners.episodes.store import EpisodeStore
    from workbench.data.env_args import env_args_from_cell, episode_attrs
    from workbench.sim.cell import CellConfig, ScoopCell
    from workbench.teleop.scripted import ScriptedOperator
    from workbench.teleop.session import record_demonstration

    start = time.perf_counter()
    config = CellConfig(bowl=plan.bowl, volume=plan.volume, position=plan.position, seed=plan.seed)
    with ScoopCell(config) as cell:
        demo = record_demonstration(cell, ScriptedOperator.for_cell(cell, plan.seed), record_hz=rate_hz)
    store = EpisodeStore(out, env_args_from_cell(config, rate_hz=rate_hz))
    store.put(plan.key, demo.obs, demo.actions, episode_attrs(config, demo.outcome, "scripted"))
    return {"key": plan.key, "position": plan.position, "success": demo.outcome.success,
            "grains": demo.outcome.in_spoon, "frames": demo.num_frames,
            "peak_force": round(float(demo.safety.get("peak_force", 0.0)), 3),
            "seconds": round(time.perf_counter() - start, 2)}


def collection_report_path(out: Path) -> Path:
    return Path(f"{out}.report.json")


def write_collection_report(out: Path, results: list[dict]) -> dict:
    """Merge this sitting's demonstrations into ``OUT.report.json`` (atomically) and return the report:
    ``episodes`` {key: summary} and ``peak_force`` (largest, median, 90th percentile over the episodes there)."""
    import numpy as np

    from workbench.resume import read_report, write_report

    path = collection_report_path(out)
    episodes = dict(read_report(path).get("episodes", {}))
    episodes.update({r["key"]: r for r in results})
    peaks = np.array([e["peak_force"] for e in episodes.values() if "peak_force" in e], dtype=float)
    report = {"episodes": dict(sorted(episodes.items())),
              "peak_force": ({"largest": float(peaks.max()), "median": float(np.median(peaks)),
                              "p90": float(np.quantile(peaks, 0.9)), "episodes": int(peaks.size)}
                             if peaks.size else {})}
    return write_report(path, report)


def _record_star(args) -> dict:
    return record_one(*args)


@dataclass
class CollectionSummary:
    recorded: int
    skipped: int
    successes: int
    frames: int
    seconds: float
    per_position: dict[str, tuple[int, int]]  # position -> (successes, recorded)
    skipped_successes: int = 0  # of the episodes already there

    def format(self) -> str:
        if not self.recorded:  # a rerun of a finished collection: say so, not "recorded 0, 0/0 successful"
            return (f"nothing to record: all {plural(self.skipped, 'demonstration')} already there "
                    f"({self.skipped_successes}/{self.skipped} successful)")
        there = f" ({self.skipped} already there)" if self.skipped else ""
        lines = [f"recorded {plural(self.recorded, 'demonstration')}{there}, "
                 f"{self.successes}/{self.recorded} successful, {self.frames} frames, {self.seconds:.0f} s"]
        for pos, (ok, n) in sorted(self.per_position.items()):
            lines.append(f"  {pos}: {ok}/{n} successful")
        return "\n".join(lines)


def collect(plan: list[EpisodePlan], out: Path, workers: int = 1, rate_hz: float = DEFAULT_RATE_HZ,
            progress: Callable | None = None, remove_parts: bool = False) -> CollectionSummary:
    """Record every planned episode not yet in `out`, with `workers` processes, then consolidate
    (`remove_parts`: and delete the `out.parts/` shards that went into it).

    Interrupting loses at most the episodes in flight; rerunning the same command resumes.
    """
    from learners.episodes.store import EpisodeStore
    from workbench.data.env_args import env_args_from_cell
    from workbench.sim.cell import CellConfig

    if workers < 1:
        raise UserError(f"workers must be at least 1 (got {workers})")
    out = Path(out)
    if not out.parent.exists():
        raise MissingFileError(f"the folder {out.parent} for {out.name} does not exist: create it first")
    store = EpisodeStore(out, env_args_from_cell(CellConfig(), rate_hz=rate_hz))
    store.remove_stale_temporaries()
    todo, skipped_ok = [], 0
    for p in plan:  # refused before any work when an episode of this plan was recorded otherwise
        stored = store.stored_attrs(p.key)
        if stored is None:
            todo.append(p)
        else:
            check_recorded(p, stored, out)
            skipped_ok += bool(stored.success)
    skipped = len(plan) - len(todo)
    start = time.perf_counter()
    results = []
    bar = progress(total=len(plan), initial=skipped, desc="demonstrations", unit="demo") if progress else None
    jobs = [(p, str(out), rate_hz) for p in todo]
    if workers == 1 or len(todo) <= 1:
        iterator = map(_record_star, jobs)
        pool = None
    else:
        pool = mp.get_context("spawn").Pool(min(workers, len(todo)))
        iterator = pool.imap_unordered(_record_star, jobs)
    try:
        for result in iterator:
            results.append(result)
            write_collection_report(out, [result])  # each as it comes: a killed sitting keeps what it recorded
            if bar is not None:
                # The same two fields as compare's bar: a running count over this run, and the last one.
                ok = sum(r["success"] for r in results)
                bar.set_postfix(success=f"{ok}/{len(results)}",
                                last=f"{result['key']} {'success' if result['success'] else 'failure'}")
                bar.update(1)
    finally:
        if pool is not None:
            pool.terminate()
            pool.join()
        if bar is not None:
            bar.close()
    store.consolidate(remove_parts=remove_parts)
    per_position: Counter = Counter()
    per_position_ok: Counter = Counter()
    for r in results:
        per_position[r["position"]] += 1
        per_position_ok[r["position"]] += int(r["success"])
    return CollectionSummary(
        recorded=len(results), skipped=skipped, successes=sum(r["success"] for r in results),
        frames=sum(r["frames"] for r in results), seconds=time.perf_counter() - start,
        per_position={p: (per_position_ok[p], per_position[p]) for p in per_position}, skipped_successes=skipped_ok,
    )
