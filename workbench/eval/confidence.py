"""How well each confidence signal predicts that the learned policy fails (`workbench eval confidence`).

The learned policy runs alone at each position: cases as `compare` makes them (`evaluation.make_cases`),
run by `evaluation.run_cases` with `record_case` as the runner, so resumable (`DIR/cases/`, stamped),
parallel and loading the checkpoints once per worker. A run records, at every prediction tick (10 Hz),
t, every signal the predictor emits (`prediction.confidence.signals`, whatever their names, plus
`force`: the low-passed wrist force the hybrid's force check uses, unless the predictor emits one)
and the spoon tip; at every control tick (30 Hz) the spoon head's pose, for the miss moment.

Scoring (`score_runs`): a run fails by the physical outcome (`workbench.sim.outcome`, what `compare`
uses). With a risk model beside the LSTM (`workbench eval risk --save`), `risk` is scored too: the model replayed
over the recorded ticks, as the hybrid's risk gate computes it online. A signal's value for a run is its maximum
over the first `window_s` seconds; its AUROC says how
well that value ranks failed runs above successful ones. Its threshold (the calibrated `Threshold.high`)
is crossed at the first tick within the window above it; the lead time is the miss moment (`miss_moment`)
minus that tick (positive: warned before). The hybrid's placement rule is scored the same way (kind
"rule"): its value is the distance from the bowl perceived at the first tick to the nearest demonstrated
bowl position, its threshold `hybrid.DEFAULT_MAX_OFFSET` (2 cm), its crossing at t = 0.
"""

from __future__ import annotations

import datetime
import json
import os
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from learners.confidence import force_magnitudes
from learners.episodes.spec import DEFAULT_RATE_HZ
from workbench.errors import UserError
from workbench.eval.roc import auroc, roc_curve
from workbench.execution.hybrid import DEFAULT_MAX_OFFSET
from workbench.execution.policy import Action, Observation, Policy
from workbench.sim import geometry
from workbench.sim.geometry import BOWLS, BowlShape
from workbench.sim.layout import NAMED_POSITIONS

# In every case file's stamp: a case file of `compare` (no per-tick records) is refused, not reused.
STAMP_EXTRA = {"evaluation": "confidence", "record_version": 1}
RULE = "placement"
# A cup pressing on the rim sits PyBullet's contact margin above it, and the sampled outline may miss
# the touching point by a few mm: 5 mm of clearance.
MISS_CLEARANCE_M = 0.005
OUTLINE_POINTS = 16


# --- recording (in a worker process) ---------------------------------------------------------------
class _Recorder(Policy):
    """The learned policy, unchanged, plus a record of each tick (t, signals, spoon tip) and, at the
    first tick, the bowl as the hybrid's placement check perceives it."""

    name = "learned"

    def __init__(self, learned, camera, tip):
        super().__init__()
        self.learned, self.camera, self.tip = learned, camera, tip
        self.reset()

    def reset(self) -> None:
        self.learned.reset()
        self.ticks: list[dict] = []
        self.wrenches: list[np.ndarray] = []
        self.contact: list[float | None] = []
        self.perceived_xy = None

    def act(self, observation: Observation) -> Action:
        if not self.ticks:
            self.perceived_xy = _perceive_bowl(observation, self.camera)
        action = self.learned.act(observation)
        self.ticks.append({"t": round(float(observation.t), 4), "tip": np.round(self.tip(), 4).tolist(),
                           "signals": {k: float(v) for k, v in action.info["signals"].items()}})
        self.wrenches.append(np.asarray(observation.ft, dtype=float))
        self.contact.append(None if observation.contact_force is None
                            else float(np.linalg.norm(observation.contact_force[:3])))
        return action

    def finished_ticks(self) -> list[dict]:
        """The ticks, with `force` (N) added as the hybrid's force check reads it when the predictor has none: the
        loop's filtered contact force for a checkpoint calibrated on it, else the wrist F/T low-passed."""
        if self.ticks and not any("force" in tick["signals"] for tick in self.ticks):
            calibrated = self.learned.predictor.calibration.get("force")
            on_contact = (calibrated is not None and calibrated.params.get("quantity") == "contact_force"
                          and None not in self.contact)
            forces = self.contact if on_contact else force_magnitudes(np.array(self.wrenches), DEFAULT_RATE_HZ)
            for tick, force in zip(self.ticks, forces, strict=True):
                tick["signals"]["force"] = float(force)
        return self.ticks


def _perceive_bowl(observation: Observation, camera) -> list[float] | None:
    """The bowl's (x, y) as `HybridPolicy._perceive_bowl` finds it (None: perception found none)."""
    from workbench.perception.bowl import PerceptionError, locate_bowl

    try:
        return [float(v) for v in locate_bowl(observation.rgb, observation.depth, camera).xy]
    except PerceptionError:
        return None


def _worker_policy():
    """The worker's learned policy, built once (on `evaluation`'s worker settings), with every signal on:
    `load_predictor`'s defaults (MC dropout as calibrated), unlike the loop's `make_policy`."""
    from workbench.eval import evaluation

    cache = evaluation._WORKER["policies"]  # the worker state `run_cases` initialises in every process
    if "confidence" not in cache:
        from learners.predictor import load_predictor
        from workbench.execution.build import demonstrated_positions
        from workbench.execution.learned import LearnedPolicy

        settings = evaluation._WORKER
        predictor = load_predictor(settings["lstm"], settings["dcae"], threads=1)
        cache["confidence"] = (LearnedPolicy(predictor, horizon_s=settings["horizon_s"]),
                               {t.signal: t.high for t in predictor.calibration.thresholds},
                               [list(xy) for xy in demonstrated_positions(predictor.lstm.meta)])
    return cache["confidence"]


def _head_pose(cell) -> list[float]:
    """The spoon head frame: origin (the cup's floor centre) and its x (along the handle, outward) and
    y axes, world frame: 9 numbers."""
    m = cell.slave.tcp_matrix()
    return [*m[:3, 3], *m[:3, 0], *m[:3, 1]]


def record_case(case, out_dir: str, stamp: dict | None = None) -> dict:
    """`evaluation.run_cases`' runner: run the learned policy in the case's cell, recording; write the case file."""
    from workbench.eval import evaluation
    from workbench.execution.loop import run_episode
    from workbench.sim.cell import CellConfig, ScoopCell

    learned, thresholds, demonstrated = _worker_policy()
    with ScoopCell(CellConfig(**case.cell_kwargs())) as cell:
        loop = evaluation._WORKER["loop"]

        def tip() -> np.ndarray:
            pose = np.array(_head_pose(cell))
            return pose[:3] + geometry.SPOON_CUP_HALF_LENGTH * pose[3:6]  # the cup's far end

        recorder = _Recorder(learned, cell.camera.calibration, tip)
        track = [[0.0, *_head_pose(cell)]]

        def on_tick(c, t, action) -> None:  # t: the tick's start; the pose is read at its end
            track.append([t + 1.0 / loop.tick_hz, *_head_pose(c)])

        result = run_episode(cell, recorder, loop, hooks=[on_tick])
        bowl_xy = list(cell.bowl_xy)
    row = {**asdict(case), "success": result.outcome.success, "grains": result.outcome.in_spoon,
           "spilled": result.outcome.spilled, "duration": result.duration, "learned_share": result.learned_share,
           "protective_stops": len(result.safety["protective_stops"]), "bowl_xy": bowl_xy,
           "thresholds": thresholds, "demonstrated_xy": demonstrated, "perceived_bowl_xy": recorder.perceived_xy,
           "ticks": recorder.finished_ticks(), "head_track": np.round(track, 4).tolist()}
    if stamp is not None:
        row["stamp"] = stamp
    path = Path(out_dir) / "cases" / f"{case.name}.json"
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(row))
    os.replace(tmp, path)  # a case is recorded whole or not at all
    return row


# --- the miss moment -------------------------------------------------------------------------------
def cup_outline(head: np.ndarray, points: int = OUTLINE_POINTS) -> np.ndarray:
    """World points `(T, 2 * points + 4, 3)` on the spoon cup's collision shape for head poses `(T, 9)`
    (origin, x axis, y axis, as `record_case` stores them): the bottom face of its floor plate, a
    64 x 50 mm rectangle whose corners stick out of the cup's ellipse (measured: the first contact with
    the rim at s4 is such a corner), and the edge of its opening, an ellipse (32 x 25 mm semi-axes) 18 mm
    up the opening normal. A cup on its side touches with either."""
    head = np.asarray(head, dtype=float).reshape(-1, 9)
    origin, x_axis, y_axis = head[:, None, :3], head[:, None, 3:6], head[:, None, 6:9]
    normal = np.cross(x_axis, y_axis)  # the head frame's z: the cup's opening normal
    a, b = geometry.SPOON_CUP_HALF_LENGTH, geometry.SPOON_CUP_HALF_WIDTH
    side = np.linspace(-1.0, 1.0, points // 4 + 1)
    plate = np.concatenate([np.stack([a * side, np.full_like(side, sign * b)], 1) for sign in (-1, 1)]
                           + [np.stack([np.full_like(side, sign * a), b * side], 1) for sign in (-1, 1)])
    angle = np.linspace(0.0, 2 * np.pi, points, endpoint=False)
    rim = np.stack([a * np.cos(angle), b * np.sin(angle)], 1)
    local = np.concatenate([np.column_stack([plate, np.full(len(plate), -geometry.SPOON_WALL)]),
                            np.column_stack([rim, np.full(len(rim), geometry.SPOON_CUP_DEPTH)])])[None, :, :, None]
    return origin + local[:, :, 0] * x_axis + local[:, :, 1] * y_axis + local[:, :, 2] * normal


def miss_moment(t, head, bowl_xy, bowl: BowlShape, failed: bool) -> tuple[float | None, str | None]:
    """When the spoon first misses the bowl: (t, "rim") or, for a failed run, (t, "lowest").

    "rim": the first pose where some point of the cup (`cup_outline`) is below the bowl's rim
    (its height above the table, `floor + depth`, plus `MISS_CLEARANCE_M`) while horizontally outside
    the rim's inner radius (`top_radius`) around the bowl's true axis: the cup comes down on the rim or
    beside the bowl, onto the table, instead of into it. A failed run that never does so gets the time
    of the cup's lowest point ("lowest": it went where it scooped nothing). A successful run without
    a rim miss gets (None, None).

    Args:
        t: `(T,)` seconds; head: `(T, 9)` spoon head poses; bowl_xy: the bowl's true (x, y), m.
    """
    t = np.asarray(t, dtype=float)
    if t.size == 0:
        return None, None
    pts = cup_outline(head)
    radial = np.hypot(pts[..., 0] - bowl_xy[0], pts[..., 1] - bowl_xy[1])
    low = pts[..., 2] < bowl.floor + bowl.depth + MISS_CLEARANCE_M
    hits = np.flatnonzero((low & (radial > bowl.top_radius)).any(axis=1))
    if hits.size:
        return float(t[hits[0]]), "rim"
    if failed:
        return float(t[np.argmin(pts[..., 2].min(axis=1))]), "lowest"
    return None, None


# --- scoring ---------------------------------------------------------------------------------------
def _placement_offset(row: dict) -> float | None:
    """The rule's value: metres from the perceived bowl to the nearest demonstrated position. A bowl
    perception does not find counts 0 (the hybrid then leaves the scoop to the learned policy)."""
    if not row.get("demonstrated_xy"):
        return None
    if row.get("perceived_bowl_xy") is None:
        return 0.0
    offsets = np.asarray(row["demonstrated_xy"], dtype=float) - np.asarray(row["perceived_bowl_xy"], dtype=float)
    return float(np.hypot(offsets[:, 0], offsets[:, 1]).min())


def run_miss(row: dict) -> tuple[float | None, str | None]:
    """`miss_moment` of a recorded run: its spoon track (`head_track`) against its true bowl."""
    track = np.asarray(row["head_track"], dtype=float).reshape(-1, 10)
    return miss_moment(track[:, 0], track[:, 1:], row["bowl_xy"], BOWLS[row["bowl"]], not row["success"])


def run_summary(row: dict, window_s: float) -> dict:
    """One run, scored: failed, miss (t, kind), and per signal (the rule included) its value (max over
    the first `window_s` s) and crossing (first tick in the window above the threshold, or None)."""
    failed = not row["success"]
    miss_t, miss_kind = run_miss(row)
    values, crossings = {}, {}
    ticks = [tick for tick in row["ticks"] if tick["t"] <= window_s + 1e-9]
    for name in sorted({k for tick in ticks for k in tick["signals"]}):
        series = [(tick["t"], tick["signals"][name]) for tick in ticks if name in tick["signals"]]
        values[name] = max(v for _, v in series)
        threshold = row["thresholds"].get(name)
        crossings[name] = next((t for t, v in series if threshold is not None and v > threshold), None)
    offset = _placement_offset(row)
    if offset is not None:
        values[RULE] = offset
        crossings[RULE] = 0.0 if offset > DEFAULT_MAX_OFFSET else None
    return {"name": f"{row['position']}__{row['trial']:02d}", "position": row["position"], "trial": row["trial"],
            "bowl": row["bowl"], "volume": row["volume"], "seed": row["seed"], "failed": failed,
            "grains": row["grains"], "protective_stops": row.get("protective_stops", 0), "miss_t": miss_t,
            "miss_kind": miss_kind, "values": values, "crossings": crossings}


def require_both_outcomes(rows: list[dict]) -> None:
    """UserError, one line naming what to add, unless some run failed and some succeeded."""
    failed = sum(not r["success"] for r in rows)
    if failed and failed < len(rows):
        return
    demonstrated = _named(rows[0].get("demonstrated_xy") or []) if rows else "none recorded"
    if not failed:
        raise UserError(f"all {len(rows)} learned runs succeeded: an AUROC needs at least one failing run; add "
                        f"positions away from the demonstrated ones ({demonstrated}): --grid-step 3 (every third "
                        f"grid cell) or grid cells such as grid_9_0 in --positions")
    raise UserError(f"all {len(rows)} learned runs failed: an AUROC needs at least one succeeding run; add the "
                    f"positions the LSTM was demonstrated at ({demonstrated}) to --positions, or more --trials")


def _named(xys: list) -> str:
    """Demonstrated bowl positions by name where one is within 1 mm, else as (x, y) m."""
    out = []
    for x, y in xys:
        name = next((n for n, (px, py) in NAMED_POSITIONS.items() if np.hypot(px - x, py - y) < 1e-3), None)
        out.append(name or f"({x:.3f}, {y:.3f}) m")
    return ", ".join(out) or "none recorded"


def score_runs(rows: list[dict], window_s: float) -> dict:
    """{"signals": [per signal, then the rule], "runs": [run_summary per run]}; see `score_signal`.

    Raises:
        UserError: no failing or no succeeding run (`require_both_outcomes`).
    """
    require_both_outcomes(rows)
    runs = [run_summary(r, window_s) for r in rows]
    thresholds = rows[0]["thresholds"]  # one LSTM (the stamps say so): the same thresholds in every row
    names = sorted({n for run in runs for n in run["values"]} - {RULE})
    signals = [score_signal(n, "signal", thresholds.get(n), runs) for n in names]
    if any(RULE in run["values"] for run in runs):
        signals.append(score_signal(RULE, "rule", DEFAULT_MAX_OFFSET, runs))
        unseen = sum(r.get("perceived_bowl_xy") is None for r in rows)
        if unseen:
            signals[-1]["note"] = f"perception found no bowl in {unseen} run(s): their value is 0 (the hybrid's choice)"
    return {"signals": signals, "runs": runs}


def score_signal(name: str, kind: str, threshold: float | None, runs: list[dict]) -> dict:
    """One signal's AUROC (failure = positive), ROC points, crossings and lead times over `runs`."""
    have = [run for run in runs if name in run["values"]]
    values = np.array([run["values"][name] for run in have], dtype=float)
    failed = np.array([run["failed"] for run in have], dtype=bool)
    entry = {"name": name, "kind": kind, "threshold": threshold, "runs": len(have),
             "failed_runs": int(failed.sum()), "succeeded_runs": int((~failed).sum()), "auroc": None, "roc": None}
    if failed.any() and (~failed).any():
        fpr, tpr, _ = roc_curve(values, failed)
        entry.update(auroc=auroc(values, failed), roc={"fpr": fpr.round(4).tolist(), "tpr": tpr.round(4).tolist()})
    else:
        entry["note"] = (f"no AUROC: {name} was recorded in {int(failed.sum())} failing and "
                         f"{int((~failed).sum())} succeeding runs")
    crossed = [run for run in have if run["crossings"].get(name) is not None]
    leads = [run["miss_t"] - run["crossings"][name] for run in crossed if run["failed"] and run["miss_t"] is not None]
    entry.update(crossings_failed=sum(run["failed"] for run in crossed),
                 crossings_succeeded=sum(not run["failed"] for run in crossed),
                 lead_time_s={"median": float(np.median(leads)) if leads else None, "count": len(leads),
                              "values": [round(v, 4) for v in leads]})
    return entry


# --- the evaluation and its files -------------------------------------------------------------------
OUTPUTS = ("confidence.json", "confidence.md", "roc.png", "eval_info.json")


def _check_cells(cases) -> None:
    """Every case's cell is valid (a grid cell on the grid), before anything is removed or run."""
    from workbench.sim.cell import CellConfig

    for case in cases:
        try:
            CellConfig(**case.cell_kwargs())
        except UserError:
            raise
        except ValueError:  # `grid_a_b`: not two whole numbers
            raise UserError(f"unknown position {case.position!r}: use s1..s7 or grid_I_J (0 <= I, J <= 9)") from None


def evaluate_confidence(lstm, dcae, positions: list[str], out_dir, trials: int = 1, seed: int = 0,
                        window_s: float | None = None, workers: int = 1, progress=None, overwrite: bool = False,
                        safety=None, run_horizon_s: float | None = None) -> dict:
    """Run (or resume) the learned runs, score them and write `OUTPUTS` into `out_dir`; returns the report.

    `window_s`: the T of "the maximum over the first T seconds" (default: the whole run); `run_horizon_s`:
    how long each learned run lasts (default `learned.DEFAULT_HORIZON_S`; part of the case stamps).
    The three files of an earlier evaluation in `out_dir` are removed once the checkpoints pass, and
    written again only when this one completes, confidence.json last and atomically: a folder with a
    confidence.json holds a finished evaluation.

    Raises:
        UserError: bad checkpoints (before anything runs), case files of other inputs (see `run_cases`),
            a window outside the run, or no failing / no succeeding run.
    """
    from workbench.eval.confidence_report import markdown_table, write_json_atomic, write_roc_figure
    from workbench.eval.eval_info import eval_info, write_eval_info
    from workbench.eval.evaluation import checkpoint_fingerprints, make_cases, run_cases
    from workbench.execution.learned import DEFAULT_HORIZON_S

    run_horizon_s = DEFAULT_HORIZON_S if run_horizon_s is None else run_horizon_s
    window_s = run_horizon_s if window_s is None else window_s
    if not 0 < window_s <= run_horizon_s:
        raise UserError(f"--horizon-s must be in (0, {run_horizon_s:g}] s, the learned run's length "
                        f"(got {window_s:g}); leave it out for the whole run")
    if workers < 1:
        raise UserError(f"--workers must be at least 1 (got {workers})")
    out_dir = Path(out_dir)
    cases = make_cases(["learned"], positions, trials, base_seed=seed)
    _check_cells(cases)
    fingerprints = checkpoint_fingerprints(dcae, lstm)  # refused here, before old results are removed
    for name in OUTPUTS:
        (out_dir / name).unlink(missing_ok=True)
    started = time.perf_counter()
    rows = run_cases(cases, out_dir, dcae, lstm, workers=workers, horizon_s=run_horizon_s, progress=progress,
                     overwrite=overwrite, safety=safety, runner=record_case, stamp_extra=STAMP_EXTRA)
    info = eval_info(rows, time.perf_counter() - started)
    from workbench.eval.risk import add_risk
    from workbench.execution.risk_file import load_risk, risk_path

    risk = load_risk(lstm, fingerprints.get("lstm"))
    if risk is not None:  # the learned risk signal, replayed over the recorded ticks as the hybrid computes it
        rows = add_risk(rows, risk, float(risk.info.get("horizon_s", run_horizon_s)))
    scored = score_runs(rows, window_s)
    report = {"format": "scoop-workbench/eval-confidence", "version": 1,
              "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
              "lstm": str(lstm), "dcae": None if dcae is None else str(dcae), "checkpoints": fingerprints,
              "risk": None if risk is None else {"model": str(risk_path(lstm)), **risk.info,
                                                 "threshold": risk.threshold},
              "positions": positions, "trials": trials, "seed": seed, "window_s": window_s,
              "run_horizon_s": run_horizon_s, "failure": "fewer than 5 grains in the spoon after lift-and-hold, "
              "or a second protective stop (workbench.sim.outcome)", "miss": {
                  "definition": "first control tick where a point of the cup's outline is below the rim + "
                                "clearance while outside the rim's inner radius (rim); else, for a failed run, "
                                "the cup's lowest point (lowest)", "clearance_m": MISS_CLEARANCE_M},
              "totals": {"runs": len(rows), "failed": sum(r["failed"] for r in scored["runs"]),
                         "succeeded": sum(not r["failed"] for r in scored["runs"]),
                         "misses": {kind: sum(r["miss_kind"] == kind for r in scored["runs"])
                                    for kind in ("rim", "lowest")}}, **scored, "eval_info": info}
    (out_dir / "confidence.md").write_text(markdown_table(report))
    write_eval_info(out_dir, info)
    write_roc_figure(report, out_dir / "roc.png")
    write_json_atomic(out_dir / "confidence.json", report)
    return report
