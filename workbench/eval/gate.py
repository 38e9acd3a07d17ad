"""Choosing the confidence gate's margin, persistence and signals on validation positions (`workbench eval gate`).

The learned policy runs alone at each validation position, recorded tick by tick exactly as `eval
confidence` records it (`confidence.record_case`: the same runner and stamps, so an `eval confidence`
folder's cases are reused). Until the hybrid hands over, its learned half sees the very signals such a
run records, so replaying the recorded signals through the gate says whether, and when, the hybrid's
confidence gate would have handed that run over.

For every set of the learned signals the loop emits (`gate.LOOP_SIGNALS` that were recorded and are
calibrated: novelty, surprise, feature_novelty, ensemble, mc_variance (the loop turns MC dropout on for a gate
that watches it); not force, the hybrid's separate safety check) and every (margin, persistence) on the grid,
the replay predicts "hands over" per run; the score is the balanced accuracy of that prediction against "the
learned run failed" (the mean of the share of failed runs handed over and the share of successful ones left
alone: an imbalanced set cannot be won by always or never handing over). A failed run counts as handed over
only when the gate would act in time: at or before the moment its spoon first misses the bowl
(`confidence.miss_moment`: on the rim or beside it, or the lowest point of a scoop that took nothing). A gate
that fires after the learned policy has come down on the rim does not save the scoop: in the loop the
protective stop, not the gate, then hands over.

`min_kept` (``--min-kept``) sets a floor on the share of successful runs left alone (TNR): with a learner that
mostly succeeds, the hybrid's job is to hand over only where it would fail, and a gate that takes most good runs
from the learner defeats it; (margin, persistence) pairs below the floor are not candidates. 0 (the default):
balanced accuracy alone.

The choice, per signal set: the highest balanced accuracy; among equals, the fewest successful runs handed
over; then the smallest persistence (the earliest hand-over that separates as well); then the middle of
the margins that tie at that persistence (so neither edge of the range that separates decides). Across
sets the same order, then the fewest signals. Nothing here sees the comparison's positions: keep them
disjoint (`compare` warns when they are not).
"""

from __future__ import annotations

import datetime
import itertools
import time
from pathlib import Path

import numpy as np

from workbench.errors import UserError
from workbench.eval.confidence_report import write_json_atomic
from workbench.execution.gate import FORMAT, LOOP_SIGNALS, settings_path

MARGINS = (1.0, 1.25, 1.5, 1.75, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0, 8.0)
PERSISTENCES = (1, 2, 3, 4, 5, 6)
NEAR_DEMONSTRATED_M = 0.01  # default validation placements this far (+-x, +-y) from each demonstrated position


def default_validation_positions(demonstrated: list[tuple[float, float]]) -> list[str]:
    """The 4x4 grid's 16 cells (over the 10x10 grid's extent: none is a 10x10 cell or a named position) and
    four free placements 1 cm from each demonstrated bowl position (where a learned run can succeed; on no
    grid either). `compare`'s default positions (s1..s7, the 10x10 grid) never meet them."""
    positions = [f"grid4x4_{i}_{j}" for i in range(4) for j in range(4)]
    for x, y in demonstrated:
        for dx, dy in ((NEAR_DEMONSTRATED_M, 0), (-NEAR_DEMONSTRATED_M, 0), (0, NEAR_DEMONSTRATED_M),
                       (0, -NEAR_DEMONSTRATED_M)):
            name = f"xy_{round(x + dx, 4):g}_{round(y + dy, 4):g}"
            if name not in positions:
                positions.append(name)
    return positions


def ratio_series(row: dict, signals: tuple[str, ...]) -> np.ndarray:
    """Per recorded tick, the largest value / high threshold over `signals` (0 where none was emitted:
    surprise is absent at the first tick), as `HandoverGate` compares them."""
    thresholds = row["thresholds"]
    out = np.zeros(len(row["ticks"]))
    for k, tick in enumerate(row["ticks"]):
        ratios = [tick["signals"][s] / max(thresholds[s], 1e-12) for s in signals if s in tick["signals"]]
        out[k] = max(ratios, default=0.0)
    return out


def first_hand_over(ratios: np.ndarray, margin: float, persistence: int) -> int | None:
    """The tick index where `HandoverGate(margin=, persistence=)` fed these ratios hands over (None: never):
    the first tick ending `persistence` consecutive ticks above `margin`."""
    run = 0
    for k, above in enumerate(ratios > margin):
        run = run + 1 if above else 0
        if run >= persistence:
            return k
    return None


def loop_signals(rows: list[dict]) -> tuple[str, ...]:
    """The gate's candidate signals: the loop's learned signals recorded in the runs and calibrated."""
    recorded = {k for r in rows for tick in r["ticks"] for k in tick["signals"]}
    return tuple(s for s in LOOP_SIGNALS if s in recorded and s in rows[0]["thresholds"])


def _score(handed: np.ndarray, failed: np.ndarray) -> tuple[float, float, float]:
    """(balanced accuracy, share of failed runs handed over, share of successful runs left alone)."""
    tpr = float(handed[failed].mean())
    tnr = float((~handed[~failed]).mean())
    return (tpr + tnr) / 2, tpr, tnr


def deadline(row: dict) -> float:
    """The latest time (s) a hand-over still saves a failed run: when its spoon first misses the bowl
    (`confidence.run_miss`); infinity for a successful run or one without a recorded spoon track."""
    from workbench.eval.confidence import run_miss

    if row["success"] or not row.get("head_track"):
        return float("inf")
    miss_t, _ = run_miss(row)
    return float("inf") if miss_t is None else miss_t


def _in_time(rows: list[dict], ticks: list[int | None], deadlines: list[float]) -> np.ndarray:
    """Per run: the gate hands over, and (for a failed run) no later than its deadline."""
    return np.array([k is not None and r["ticks"][k]["t"] <= d + 1e-9
                     for r, k, d in zip(rows, ticks, deadlines, strict=True)])


def best_for_set(rows: list[dict], signals: tuple[str, ...], margins=MARGINS, persistences=PERSISTENCES,
                 deadlines: list[float] | None = None, min_kept: float = 0.0) -> dict | None:
    """The chosen (margin, persistence) for one signal set, with its scores (see the module's docstring); None
    when no pair leaves `min_kept` of the successful runs alone.
    `deadlines`: per run, the latest hand-over that counts (`deadline`; default: computed here)."""
    failed = np.array([not r["success"] for r in rows])
    deadlines = [deadline(r) for r in rows] if deadlines is None else deadlines
    series = [ratio_series(r, signals) for r in rows]
    scored = []
    for p in persistences:
        for m in margins:
            ticks = [first_hand_over(s, m, p) for s in series]
            ba, tpr, tnr = _score(_in_time(rows, ticks, deadlines), failed)
            if tnr >= min_kept:
                scored.append({"margin": m, "persistence": p, "balanced_accuracy": ba, "tpr": tpr, "tnr": tnr,
                               "ticks": ticks})
    if not scored:
        return None
    top = max((s["balanced_accuracy"], s["tnr"]) for s in scored)
    tied = [s for s in scored if (s["balanced_accuracy"], s["tnr"]) == top]
    persistence = min(s["persistence"] for s in tied)
    at_p = sorted((s for s in tied if s["persistence"] == persistence), key=lambda s: s["margin"])
    chosen = at_p[(len(at_p) - 1) // 2]
    times = [r["ticks"][k]["t"] if k is not None else None for r, k in zip(rows, chosen["ticks"], strict=True)]
    return {"signals": list(signals), "margin": chosen["margin"], "persistence": persistence,
            "balanced_accuracy": chosen["balanced_accuracy"], "tpr": chosen["tpr"], "tnr": chosen["tnr"],
            "tied_margins": [s["margin"] for s in at_p], "hand_over_t": times}


def require_both_outcomes(rows: list[dict]) -> None:
    """UserError, one line naming what to add, unless some validation run failed and some succeeded."""
    failed = sum(not r["success"] for r in rows)
    if failed and failed < len(rows):
        return
    if failed:
        raise UserError(f"all {len(rows)} learned validation runs failed: choosing a gate needs succeeding runs "
                        f"too; add placements nearer the demonstrated positions (e.g. xy_X_Y 5 mm from one) to "
                        f"--positions, or more --seeds")
    raise UserError(f"all {len(rows)} learned validation runs succeeded: choosing a gate needs failing runs too; "
                    f"add positions away from the demonstrated ones (e.g. grid4x4_0_0) to --positions")


def select_gate(rows: list[dict], margins=MARGINS, persistences=PERSISTENCES, min_kept: float = 0.0) -> dict:
    """{"chosen": the best set's entry, "sets": every set's, best first}. UserError without both outcomes,
    without a learned signal to watch, or when no gate leaves `min_kept` of the successful runs alone."""
    require_both_outcomes(rows)
    candidates = loop_signals(rows)
    if not candidates:
        raise UserError("the recorded runs hold no calibrated loop signal (novelty, surprise, feature_novelty, "
                        "ensemble): record them again with this workbench (--overwrite)")
    deadlines = [deadline(r) for r in rows]
    sets = [best_for_set(rows, combo, margins, persistences, deadlines, min_kept) for n in range(1, len(candidates) + 1)
            for combo in itertools.combinations(candidates, n)]
    sets = [s for s in sets if s is not None]
    if not sets:
        raise UserError(f"no gate leaves {min_kept:.0%} of the successful validation runs to the learner: lower "
                        f"--min-kept, or try larger --margins / --persistences")
    sets.sort(key=lambda s: (-s["balanced_accuracy"], -s["tnr"], len(s["signals"])))
    return {"chosen": sets[0], "sets": sets}


def _table(report: dict) -> str:
    v = report["validation"]
    lines = ["# Gate selection", "",
             f"{v['runs']} learned runs ({v['failed']} failed, {v['succeeded']} succeeded) at the validation "
             f"positions {', '.join(v['positions'])}; {v['trials']} seed(s) each. Balanced accuracy of \"the "
             "confidence gate would hand over\" against \"the learned run failed\"; TPR: failed runs handed over "
             "in time (by the moment the spoon first misses the bowl); TNR: successful runs left alone"
             + (f" (candidates: TNR >= {report['min_kept']:g}, --min-kept)" if report.get("min_kept") else "")
             + ".", "",
             "| signals | margin | persistence | balanced accuracy | TPR | TNR | margins tied |",
             "|---|---|---|---|---|---|---|"]
    for s in report["sets"]:
        lines.append(f"| {' + '.join(s['signals'])} | {s['margin']:g} | {s['persistence']} "
                     f"| {s['balanced_accuracy']:.2f} | {s['tpr']:.2f} | {s['tnr']:.2f} "
                     f"| {', '.join(f'{m:g}' for m in s['tied_margins'])} |")
    rule = report.get("placement_rule")
    if rule:
        lines += ["", f"For reference, the placement rule on the same runs: balanced accuracy "
                      f"{rule['balanced_accuracy']:.2f} (TPR {rule['tpr']:.2f}, TNR {rule['tnr']:.2f})."]
    c = report["chosen"]
    lines += ["", f"Chosen: {' + '.join(c['signals'])}, margin {c['margin']:g}x, persistence {c['persistence']}."]
    lines += [f"Caution: {w}" for w in report["warnings"]]
    return "\n".join(lines) + "\n"


def selection_warnings(validation: dict, chosen: dict, margins, persistences) -> list[str]:
    """What makes a choice weak: few runs of an outcome, or a value at the edge of the grid searched."""
    out = []
    few = min(validation["failed"], validation["succeeded"])
    if few < 5:
        out.append(f"only {few} {'succeeding' if validation['succeeded'] == few else 'failing'} validation run(s): "
                   f"the choice rests on them; more --seeds or positions make it firmer")
    if chosen["margin"] in (min(margins), max(margins)) and len(margins) > 1:
        out.append(f"margin {chosen['margin']:g} is at the edge of --margins ({min(margins):g}-{max(margins):g}): "
                   f"a wider range may score better")
    if chosen["persistence"] == max(persistences) and len(persistences) > 1:
        out.append(f"persistence {chosen['persistence']} is the largest tried: a longer one may score better")
    return out


def _rule_score(rows: list[dict]) -> dict | None:
    from workbench.eval.confidence import _placement_offset
    from workbench.execution.hybrid import DEFAULT_MAX_OFFSET

    offsets = [_placement_offset(r) for r in rows]
    if any(o is None for o in offsets):
        return None
    failed = np.array([not r["success"] for r in rows])
    ba, tpr, tnr = _score(np.array([o > DEFAULT_MAX_OFFSET for o in offsets]), failed)
    return {"balanced_accuracy": ba, "tpr": tpr, "tnr": tnr}


def evaluate_gate(lstm, dcae, positions: list[str], out_dir, trials: int = 1, seed: int = 0, workers: int = 1,
                  progress=None, overwrite: bool = False, safety=None, save: bool = False, margins=MARGINS,
                  persistences=PERSISTENCES, backend: str = "local", min_kept: float = 0.0) -> dict:
    """Run (or resume) the validation runs, select the gate, write DIR/gate.json and DIR/gate.md and, with
    `save`, the gate file next to the LSTM (`gate.settings_path`) that `make_policy` reads. Returns the report."""
    from workbench.eval.confidence import STAMP_EXTRA, _check_cells, record_case
    from workbench.eval.eval_info import eval_info, write_eval_info
    from workbench.eval.evaluation import checkpoint_fingerprints, make_cases, run_cases

    if not 0.0 <= min_kept <= 1.0:
        raise UserError(f"--min-kept is a share of the successful runs, 0 to 1 (got {min_kept:g}), e.g. 0.7")
    if not margins or any(not m > 0 for m in margins) or not persistences or any(p < 1 for p in persistences):
        raise UserError("--margins must be positive numbers and --persistences whole numbers >= 1, e.g. "
                        "--margins 1.5,2,3 --persistences 1,2,3")
    out_dir = Path(out_dir)
    cases = make_cases(["learned"], positions, trials, base_seed=seed)
    _check_cells(cases)
    fingerprints = checkpoint_fingerprints(dcae, lstm)
    for name in ("gate.json", "gate.md", "eval_info.json"):
        (out_dir / name).unlink(missing_ok=True)
    started = time.perf_counter()
    rows = run_cases(cases, out_dir, dcae, lstm, workers=workers, progress=progress, overwrite=overwrite,
                     safety=safety, runner=record_case, stamp_extra=STAMP_EXTRA, backend=backend)
    info = eval_info(rows, time.perf_counter() - started)
    selection = select_gate(rows, margins, persistences, min_kept)
    chosen = selection["chosen"]
    created = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    validation = {"positions": positions, "trials": trials, "seed": seed, "runs": len(rows),
                  "failed": sum(not r["success"] for r in rows), "succeeded": sum(bool(r["success"]) for r in rows)}
    settings = {"format": FORMAT, "version": 1, "created": created, "lstm": str(lstm),
                "lstm_fingerprint": fingerprints["lstm"], "margin": chosen["margin"],
                "persistence": chosen["persistence"], "signals": chosen["signals"], "validation": validation,
                "balanced_accuracy": chosen["balanced_accuracy"], "min_kept": min_kept, "selected_in": str(out_dir)}
    report = {**settings, "format": "scoop-workbench/eval-gate", "grid": {"margins": list(margins),
              "persistences": list(persistences)}, "chosen": chosen, "sets": selection["sets"],
              "placement_rule": _rule_score(rows),
              "warnings": selection_warnings(validation, chosen, margins, persistences),
              "runs": [{"name": f"{r['position']}__{r['trial']:02d}", "failed": not r["success"], "grains": r["grains"],
                        "hand_over_t": t} for r, t in zip(rows, chosen["hand_over_t"], strict=True)],
              "eval_info": info}
    (out_dir / "gate.md").write_text(_table(report))
    write_eval_info(out_dir, info)
    write_json_atomic(out_dir / "gate.json", report)
    if save:
        write_json_atomic(settings_path(lstm), settings)
        report["saved"] = str(settings_path(lstm))
    return report

