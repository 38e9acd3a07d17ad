"""Comparing policies over bowl positions: trials, per-position figures, report, results, heatmap.

A *case* is one policy at one bowl placement with one seed (bowl and volume alternate with the
trial index). Every finished case is written to `DIR/cases/<name>.json`, so an interrupted
comparison resumes with the cases it has not run; cases run in parallel worker processes, each
loading the checkpoints once.

Each case file holds the case's *stamp* (`case_stamp`): the case (policy, position, trial, bowl,
volume, seed), the cell it ran in (bowl_xy in metres, physics, camera), the loop's configuration
(rates, limits) and, for the learned and hybrid policies, the prediction horizon and the SHA-256
weight fingerprints of the DCAE and LSTM. A case file is reused only when its stamp equals the
current one; otherwise `run_cases` refuses, naming the first differences, unless `overwrite=True`
(`compare --overwrite`), which reruns exactly the cases that differ.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
from collections import defaultdict
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from workbench.errors import UserError
from workbench.execution.learned import DEFAULT_HORIZON_S
from workbench.execution.loop import LoopConfig
from workbench.resume import describe, differences, normalized
from workbench.sim.layout import GRID_SIZE, NAMED_POSITIONS, grid_cell_xy
from workbench.sim.safety import SafetyConfig

COMBINATIONS = (("yellow", "high"), ("green", "low"), ("yellow", "low"), ("green", "high"))


@dataclass(frozen=True)
class Case:
    policy: str
    position: str  # "s1".."s7" or "grid_I_J"
    trial: int
    bowl: str
    volume: str
    seed: int

    @property
    def name(self) -> str:
        return f"{self.policy}__{self.position}__{self.trial:02d}"

    def cell_kwargs(self) -> dict:
        where = ({"position": self.position} if self.position in NAMED_POSITIONS
                 else {"grid_cell": tuple(int(v) for v in self.position.split("_")[1:])})
        return {"bowl": self.bowl, "volume": self.volume, "seed": self.seed, **where}


def grid_positions(step: int = 1) -> list[str]:
    """Grid cells as position names, every `step`-th cell in each direction (1 = all 100)."""
    if step < 1:
        raise UserError(f"grid step must be at least 1 (got {step})")
    return [f"grid_{i}_{j}" for i in range(0, GRID_SIZE, step) for j in range(0, GRID_SIZE, step)]


def make_cases(policies: list[str], positions: list[str], trials: int, base_seed: int = 0) -> list[Case]:
    if trials < 1:
        raise UserError(f"trials must be at least 1 (got {trials})")
    for p in positions:
        if p not in NAMED_POSITIONS and not p.startswith("grid_"):
            raise UserError(f"unknown position {p!r}: use s1..s7 or grid_I_J")
    cases = []
    for policy in policies:
        for k, position in enumerate(positions):
            for trial in range(trials):
                bowl, volume = COMBINATIONS[(trial + k) % len(COMBINATIONS)]
                cases.append(Case(policy, position, trial, bowl, volume, seed=base_seed + 1000 * trial + k))
    return cases


# --- running ---------------------------------------------------------------------------------------
_WORKER: dict = {}


def _init_worker(dcae: str | None, lstm: str | None, loop: LoopConfig, horizon_s: float) -> None:
    os.environ["OMP_NUM_THREADS"] = "1"
    _WORKER.update(dcae=dcae, lstm=lstm, loop=loop, horizon_s=horizon_s, policies={})


def _policy(name: str, calibration):
    """The worker's policy `name` for a camera `calibration` (frozen: the same in every cell), built once."""
    from workbench.execution.build import make_policy

    cache = _WORKER["policies"]
    key = (name, calibration)
    if key not in cache:
        cache[key] = make_policy(name, calibration, _WORKER["dcae"], _WORKER["lstm"], horizon_s=_WORKER["horizon_s"])
    return cache[key]


def run_case(case: Case, out_dir: str, stamp: dict | None = None) -> dict:
    """Run one case (in a worker) and write its JSON (with `stamp`, see `case_stamp`); returns the row."""
    from workbench.execution.loop import run_episode
    from workbench.sim.cell import CellConfig, ScoopCell

    with ScoopCell(CellConfig(**case.cell_kwargs())) as cell:
        policy = _policy(case.policy, cell.camera.calibration)
        result = run_episode(cell, policy, _WORKER["loop"])
        truth = cell.bowl_xy
    row = {**asdict(case), "success": result.outcome.success, "grains": result.outcome.in_spoon,
           "spilled": result.outcome.spilled, "duration": result.duration, "learned_share": result.learned_share,
           "fallbacks": sum(1 for s in result.switches if s["to_policy"] == "planner"),
           "switches": result.switches, "latency_ms": result.latency_ms["mean"],
           "real_time_factor": result.real_time_factor, "bowl_xy": list(truth),
           "peak_force": result.safety["peak_force"], "time_above_limit": result.safety["time_above_limit"],
           "protective_stops": len(result.safety["protective_stops"])}
    if "estimate" in result.info:
        est = result.info["estimate"]["xy"]
        row["perception_error_m"] = float(np.hypot(est[0] - truth[0], est[1] - truth[1]))
    if stamp is not None:
        row["stamp"] = stamp
    path = Path(out_dir) / "cases" / f"{case.name}.json"
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(row, indent=1))
    os.replace(tmp, path)  # a case is recorded whole or not at all
    return row


def _run_star(args) -> dict:
    runner, *rest = args
    return runner(*rest)


def checkpoint_fingerprints(dcae: Path | None, lstm: Path | None) -> dict[str, str]:
    """The SHA-256 weight fingerprints {"lstm", "dcae"} the learned policies run with ({} without an LSTM).

    Read and checked by `learners.checkpoint.read_checkpoint` (no model is built), so a file that is not
    a checkpoint of the right kind, or a DCAE the LSTM was not trained on, is refused before any case
    runs. Without `dcae` the DCAE is the one the LSTM records.

    Raises:
        MissingFileError, CheckpointError (a UserError).
    """
    if lstm is None:
        return {}
    from learners.checkpoint import CheckpointError, read_checkpoint

    raw = read_checkpoint(lstm, "lstm")
    trained_on = raw.get("dcae", {}).get("fingerprint") if isinstance(raw.get("dcae"), dict) else None
    if not isinstance(trained_on, str):
        raise CheckpointError(f"{lstm} does not record the DCAE it was trained on; retrain it")
    if dcae is None:
        return {"lstm": raw["fingerprint"], "dcae": trained_on}
    dcae_fp = read_checkpoint(dcae, "dcae")["fingerprint"]
    if dcae_fp != trained_on:
        raise CheckpointError(f"LSTM {lstm} was trained on DCAE {trained_on[:12]}, but --dcae {dcae} is "
                              f"{dcae_fp[:12]}; pass the DCAE it was trained with (or leave --dcae out)")
    return {"lstm": raw["fingerprint"], "dcae": dcae_fp}


def case_stamp(case: Case, loop: LoopConfig, horizon_s: float, fingerprints: dict[str, str]) -> dict:
    """Everything that determines a case's result, JSON-normalised: the case, its cell (with the resolved
    bowl_xy, m), the loop's configuration and, for learned / hybrid, the horizon (s) and the checkpoints'
    fingerprints (a planner case does not depend on them, so a new LSTM keeps its results)."""
    from workbench.sim.cell import CellConfig

    cell = CellConfig(**case.cell_kwargs())
    stamp = {"case": asdict(case), "cell": {**asdict(cell), "bowl_xy": list(cell.resolved_bowl_xy)},
             "loop": asdict(loop)}
    if case.policy != "planner":
        stamp.update(horizon_s=horizon_s, checkpoints=fingerprints)
    return normalized(stamp)


def _stored_stamp(path: Path) -> dict | None:
    try:
        row = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return row.get("stamp") if isinstance(row, dict) else None


def run_cases(cases: list[Case], out_dir: Path, dcae: Path | None, lstm: Path | None, workers: int = 1,
              tick_hz: float = LoopConfig.tick_hz, horizon_s: float = DEFAULT_HORIZON_S, progress=None,
              overwrite: bool = False, safety: SafetyConfig | None = None, runner=None,
              stamp_extra: dict | None = None) -> list[dict]:
    """Run every case not yet in `out_dir/cases/`; returns the rows of `cases` (reused and new).

    `safety`: the protective stop (default `SafetyConfig()`, 150 N); part of the loop, so of the stamp.
    `runner`: what runs one case, `runner(case, out_dir, stamp) -> row`, writing the case file as
    `run_case` does (default `run_case`; a module-level function, so worker processes can import it);
    `stamp_extra`: what else determines such a runner's rows, added to every stamp (another evaluation's
    case files are then refused instead of reused).

    A case file is reused only when its stamp (`case_stamp`) equals this run's.

    Raises:
        UserError: a case file of `out_dir` was run with other inputs (naming the case and the fields
            that differ) and `overwrite` is False; with `overwrite` those cases are run again.
    """
    if workers < 1:
        raise UserError(f"workers must be at least 1 (got {workers})")
    out_dir = Path(out_dir)
    # Checkpoints are read (and refused when bad) before anything is created or run.
    fingerprints = checkpoint_fingerprints(dcae, lstm)
    loop = LoopConfig(tick_hz=tick_hz, safety=safety or SafetyConfig())  # every loop parameter is in the stamp
    stamps = {c.name: case_stamp(c, loop, horizon_s, fingerprints) for c in cases}
    if stamp_extra:
        stamps = {name: {**stamp, **normalized(stamp_extra)} for name, stamp in stamps.items()}
    (out_dir / "cases").mkdir(parents=True, exist_ok=True)
    todo, stale = [], []
    for c in cases:
        path = out_dir / "cases" / f"{c.name}.json"
        if not path.exists():
            todo.append(c)
            continue
        stored = _stored_stamp(path)
        diffs = (["no stamp: recorded by an older workbench or damaged"] if stored is None
                 else differences(stored, stamps[c.name]))
        if diffs:
            stale.append((c, diffs))
    if stale and not overwrite:
        case, diffs = stale[0]
        raise UserError(f"{out_dir} holds {len(stale)} case(s) run with other inputs, e.g. {case.name}: "
                        f"{describe(diffs)}; use another --out, or --overwrite to rerun the cases that differ")
    todo += [c for c, _ in stale]
    init = (None if dcae is None else str(dcae), None if lstm is None else str(lstm), loop, horizon_s)
    bar = progress(total=len(cases), initial=len(cases) - len(todo), desc="scoops", unit="run") if progress else None
    jobs = [(runner or run_case, c, str(out_dir), stamps[c.name]) for c in todo]
    pool = None
    try:
        if workers == 1 or len(todo) <= 1:
            _init_worker(*init)
            iterator = map(_run_star, jobs)
        else:
            pool = mp.get_context("spawn").Pool(min(workers, len(todo)), initializer=_init_worker, initargs=init)
            iterator = pool.imap_unordered(_run_star, jobs)
        for row in iterator:
            if bar is not None:
                bar.set_postfix(last=f"{row['policy']}@{row['position']}", ok=row["success"])
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
        if pool is not None:
            pool.terminate()
            pool.join()
    wanted = {c.name for c in cases}
    return [json.loads(p.read_text()) for p in sorted((out_dir / "cases").glob("*.json")) if p.stem in wanted]


# --- summarising -----------------------------------------------------------------------------------
def summarize(rows: list[dict]) -> dict:
    """{policy: {position: figures}} plus an "all" entry per policy."""
    groups: dict = defaultdict(lambda: defaultdict(list))
    for r in rows:
        groups[r["policy"]][r["position"]].append(r)
        groups[r["policy"]]["all"].append(r)
    out: dict = {}
    for policy, by_pos in groups.items():
        out[policy] = {}
        for pos, rs in by_pos.items():
            out[policy][pos] = {
                "trials": len(rs), "success_rate": float(np.mean([r["success"] for r in rs])),
                "grains": float(np.mean([r["grains"] for r in rs])),
                "duration": float(np.mean([r["duration"] for r in rs])),
                "learned_share": float(np.mean([r["learned_share"] for r in rs])),
                "fallbacks": int(sum(r["fallbacks"] for r in rs)),
                # rows written before the protective stop existed have no force figures
                "peak_force": float(max(r.get("peak_force", 0.0) for r in rs)),
                "protective_stops": int(sum(r.get("protective_stops", 0) for r in rs)),
            }
    return out


def _sort_key(position: str):
    if position == "all":
        return (2, 0, 0)
    if position.startswith("grid_"):
        _, i, j = position.split("_")
        return (1, int(i), int(j))
    return (0, int(position[1:]), 0)


def write_report(rows: list[dict], out_dir: Path, title: str = "Learned vs hybrid execution") -> dict:
    """Write report.md, results.json and heatmap.png; returns the summary."""
    out_dir = Path(out_dir)
    summary = summarize(rows)
    (out_dir / "results.json").write_text(json.dumps({"summary": summary, "cases": rows}, indent=1))
    lines = [f"# {title}", "", f"{len(rows)} scoops. Success: at least 5 grains in the spoon after lifting "
             "5 cm and holding 1 s. Learned share: prediction ticks under the learned policy. Peak force: the "
             "slave's filtered wrist force (N), the largest over the trials; protective stops: their total "
             "(docs/execution.md).", ""]
    lines += ["| policy | position | trials | success | grains/scoop | duration s | learned share | fallbacks |"
              " peak force N / protective stops |",
              "|---|---|---|---|---|---|---|---|---|"]
    for policy in sorted(summary):
        for pos in sorted(summary[policy], key=_sort_key):
            s = summary[policy][pos]
            name = f"**{pos}**" if pos == "all" else pos
            lines.append(f"| {policy} | {name} | {s['trials']} | {100 * s['success_rate']:.0f} % | {s['grains']:.1f} |"
                         f" {s['duration']:.1f} | {100 * s['learned_share']:.0f} % | {s['fallbacks']} |"
                         f" {s['peak_force']:.0f} / {s['protective_stops']} |")
    errors = [r["perception_error_m"] for r in rows if "perception_error_m" in r]
    if errors:
        lines += ["", f"Perception (planner takes): mean bowl error {1000 * np.mean(errors):.1f} mm, "
                      f"max {1000 * np.max(errors):.1f} mm over {len(errors)} estimates."]
    switches = [(r["policy"], r["position"], s) for r in rows for s in r.get("switches", [])]
    if switches:
        lines += ["", "## Switches", ""]
        lines += [f"- {p} at {pos}: t={s['t']:.1f} s {s['from_policy']} -> {s['to_policy']}: {s['reason']}"
                  for p, pos, s in switches[:50]]
    if write_heatmap(rows, out_dir / "heatmap.png"):
        lines += ["", "![success over the grid](heatmap.png)"]
    (out_dir / "report.md").write_text("\n".join(lines) + "\n")
    return summary


def write_heatmap(rows: list[dict], path: Path) -> bool:
    """Success rate over the 10x10 grid (and the named positions as markers), one panel per policy."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    policies = sorted({r["policy"] for r in rows})
    if not policies:
        return False
    fig, axes = plt.subplots(1, len(policies), figsize=(4.8 * len(policies), 4), squeeze=False, layout="constrained")
    for ax, policy in zip(axes[0], policies, strict=True):
        grid = np.full((GRID_SIZE, GRID_SIZE), np.nan)
        counts = defaultdict(list)
        for r in rows:
            if r["policy"] == policy and r["position"].startswith("grid_"):
                counts[r["position"]].append(r["success"])
        for pos, ok in counts.items():
            _, i, j = pos.split("_")
            grid[int(i), int(j)] = np.mean(ok)
        x0, y0 = grid_cell_xy(0, 0)
        x1, y1 = grid_cell_xy(GRID_SIZE - 1, GRID_SIZE - 1)
        half = (x1 - x0) / (GRID_SIZE - 1) / 2
        im = ax.imshow(grid.T, origin="lower", vmin=0, vmax=1, cmap="RdYlGn",
                       extent=(x0 - half, x1 + half, y0 - half, y1 + half))
        for name, (x, y) in NAMED_POSITIONS.items():
            ok = [r["success"] for r in rows if r["policy"] == policy and r["position"] == name]
            color = "white" if not ok else ("green" if np.mean(ok) >= 0.5 else "red")
            ax.scatter([x], [y], s=90, c=color, edgecolors="black")
            ax.annotate(name, (x, y), textcoords="offset points", xytext=(6, 4), fontsize=8)
        ax.set_title(f"{policy}: success rate")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    fig.colorbar(im, ax=axes[0].tolist(), shrink=0.8)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True
