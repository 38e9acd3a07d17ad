"""`workbench eval replay`: every successful recorded episode replayed open loop in its own world.

The executor's first check (robomimic's `playback_dataset.py`): a motion that succeeded when it was
recorded must succeed again when it is played through the execution path, with about the grains it
carried. Each episode's run is a case file (`OUT/cases/<file>__<demo_N>.json`), kept when the
episode, the recorded joints and the loop are unchanged, so an interrupted evaluation resumes;
`report.md`, `results.json` and `replay.png` (replayed against recorded grains) summarise them.
"""

from __future__ import annotations

import json
import multiprocessing as mp
from pathlib import Path

import numpy as np

from workbench.errors import UserError
from workbench.eval.evaluation import close_progress_and_pool
from workbench.eval.stats import wilson_interval
from workbench.execution.loop import LoopConfig

GRAIN_TOLERANCE = 0.2  # "grains within 20 % of what was recorded"


def successful_episodes(path: Path) -> list[str]:
    """The demo_N names of a file's successful episodes, in order (a planner file is refused)."""
    from learners.episodes.read import demo_names, open_episode_file, read_attrs

    with open_episode_file(path) as f:
        names = demo_names(f["data"])
        attrs = {n: read_attrs(f["data"][n], f"{path}:{n}") for n in names}
    if names and all(a.source == "planner" for a in attrs.values()):
        raise UserError(f"{path} holds planner episodes (sampled poses, not timed motions): replay a demonstration "
                        f"file (`workbench collect`, `workbench teleop`)")
    return [n for n in names if attrs[n].success and attrs[n].source != "planner"]


def _case_path(out_dir: Path, path: Path, name: str) -> Path:
    return out_dir / "cases" / f"{path.stem}__{name}.json"


def replay_case(job: tuple[str, str, str, dict]) -> dict:
    """Replay one episode (`(file, demo_N, out_dir, stamp)`) and write its case file; returns the row."""
    from workbench.execution.loop import run_episode
    from workbench.execution.replay import ReplayPolicy, load_recorded_motion
    from workbench.sim.cell import ScoopCell

    path, name, out_dir, stamp = job
    motion = load_recorded_motion(path, name, stamp["joints"])
    loop = LoopConfig(executor=stamp["executor"], tick_hz=stamp["tick_hz"], max_seconds=motion.duration + 1.0)
    with ScoopCell(motion.cell_config) as cell:
        result = run_episode(cell, ReplayPolicy(motion, 1.0 / loop.policy_hz), loop)
    o, safety = result.outcome, result.safety
    row = {"file": path, "episode": name, "key": motion.key, "bowl": motion.cell_config.bowl,
           "volume": motion.cell_config.volume, "position": motion.position,
           "seed": motion.cell_config.seed, "recorded_grains": motion.grains_scooped, "success": bool(o.success),
           "grains": o.in_spoon, "spilled": o.spilled, "peak_force": safety["peak_force"],
           "protective_stops": len(safety["protective_stops"]), "stamp": stamp}
    target = _case_path(Path(out_dir), Path(path), name)
    tmp = target.with_suffix(".tmp")
    tmp.write_text(json.dumps(row, indent=1))
    tmp.replace(target)  # a killed run leaves no half case
    return row


def replay_episodes(paths: list[Path], out_dir: Path, executor: str = LoopConfig.executor,
                    tick_hz: float = LoopConfig.tick_hz, joints: str = "joint_pos", workers: int = 1,
                    progress=None) -> list[dict]:
    """Replay every successful episode of `paths` (resuming finished cases); returns every row."""
    if workers < 1:
        raise UserError(f"--workers must be at least 1 (got {workers})")
    LoopConfig(executor=executor, tick_hz=tick_hz)  # a bad executor or rate is one line before any work
    out_dir = Path(out_dir)
    (out_dir / "cases").mkdir(parents=True, exist_ok=True)
    stamp = {"executor": executor, "tick_hz": tick_hz, "joints": joints}
    jobs, rows = [], []
    for path in paths:
        for name in successful_episodes(Path(path)):
            case = _case_path(out_dir, Path(path), name)
            if case.exists():
                row = json.loads(case.read_text())
                if row.get("stamp") == stamp:
                    rows.append(row)
                    continue
            jobs.append((str(path), name, str(out_dir), stamp))
    if not jobs and not rows:
        raise UserError(f"no successful episode to replay in {', '.join(map(str, paths))}")
    bar = progress(total=len(jobs) + len(rows), initial=len(rows), desc="replays", unit="run") if progress else None
    pool = mp.get_context("spawn").Pool(min(workers, len(jobs))) if workers > 1 and len(jobs) > 1 else None
    try:
        for row in (pool.imap_unordered(replay_case, jobs) if pool else map(replay_case, jobs)):
            rows.append(row)
            if bar is not None:
                bar.set_postfix(success=f"{sum(r['success'] for r in rows)}/{len(rows)}")
                bar.update(1)
    finally:
        close_progress_and_pool(bar, pool)
    return sorted(rows, key=lambda r: (r["file"], int(r["episode"].split("_")[1])))


def summarize(rows: list[dict]) -> dict:
    """Success (Wilson 95 %), grains within `GRAIN_TOLERANCE` of the recording, peak force and stops, overall and
    per bowl x volume."""
    def block(rs: list[dict]) -> dict:
        n, k = len(rs), sum(r["success"] for r in rs)
        close = sum(abs(r["grains"] - r["recorded_grains"]) <= GRAIN_TOLERANCE * r["recorded_grains"] for r in rs)
        lo, hi = wilson_interval(k, n)
        return {"n": n, "success": k, "success_rate": k / n if n else 0.0, "wilson95": [lo, hi],
                "grains_within_20pct": close, "grains_ratio_median": float(np.median(
                    [r["grains"] / max(r["recorded_grains"], 1) for r in rs])) if rs else 0.0,
                "peak_force_max": max((r["peak_force"] for r in rs), default=0.0),
                "protective_stops": sum(r["protective_stops"] for r in rs)}

    combos = sorted({(r["bowl"], r["volume"]) for r in rows})
    return {"all": block(rows),
            "by_bowl_volume": {f"{b}/{v}": block([r for r in rows if (r["bowl"], r["volume"]) == (b, v)])
                               for b, v in combos}}


def write_report(rows: list[dict], out_dir: Path, command: str) -> list[Path]:
    """report.md, results.json (rows and summary) and replay.png in `out_dir`."""
    out_dir = Path(out_dir)
    summary = summarize(rows)
    stamp = rows[0]["stamp"] if rows else {}
    (out_dir / "results.json").write_text(json.dumps({"command": command, "loop": stamp, "summary": summary,
                                                      "rows": rows}, indent=1))
    lines = [f"# Replay of recorded successful episodes ({stamp.get('executor')} executor, "
             f"{stamp.get('joints')})", "", f"    {command}", "",
             "| episodes | success (Wilson 95 %) | grains within 20 % | replayed / recorded grains (median) | "
             "peak filtered force N | protective stops |", "|---|---|---|---|---|---|"]
    for label, b in [("all", summary["all"]), *summary["by_bowl_volume"].items()]:
        lo, hi = b["wilson95"]
        lines.append(f"| {label} ({b['n']}) | {b['success']}/{b['n']} ({lo:.0%}–{hi:.0%}) | "
                     f"{b['grains_within_20pct']}/{b['n']} | {b['grains_ratio_median']:.2f} | "
                     f"{b['peak_force_max']:.0f} | {b['protective_stops']} |")
    failed = [r for r in rows if not r["success"]]
    if failed:
        lines += ["", "Failed replays: " + ", ".join(f"{r['key']} ({r['grains']} grains, recorded "
                                                     f"{r['recorded_grains']})" for r in failed)]
    (out_dir / "report.md").write_text("\n".join(lines) + "\n")
    return [out_dir / "report.md", out_dir / "results.json", _plot(rows, out_dir / "replay.png", stamp)]


def _plot(rows: list[dict], path: Path, stamp: dict) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 5))
    top = max([r["recorded_grains"] for r in rows] + [r["grains"] for r in rows] + [10])
    ax.fill_between([0, top], [0, top * (1 - GRAIN_TOLERANCE)], [0, top * (1 + GRAIN_TOLERANCE)], color="0.9",
                    label="within 20 %")
    for volume, marker in (("high", "o"), ("low", "s")):
        for success, colour in ((True, "tab:green"), (False, "tab:red")):
            sel = [r for r in rows if r["volume"] == volume and r["success"] == success]
            if sel:
                ax.scatter([r["recorded_grains"] for r in sel], [r["grains"] for r in sel], c=colour, marker=marker,
                           s=22, label=f"{volume} volume, {'success' if success else 'failure'}")
    ax.axhline(5, color="0.5", lw=0.8, ls="--")
    ax.set_xlabel("grains in the spoon, recorded")
    ax.set_ylabel("grains in the spoon, replayed")
    ax.set_title(f"Replayed demonstrations ({stamp.get('executor')} executor)")
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


