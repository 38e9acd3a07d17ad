"""Train the learned risk signal (`learners.risk`) on an LSTM's recorded rollouts (`workbench eval risk`).

Rollouts are `workbench eval confidence` folders (their `cases/*.json`: every tick's signals, force and spoon tip,
and the physical outcome) of the same LSTM checkpoint. Two roles, kept apart:

- `training` folders: the model's form (logistic regression or one hidden layer, the L2 weight) is chosen by
  cross-validation grouped by position (no position in both a fold's fit and its scoring; the run's risk is its
  largest per-tick probability, as `eval confidence` scores every signal), then it is fitted on all of them;
- the `validation` folder: the hand-over threshold, a high quantile (0.95) of the risk of its succeeding runs
  (`learners.risk.calibrate_threshold`), and an AUROC the fit never saw.

The model is written beside the checkpoint (`workbench.execution.risk_file`: `lstm.pt` -> `lstm.risk.json`) tied
to its weight fingerprint; `workbench eval confidence` then scores `risk` with the other signals and the hybrid's
`risk` gate (`hybrid-risk`) hands over on it.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from learners.risk import RiskModel, calibrate_threshold, fit_risk, run_features
from workbench.errors import UserError
from workbench.eval.roc import auroc

CANDIDATES = tuple((hidden, l2) for hidden in (0, 8) for l2 in (1e-3, 1e-2, 1e-1))
FOLDS = 5
QUANTILE = 0.95


def read_rollouts(folders, fingerprint: str | None = None) -> list[dict]:
    """The recorded runs (`cases/*.json`) of `eval confidence` folders, refusing runs of other LSTM weights."""
    rows = []
    for folder in folders:
        files = sorted((Path(folder) / "cases").glob("*.json"))
        if not files:
            raise UserError(f"{folder} holds no recorded runs (cases/*.json): record them with "
                            f"`workbench eval confidence --lstm LSTM --positions ... --out {folder}`")
        for path in files:
            row = json.loads(path.read_text())
            if "ticks" not in row:
                raise UserError(f"{path} has no per-tick record (a `compare` case?): record rollouts with "
                                f"`workbench eval confidence`")
            used = (row.get("stamp") or {}).get("checkpoints", {}).get("lstm")
            if fingerprint is not None and used is not None and used != fingerprint:
                raise UserError(f"{path} was run with other LSTM weights ({used[:12]}, not {fingerprint[:12]}): "
                                f"record rollouts of this checkpoint")
            rows.append(row)
    return rows


def row_features(row: dict, horizon_s: float) -> np.ndarray:
    return run_features(row["ticks"], row.get("perceived_bowl_xy"), horizon_s)


def _fold_of(positions: list[str], seed: int) -> dict[str, int]:
    order = sorted(set(positions))
    np.random.default_rng(seed).shuffle(order)
    return {p: k % FOLDS for k, p in enumerate(order)}


def cross_validate(runs: list[tuple[np.ndarray, bool]], positions: list[str], hidden: int, l2: float,
                   seed: int = 0) -> float:
    """The pooled AUROC of held-out folds' run scores (folds grouped by position)."""
    fold = _fold_of(positions, seed)
    scores = np.zeros(len(runs))
    for k in range(FOLDS):
        fit_on = [r for r, p in zip(runs, positions, strict=True) if fold[p] != k]
        model = fit_risk(fit_on, hidden=hidden, l2=l2, seed=seed)
        for i, (x, _) in enumerate(runs):
            if fold[positions[i]] == k:
                scores[i] = model.run_score(x)
    return auroc(scores, [failed for _, failed in runs])


def train_risk(lstm, training, validation, fingerprint: str, horizon_s: float, seed: int = 0,
               progress=None) -> tuple[RiskModel, dict]:
    """Choose, fit and calibrate the risk model; returns it and the report (`workbench eval risk`)."""
    train_rows = read_rollouts(training, fingerprint)
    val_rows = read_rollouts([validation], fingerprint)
    overlap = {r["position"] for r in train_rows} & {r["position"] for r in val_rows}
    if overlap:
        raise UserError(f"the validation rollouts share positions with the training ones ({', '.join(sorted(overlap))}"
                        f"): record validation runs at other positions")
    runs = [(row_features(r, horizon_s), not r["success"]) for r in train_rows]
    positions = [r["position"] for r in train_rows]
    cv = []
    for hidden, l2 in CANDIDATES:
        cv.append({"hidden": hidden, "l2": l2, "cv_auroc": round(cross_validate(runs, positions, hidden, l2, seed), 4)})
        if progress is not None:
            progress(cv[-1])
    best = max(cv, key=lambda c: (c["cv_auroc"], -c["hidden"], c["l2"]))  # ties: the simpler, the more regularised
    model = fit_risk(runs, hidden=best["hidden"], l2=best["l2"], seed=seed)
    val_scores = [model.run_score(row_features(r, horizon_s)) for r in val_rows]
    val_failed = [not r["success"] for r in val_rows]
    model.threshold = calibrate_threshold(model, [s for s, f in zip(val_scores, val_failed, strict=True) if not f],
                                          QUANTILE)
    both = any(val_failed) and not all(val_failed)
    model.info.update(lstm=str(lstm), lstm_fingerprint=fingerprint, horizon_s=horizon_s, quantile=QUANTILE,
                      training=[str(f) for f in training], validation=str(validation),
                      training_positions=sorted(set(positions)), validation_positions=sorted({r["position"]
                                                                                                for r in val_rows}))
    report = {"format": "scoop-workbench/eval-risk", "version": 1, "lstm": str(lstm), "lstm_fingerprint": fingerprint,
              "training": {"folders": [str(f) for f in training], "runs": len(runs),
                           "failed": int(sum(f for _, f in runs)), "positions": len(set(positions))},
              "validation": {"folder": str(validation), "runs": len(val_rows), "failed": int(sum(val_failed)),
                             "positions": len({r["position"] for r in val_rows}),
                             "auroc": round(auroc(val_scores, val_failed), 4) if both else None,
                             "handed_over_failed": int(sum(s > model.threshold for s, f in zip(val_scores, val_failed,
                                                                                              strict=True) if f)),
                             "handed_over_succeeded": int(sum(s > model.threshold for s, f in
                                                              zip(val_scores, val_failed, strict=True) if not f))},
              "cross_validation": cv, "chosen": best, "threshold": model.threshold, "quantile": QUANTILE}
    return model, report


def markdown(report: dict) -> str:
    t, v = report["training"], report["validation"]
    lines = ["# The learned risk signal", "",
             f"Fitted on {t['runs']} learned runs ({t['failed']} failed) at {t['positions']} positions "
             f"({', '.join(t['folders'])}); chosen by {FOLDS}-fold cross-validation grouped by position (a run's risk: "
             f"its largest per-tick probability). Threshold: the {report['quantile']:g} quantile of the risk of the "
             f"{v['runs'] - v['failed']} succeeding validation runs ({v['folder']}, {v['positions']} positions).", "",
             "| hidden units | L2 | cross-validated AUROC |", "|---|---|---|"]
    for c in report["cross_validation"]:
        mark = " (chosen)" if c == report["chosen"] else ""
        lines.append(f"| {c['hidden']} | {c['l2']:g} | {c['cv_auroc']:.3f}{mark} |")
    auc = "–" if v["auroc"] is None else f"{v['auroc']:.3f}"
    lines += ["", f"Validation: AUROC {auc} over {v['runs']} runs ({v['failed']} failed); above the threshold "
              f"{report['threshold']:.3g}: {v['handed_over_failed']} of {v['failed']} failed, "
              f"{v['handed_over_succeeded']} of {v['runs'] - v['failed']} succeeded.", ""]
    return "\n".join(lines)


def add_risk(rows: list[dict], model: RiskModel, horizon_s: float) -> list[dict]:
    """`rows` (recorded runs) with `risk` in every tick's signals and its threshold in `thresholds`: what the hybrid's
    risk gate computes online, replayed (for `workbench eval confidence`)."""
    out = []
    for row in rows:
        p = model.probability(row_features(row, horizon_s))
        ticks = [{**tick, "signals": {**tick["signals"], "risk": float(v)}}
                 for tick, v in zip(row["ticks"], p, strict=True)]
        thresholds = {**row["thresholds"], "risk": model.threshold}
        out.append({**row, "ticks": ticks, "thresholds": thresholds})
    return out
