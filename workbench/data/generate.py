"""Generated demonstrations: recorded scoops moved to new bowl positions and executed the way teleoperation is.

MimicGen's recipe (Mandlekar et al. 2023) for the LSTM's data: a few demonstrations, transformed to new object
poses and executed in simulation, keeping the successes. For every target position x bowl/volume combination x
repetition (key ``generated/<position>/<bowl>/<volume>/<rr>``, seeded from the key like `collect`'s):

1. a successful source demonstration of the same bowl and volume is drawn (seeded: any source fits any bowl);
2. its spoon-head path is retargeted to the bowl (`workbench.planning.retarget.plan_retargeted`, as the
   ``retarget`` policy does: moved with the bowl, IK along it, collision-checked, turned about the bowl's axis where
   the arm needs it, its time law 1.75x slower, an OMPL transit to its entry), for the bowl where it really is
   (the cell knows it, as the scripted demonstrator does);
3. a `TrajectoryOperator` pushes the master's handle along it through the force-reflecting bilateral controller,
   recorded by `record_demonstration` exactly as a teleoperated episode (RGB-D crops, joints, master joints,
   wrench, reflected force, outcome);
4. a success is stored in OUT (source "generated"; ``extra``: ``from_episode`` and the retargeting's yaw, shift
   and lift); a failure is counted by reason (the retargeting's stage, or the outcome: "protective stop",
   "missed", "too few grains") in ``OUT.report.json``, and pictured over the grid in ``OUT.report.png``.

Resumable: a stored episode and a failure in the report are not redone; a report made with other settings (the
sources' digests included) is refused before any work. Positions and repetitions may grow: every task is seeded
from its own key, so a rerun with ``--repetitions 4`` adds repetitions 1..3 and leaves 0 as it was (the way a
learning curve's larger sets are made from its smaller ones). ``workers`` processes, or Ray actors.
"""

from __future__ import annotations

import os
import time
import zlib
from collections import Counter
from dataclasses import asdict

from workbench.data.generate_config import GenerateConfig, GeneratedResult, GenerateTask, env_args
from workbench.errors import UserError
from workbench.planning.retarget_timing import SLOWDOWN
from workbench.resume import describe, differences, normalized, read_report, write_report
from workbench.viz.generation_map import write_generation_map


def source_digests(sources) -> dict[str, str]:
    """{file name: the content digest of each of its episodes, joined}: what a resume checks the sources by."""
    from learners.data import list_episodes
    from learners.episodes.read import open_episode_file

    out = {}
    for path in sources:
        infos = list_episodes([path])
        with open_episode_file(path) as f:
            digests = [str(f["data"][i.name].attrs.get("digest", "")) for i in infos]
        out[os.path.basename(str(path))] = zlib.crc32("".join(digests).encode()).to_bytes(4, "big").hex()
    return out


# Not settings: where the episodes go, and how many positions and repetitions (each task is seeded from its key,
# so more of either only adds tasks).
_GROWABLE = ("out", "positions", "repetitions")


def _settings(config: GenerateConfig, digests: dict[str, str]) -> dict:
    """What decides the episodes of a generation: everything but `_GROWABLE`, with the sources' digests in
    place of their paths."""
    kept = {k: v for k, v in asdict(config).items() if k not in (*_GROWABLE, "sources")}
    return normalized({**kept, "sources": digests})


def check_resumable(config: GenerateConfig, previous: dict, digests: dict[str, str]) -> None:
    if "settings" not in previous:
        return
    stored = {k: v for k, v in previous["settings"].items() if k not in _GROWABLE}  # reports before growth
    stored.setdefault("slowdown", SLOWDOWN)  # reports before --slowdown: generated at SLOWDOWN
    diffs = differences(stored, _settings(config, digests))
    if diffs:
        raise UserError(f"{config.out} was generated with other settings ({describe(diffs)}): use another --out, "
                        f"or the settings and source files it was generated with to resume it")


def run_generate(config: GenerateConfig, workers: int = 1, backend: str = "local", progress: bool = True,
                 remove_parts: bool = False) -> dict:
    """Generate (or resume) the episodes of ``config``; returns the report (also ``<out>.report.json``)."""
    from tqdm import tqdm

    from learners.episodes.store import EpisodeStore
    from workbench.data.generate_cell import check_sources

    if workers < 1:
        raise UserError(f"workers must be at least 1 (got {workers})")
    if backend not in ("local", "ray"):
        raise UserError(f"unknown backend {backend!r}: use local or ray")
    check_sources(config)  # every combination has a successful source, before any work
    digests = source_digests(config.sources)
    report_path = config.out + ".report.json"
    previous = read_report(report_path)
    check_resumable(config, previous, digests)
    store = EpisodeStore(config.out, env_args(config))
    store.remove_stale_temporaries()
    tasks = config.tasks()
    # The report describes the file: attempts of an earlier run's larger set (more positions or repetitions
    # than this run asks for) stay in it.
    wanted = {task.key for task in tasks}
    results = {key: GeneratedResult(**{**before, "skipped": True})
               for key, before in previous.get("attempts", {}).items() if key not in wanted}
    todo = []
    for task in tasks:
        before = previous.get("attempts", {}).get(task.key)
        stored = store.stored_attrs(task.key)
        if stored is not None and before is None:  # stored, then killed before the report was written
            before = asdict(GeneratedResult(task.key, task.position, task.bowl, task.volume, "kept",
                                            str(stored.extra.get("from_episode", "")), grains=stored.grains_scooped))
        if stored is not None or (before is not None and before["status"] != "kept"):
            results[task.key] = GeneratedResult(**{**before, "skipped": True})
        else:
            todo.append(task)
    start = time.perf_counter()
    bar = tqdm(total=len(results) + len(todo), initial=len(results), desc="generate", unit="demo",
               disable=not progress)
    done = kept = 0
    try:
        for result in _results(config, todo, workers, backend):
            results[result.key] = result
            done, kept = done + 1, kept + (result.status == "kept")
            bar.set_postfix_str(f"kept={kept}/{done}, last={result.position} {result.status}")
            bar.update(1)
            _write(report_path, config, digests, results, time.perf_counter() - start)
    finally:
        bar.close()
    episodes = store.consolidate(remove_parts=remove_parts) if store.keys() else 0
    report = _write(report_path, config, digests, results, time.perf_counter() - start,
                    final={"episodes_in_file": episodes})
    write_generation_map(report, config.out + ".report.png")
    return report


def _results(config: GenerateConfig, todo: list[GenerateTask], workers: int, backend: str):
    from workbench.data.generate_cell import GenerateWorker
    from workbench.workerpool import worker_results

    yield from worker_results(GenerateWorker, (config,), todo, workers, backend)


def summarise(results: dict[str, GeneratedResult]) -> dict:
    """Kept and rejected, overall, by reason, by bowl/volume and by source."""
    rows = list(results.values())
    by_scene: dict[str, list[int]] = {}
    for r in rows:
        counts = by_scene.setdefault(f"{r.bowl}/{r.volume}", [0, 0])
        counts[0] += r.status == "kept"
        counts[1] += 1
    kept = [r for r in rows if r.status == "kept"]
    return {"attempted": len(rows), "kept": len(kept),
            "rejected": dict(sorted(Counter(r.status for r in rows if r.status != "kept").items())),
            "by_scene": {k: f"{v[0]}/{v[1]}" for k, v in sorted(by_scene.items())},
            "grains_per_kept": round(sum(r.grains for r in kept) / len(kept), 2) if kept else None,
            "sources_used": len({r.source for r in kept})}


def _write(path: str, config: GenerateConfig, digests: dict[str, str], results: dict[str, GeneratedResult],
           seconds: float, final: dict | None = None) -> dict:
    report = {**summarise(results), **(final or {}),
              "seconds_this_run": round(seconds, 1),
              "seconds_per_attempt_this_run": round(sum(r.seconds for r in results.values() if not r.skipped)
                                                    / max(1, sum(not r.skipped for r in results.values())), 2),
              "settings": _settings(config, digests), "config": asdict(config),
              "attempts": {k: asdict(r) for k, r in sorted(results.items())}}
    return write_report(path, report)
