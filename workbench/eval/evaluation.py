"""Comparing policies over bowl positions: the cases and running them (the report: `workbench.eval.report`).

A *case* is one policy at one bowl placement with one seed (bowl and volume alternate with the
trial index; every policy gets the same seed at a position and trial, so the policies are compared
on the same cells). Every finished case is written to `DIR/cases/<name>.json`, so an interrupted
comparison resumes with the cases it has not run; cases run in parallel worker processes, each
loading the checkpoints once.

Each case file holds the case's *stamp* (`case_stamp`): the case (policy, position, trial, bowl,
volume, seed), the cell it ran in (bowl_xy in metres, physics, camera), the loop's configuration
(rates, limits) and, for the learned and hybrid policies, the prediction horizon and the SHA-256
weight fingerprints of the DCAE and LSTM; for a hybrid, its gate (mode, margin, persistence, signals).
A case file is reused only when its stamp equals the current one; otherwise `run_cases` refuses, naming
the first differences, unless `overwrite=True` (`compare --overwrite`), which reruns exactly the cases
that differ.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from learners.episodes.child import fork_call
from workbench.errors import UserError
from workbench.eval.report import summarize, write_report  # noqa: F401 - their home before the split
from workbench.execution.gate import GateSettings, load_settings, split_policy
from workbench.execution.learned import DEFAULT_HORIZON_S
from workbench.execution.loop import LoopConfig
from workbench.raypool import actor_results, import_ray
from workbench.resume import describe, differences, normalized
from workbench.sim.layout import GRID_SIZE, position_cell
from workbench.sim.safety import SafetyConfig

COMBINATIONS = (("yellow", "high"), ("green", "low"), ("yellow", "low"), ("green", "high"))
BACKENDS = ("local", "ray")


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
        return {"bowl": self.bowl, "volume": self.volume, "seed": self.seed, **position_cell(self.position)}


def grid_positions(step: int = 1) -> list[str]:
    """Grid cells as position names, every `step`-th cell in each direction (1 = all 100)."""
    if step < 1:
        raise UserError(f"grid step must be at least 1 (got {step})")
    return [f"grid_{i}_{j}" for i in range(0, GRID_SIZE, step) for j in range(0, GRID_SIZE, step)]


def make_cases(policies: list[str], positions: list[str], trials: int, base_seed: int = 0) -> list[Case]:
    """Every policy at every position for `trials` seeds: trial k at the i-th position runs with seed
    base_seed + 1000 k + i (the same for every policy) and the k + i-th bowl / volume of COMBINATIONS."""
    if trials < 1:
        raise UserError(f"trials (seeds) must be at least 1 (got {trials})")
    if len(set(positions)) != len(positions):
        raise UserError(f"positions repeat ({', '.join(sorted({p for p in positions if positions.count(p) > 1}))}): "
                        "name each once (more seeds: --seeds)")
    for p in positions:
        position_cell(p)
    # Seed-major, then position, then policy: a long comparison stopped part-way has every policy at the
    # same cells (a pairwise comparison) and whole seeds over the grid, not some policies and not others.
    cases = []
    for trial in range(trials):
        for k, position in enumerate(positions):
            bowl, volume = COMBINATIONS[(trial + k) % len(COMBINATIONS)]
            for policy in policies:
                cases.append(Case(policy, position, trial, bowl, volume, seed=base_seed + 1000 * trial + k))
    return cases


# --- running ---------------------------------------------------------------------------------------
_WORKER: dict = {}


def _init_worker(dcae: str | None, lstm: str | None, loop: LoopConfig, horizon_s: float,
                 pretrained: dict[str, str] | None = None) -> None:
    os.environ["OMP_NUM_THREADS"] = "1"
    _WORKER.update(dcae=dcae, lstm=lstm, loop=loop, horizon_s=horizon_s, policies={}, pretrained=pretrained or {})


def _close_policies() -> None:
    """Close the policies this process built for its cases (their planning worlds), and forget them. (A custom
    runner may keep other things in the cache: what has no `close` is only forgotten.)"""
    for policy in _WORKER.get("policies", {}).values():
        if callable(getattr(policy, "close", None)):
            policy.close()
    _WORKER["policies"] = {}


def _policy(name: str, calibration, task: str):
    """The worker's policy `name` for a camera `calibration` (frozen: the same in every cell), built once (a LeRobot
    policy once per language instruction `task`, which the others do not read)."""
    from workbench.execution.build import make_policy

    cache = _WORKER["policies"]
    pretrained = _WORKER["pretrained"].get(name)
    key = (name, calibration, task if pretrained else "")
    if key not in cache:
        cache[key] = make_policy(name, calibration, _WORKER["dcae"], _WORKER["lstm"], horizon_s=_WORKER["horizon_s"],
                                 pretrained=pretrained, task=task)
    return cache[key]


def run_case(case: Case, out_dir: str, stamp: dict | None = None) -> dict:
    """Run one case (in a worker) and write its JSON (with `stamp`, see `case_stamp`); returns the row."""
    from workbench.sim.cell import CellConfig, ScoopCell

    with ScoopCell(CellConfig(**case.cell_kwargs())) as cell:
        return run_case_in(cell, case, out_dir, stamp)


def case_policy(case: Case, cell):
    """The worker's policy for `case` in `cell` (built on first use, then cached: `_policy`)."""
    from workbench.data.lerobot_names import task_of

    return _policy(case.policy, cell.camera.calibration, task_of(case.bowl, case.volume))


def run_case_in(cell, case: Case, out_dir: str, stamp: dict | None = None) -> dict:
    """`run_case` in a built, settled `cell` of the case's configuration (`CellConfig(**case.cell_kwargs())`)."""
    from workbench.execution.loop import run_episode

    result = run_episode(cell, case_policy(case, cell), _WORKER["loop"])
    truth = cell.bowl_xy
    row = {**asdict(case), "success": result.outcome.success, "grains": result.outcome.in_spoon,
           "spilled": result.outcome.spilled, "duration": result.duration, "learned_share": result.learned_share,
           "fallbacks": sum(1 for s in result.switches if s["to_policy"] == "planner"),
           "switches": result.switches, "latency_ms": result.latency_ms["mean"],
           "real_time_factor": result.real_time_factor, "bowl_xy": list(truth),
           "peak_force": result.safety["peak_force"], "time_above_limit": result.safety["time_above_limit"],
           "protective_stops": len(result.safety["protective_stops"])}
    if "gate" in result.info:
        row["gate"] = result.info["gate"]
    if "payload_n" in result.info:
        row["payload_n"] = result.info["payload_n"]
    if result.info.get("failure"):
        row["planner_failure"] = result.info["failure"]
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


# --- one settle for every policy of a cell -----------------------------------------------------------------
# Build a cell and settle its barley once, then run each of its cases in a forked child that starts from that
# state exactly as it stands (the last case in the cell itself).
#
# Every policy of a comparison runs at the same cell (bowl, volume, position, seed: `make_cases`), and building
# and settling a cell is up to a sixth of a scoop (0.1-1 s). A settle is deterministic, so each case run this way
# starts from the very state its own fresh cell would have reached: the same memory, PyBullet's contact caches and
# solver order included, which a restore from a saved state does not give back (docs/benchmarks.md, "settled
# barley, cached").
# The results are the same bit for bit as a fresh cell per case (tests/workbench/execution/test_execution.py), so
# nothing in a case's stamp changes. The policies are built in the parent first, so every child gets them
# loaded; what a child changes (its cell, its policy's state) ends with it.
#
# Linux only (fork); elsewhere each case builds its own cell (`run_case`), as `run_cases` does for a lone case.


def can_share_cells() -> bool:
    """True where a settled cell can be forked (Linux: fork is safe with the libraries loaded here)."""
    return hasattr(os, "fork") and sys.platform.startswith("linux")


def cell_groups(cases: list[Case]) -> list[list[Case]]:
    """The cases grouped by the cell they run in (first-seen order, the cases' order inside a group)."""
    groups: dict[tuple, list[Case]] = {}
    for case in cases:
        groups.setdefault(tuple(sorted(case.cell_kwargs().items())), []).append(case)
    return list(groups.values())


def run_case_group(cases: list[Case], out_dir: str, stamps: list[dict | None]) -> list[dict]:
    """`run_case` for every case of one cell (`cell_groups`), that cell settled once; returns their rows."""
    if not can_share_cells():
        return [run_case(case, out_dir, stamp) for case, stamp in zip(cases, stamps, strict=True)]
    from planners.timing import preload
    from workbench.sim.cell import CellConfig, ScoopCell

    preload()  # what the planning policies import on first use: once here, not in every child
    with ScoopCell(CellConfig(**cases[0].cell_kwargs())) as cell:
        for case in cases:
            case_policy(case, cell)  # loaded once, here: every child starts with it
        *forked, last = zip(cases, stamps, strict=True)
        rows = [fork_call(lambda case=case, stamp=stamp: run_case_in(cell, case, out_dir, stamp))
                for case, stamp in forked]
        # The last case runs here, in the cell the others started from: one fork fewer, and what its policy
        # builds on first use (caches, kernels) is then built for the next group's children too.
        return [*rows, run_case_in(cell, last[0], out_dir, last[1])]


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


def case_stamp(case: Case, loop: LoopConfig, horizon_s: float, fingerprints: dict[str, str],
               gate: GateSettings | None = None, risk: dict | None = None,
               pretrained: dict[str, str] | None = None) -> dict:
    """Everything that determines a case's result, JSON-normalised: the case, its cell (with the resolved
    bowl_xy, m), the loop's configuration and, for learned / hybrid, the horizon (s) and the checkpoints'
    fingerprints (a planner case does not depend on them, so a new LSTM keeps its results); for a gated
    policy its gate (`GateSettings.stamp`: a new selection reruns the confidence gate, not the placement one) and
    its payload check; for the risk gate, `risk` (`workbench.eval.risk.risk_stamp`); for a LeRobot policy (a name of
    `pretrained`: {name: fingerprint}) its files' fingerprint in place of the LSTM's."""
    from workbench.sim.cell import CellConfig

    cell = CellConfig(**case.cell_kwargs())
    stamp = {"case": asdict(case), "cell": {**asdict(cell), "bowl_xy": list(cell.resolved_bowl_xy)},
             "loop": asdict(loop)}
    if case.policy in (pretrained or {}):  # a LeRobot policy: its own files, not the LSTM's
        stamp.update(horizon_s=horizon_s, checkpoints={"lerobot": pretrained[case.policy]})
    elif case.policy != "planner":
        stamp.update(horizon_s=horizon_s, checkpoints=fingerprints)
    mode = split_policy(case.policy)[1]
    if mode is not None:  # a gated policy: its gate, and the payload check every mode runs (with its retry)
        from workbench.execution.payload import DEFAULT_PAYLOAD, RETRY_S

        stamp["gate"] = (gate or GateSettings()).stamp(mode)
        if mode == "risk":  # the risk model's weights and threshold decide the run
            stamp["gate"]["risk"] = risk
        stamp["payload_check"] = {**DEFAULT_PAYLOAD.stamp(), "retry_s": RETRY_S}
    return normalized(stamp)


def _stored_stamp(path: Path) -> dict | None:
    try:
        row = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return row.get("stamp") if isinstance(row, dict) else None


def close_progress_and_pool(bar, pool) -> None:
    """End a parallel evaluation: close its progress bar and stop its worker processes (either may be None)."""
    if bar is not None:
        bar.close()
    if pool is not None:
        pool.terminate()
        pool.join()


def run_cases(cases: list[Case], out_dir: Path, dcae: Path | None, lstm: Path | None, workers: int = 1,
              tick_hz: float = LoopConfig.tick_hz, horizon_s: float = DEFAULT_HORIZON_S, progress=None,
              overwrite: bool = False, safety: SafetyConfig | None = None, runner=None,
              stamp_extra: dict | None = None, backend: str = "local",
              executor: str = LoopConfig.executor, pretrained: dict[str, Path] | None = None,
              share_cells: bool = True) -> list[dict]:
    """Run every case not yet in `out_dir/cases/`; returns the rows of `cases` (reused and new).

    `safety`: the protective stop (default `SafetyConfig()`, 150 N); `executor`: how targets reach the slave
    (`LoopConfig.executor`); both are part of the loop, so of the stamp.
    `runner`: what runs one case, `runner(case, out_dir, stamp) -> row`, writing the case file as
    `run_case` does (default `run_case`; a module-level function, so worker processes can import it);
    `stamp_extra`: what else determines such a runner's rows, added to every stamp (another evaluation's
    case files are then refused instead of reused). `backend`: "local" (`workers` processes; 1 runs here)
    or "ray" (`workers` Ray actors, each loading the checkpoints once; the cluster of RAY_ADDRESS when set,
    whose nodes must then share `out_dir`). `pretrained`: {policy name: folder} of the LeRobot policies among the
    cases (`workbench.execution.lerobot_policy`; compare names them lerobot-<type>). `share_cells`: run the cases
    of one cell (every policy at a position and seed) from one settle (`run_case_group`; the same rows,
    locally with the default runner on Linux; False builds a cell per case).

    A case file is reused only when its stamp (`case_stamp`) equals this run's; the gate settings are the
    LSTM's gate file's (`workbench.execution.gate.load_settings`).

    Raises:
        UserError: a case file of `out_dir` was run with other inputs (naming the case and the fields
            that differ) and `overwrite` is False; with `overwrite` those cases are run again.
    """
    if workers < 1:
        raise UserError(f"workers must be at least 1 (got {workers})")
    if backend not in BACKENDS:
        raise UserError(f"unknown backend {backend!r}: use local or ray")
    if backend == "ray":
        import_ray()  # before any work: an absent Ray is one line
    out_dir = Path(out_dir)
    # Checkpoints are read (and refused when bad) before anything is created or run.
    fingerprints = checkpoint_fingerprints(dcae, lstm)
    gate = load_settings(lstm, fingerprints.get("lstm")) if any(split_policy(c.policy)[1] for c in cases) else None
    # Every loop parameter is in the stamp.
    loop = LoopConfig(tick_hz=tick_hz, safety=safety or SafetyConfig(), executor=executor)
    risk = None
    if any(split_policy(c.policy)[1] == "risk" for c in cases):
        from workbench.execution.risk_file import risk_stamp

        risk = risk_stamp(lstm, fingerprints.get("lstm"))
    from workbench.execution.lerobot_policy import pretrained_fingerprint

    pretrained = {name: Path(folder) for name, folder in (pretrained or {}).items()}
    lerobot = {name: pretrained_fingerprint(folder) for name, folder in pretrained.items()}
    stamps = {c.name: case_stamp(c, loop, horizon_s, fingerprints, gate, risk, lerobot) for c in cases}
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
    init = (None if dcae is None else str(dcae), None if lstm is None else str(lstm), loop, horizon_s,
            {name: str(folder) for name, folder in pretrained.items()})
    bar = progress(total=len(cases), initial=len(cases) - len(todo), desc="scoops", unit="run") if progress else None
    # The cases of one cell in one job, which settles the cell once (`run_case_group`: the same rows).
    grouped = share_cells and runner is None and backend == "local" and can_share_cells()
    groups = cell_groups(todo) if grouped else [[c] for c in todo]
    jobs = [(run_case_group, group, str(out_dir), [stamps[c.name] for c in group]) if len(group) > 1 else
            (runner or run_case, group[0], str(out_dir), stamps[group[0].name]) for group in groups]
    pool = None
    try:
        if backend == "ray" and todo:
            iterator = actor_results(_CaseWorker, init, jobs, workers)
        elif workers == 1 or len(jobs) <= 1:
            _init_worker(*init)
            iterator = map(_run_star, jobs)
        else:
            pool = mp.get_context("spawn").Pool(min(workers, len(jobs)), initializer=_init_worker, initargs=init)
            iterator = pool.imap_unordered(_run_star, jobs)
        done = succeeded = 0
        for result in iterator:
            for row in result if isinstance(result, list) else [result]:  # a group's rows, or one case's
                done, succeeded = done + 1, succeeded + bool(row["success"])
                if bar is not None:  # as collect's bar: a running count over this run, and the last run
                    bar.set_postfix(success=f"{succeeded}/{done}", last=f"{row['policy']}@{row['position']} "
                                    f"{'success' if row['success'] else 'failure'}")
                    bar.update(1)
    finally:
        close_progress_and_pool(bar, pool)
        if backend != "ray" and pool is None:
            _close_policies()  # the ones built here: their worlds would otherwise outlive the run
    wanted = {c.name for c in cases}
    return [json.loads(p.read_text()) for p in sorted((out_dir / "cases").glob("*.json")) if p.stem in wanted]


# --- Ray ------------------------------------------------------------------------------------------
class _CaseWorker:
    """A Ray actor: one worker's settings and policy cache (`_init_worker`), its cases one after another."""

    def __init__(self, *init) -> None:
        _init_worker(*init)

    def run(self, job) -> dict:
        return _run_star(job)


