"""ROC analysis in plain numpy: the AUROC (Mann-Whitney, ties counted 1/2) and the ROC curve's points.

The positive class is the one the score should flag (for `workbench eval confidence`: a learned run
that fails); a higher score means "more likely positive".
"""

from __future__ import annotations

import numpy as np


def _split(scores, positive) -> tuple[np.ndarray, np.ndarray]:
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    positive = np.asarray(positive, dtype=bool).reshape(-1)
    if scores.shape != positive.shape:
        raise ValueError(f"{scores.size} scores but {positive.size} labels")
    if not np.isfinite(scores).all():
        raise ValueError("scores must be finite (leave runs without a value out)")
    return scores[positive], scores[~positive]


def auroc(scores, positive) -> float:
    """P(score of a random positive > score of a random negative), a tie counted 1/2.

    Every positive is compared with every negative (the Mann-Whitney U statistic over n_pos x n_neg);
    the evaluations here have at most a few hundred runs, so the pairwise form stays cheap and exact.

    Raises:
        ValueError: no positive or no negative sample (the AUROC is undefined), or lengths that differ.
    """
    pos, neg = _split(scores, positive)
    if pos.size == 0 or neg.size == 0:
        raise ValueError(f"an AUROC needs both classes ({pos.size} positive, {neg.size} negative)")
    above = (pos[:, None] > neg[None, :]).sum()
    ties = (pos[:, None] == neg[None, :]).sum()
    return float((above + 0.5 * ties) / (pos.size * neg.size))


def roc_curve(scores, positive) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ROC curve: false- and true-positive rates for every distinct threshold, highest first.

    Returns:
        (fpr, tpr, thresholds): fpr[k], tpr[k] are the rates of flagging `score >= thresholds[k]`; the
        curve starts at (0, 0) (threshold +inf) and ends at (1, 1). Tied scores form one step (a
        diagonal segment), so the trapezoidal area under the curve equals `auroc`.
    """
    pos, neg = _split(scores, positive)
    if pos.size == 0 or neg.size == 0:
        raise ValueError(f"a ROC curve needs both classes ({pos.size} positive, {neg.size} negative)")
    thresholds = np.unique(np.concatenate([pos, neg]))[::-1]
    tpr = np.array([0.0] + [(pos >= v).mean() for v in thresholds])
    fpr = np.array([0.0] + [(neg >= v).mean() for v in thresholds])
    return fpr, tpr, np.concatenate([[np.inf], thresholds])


def trapezoid_area(x: np.ndarray, y: np.ndarray) -> float:
    """Area under the polyline (x, y) (x ascending), by trapezoids."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    return float(np.sum(np.diff(x) * (y[1:] + y[:-1]) / 2))
