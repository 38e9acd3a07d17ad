"""Linear probes: how much of a quantity (the bowl's position, the spoon tip in the image) a model's features
carry, measured on groups (bowl positions) the probe was not fit on. numpy only.

    result = linear_probe(features, bowl_xy, groups=position_names, folds=4)
    result.median_error, result.baseline_median_error   # e.g. 0.012 m against 0.085 m for the mean

Each fold fits ridge-regularised least squares on standardised features (statistics from the fold's
training part only) and predicts the held-out groups; every sample is predicted exactly once, by the
fold that did not see its group. The baseline predicts each held-out sample with the mean target of
the fold's training part: a probe that does not beat it has learned nothing about the target.

The headline errors count each group once (the median over groups of each group's median error): a
position with 400 demonstration frames would otherwise outweigh 36 planned positions of 10 frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from learners.episodes.errors import UserError


@dataclass(frozen=True)
class ProbeResult:
    """A grouped cross-validated linear probe.

    Attributes:
        predictions: ``(N, D)`` each sample's out-of-group prediction.
        errors: ``(N,)`` Euclidean error of each prediction (target units).
        baseline_errors: ``(N,)`` the same for the fold's training mean.
        baseline_predictions: ``(N, D)`` that mean, per sample.
        folds: folds used; groups: distinct groups.
    """

    predictions: np.ndarray
    errors: np.ndarray
    baseline_errors: np.ndarray
    baseline_predictions: np.ndarray
    folds: int
    groups: int
    labels: np.ndarray

    def subset(self, keep: np.ndarray) -> ProbeResult:
        """The same predictions restricted to the samples ``keep`` (bool ``(N,)``), e.g. the bowl positions a
        model never trained on; ``groups`` counts the groups left."""
        keep = np.asarray(keep, dtype=bool)
        if not keep.any():
            raise UserError("probe subset: no sample kept; keep at least one group")
        return ProbeResult(self.predictions[keep], self.errors[keep], self.baseline_errors[keep],
                           self.baseline_predictions[keep], self.folds, len(np.unique(self.labels[keep])),
                           self.labels[keep])

    def per_group(self, errors: np.ndarray, statistic=np.median) -> np.ndarray:
        """Each group's ``statistic`` (median) of ``errors``, in the order of ``np.unique(labels)``."""
        return np.array([statistic(errors[self.labels == g]) for g in np.unique(self.labels)])

    @property
    def median_error(self) -> float:
        """Median over groups of the group's median error."""
        return float(np.median(self.per_group(self.errors)))

    @property
    def baseline_median_error(self) -> float:
        return float(np.median(self.per_group(self.baseline_errors)))

    def label_summary(self, labels: np.ndarray) -> dict:
        """For a 0/1 target probed as a number: how often ``prediction > 0.5`` names the label, on unseen groups
        (``accuracy``: the mean over groups of each group's accuracy; ``sample_accuracy``), against the fold's
        training mean (the majority label of what the probe was fit on: ``baseline_accuracy``)."""
        truth = np.asarray(labels, dtype=np.float64).reshape(-1) > 0.5
        right = (self.predictions[:, 0] > 0.5) == truth
        base = (self.baseline_predictions[:, 0] > 0.5) == truth
        return {"accuracy": float(self.per_group(right.astype(float), np.mean).mean()),
                "sample_accuracy": float(right.mean()),
                "baseline_accuracy": float(self.per_group(base.astype(float), np.mean).mean()),
                "samples": int(len(truth)), "groups": self.groups, "folds": self.folds}

    def summary(self, scale: float = 1.0, unit: str = "") -> dict:
        """Errors times ``scale``: the median over groups (``median``, against the baseline's ``baseline_median``),
        the 90th percentile of the groups' medians, and over samples the median and mean."""
        groups = self.per_group(self.errors)
        return {"unit": unit, "median": scale * self.median_error, "p90": scale * float(np.quantile(groups, 0.9)),
                "sample_median": scale * float(np.median(self.errors)), "mean": scale * float(self.errors.mean()),
                "baseline_median": scale * self.baseline_median_error, "samples": int(len(self.errors)),
                "groups": self.groups, "folds": self.folds}


def linear_probe(features: np.ndarray, targets: np.ndarray, groups: np.ndarray, folds: int = 4,
                 ridge: float = 1e-3, seed: int = 0) -> ProbeResult:
    """Fit ``targets ~ features`` linearly on some groups and test on the others (grouped K-fold).

    Args:
        features: ``(N, F)``.
        targets: ``(N, D)`` (or ``(N,)``).
        groups: ``(N,)`` labels; samples of one group are always on the same side of a split.
        folds: at most the number of groups (fewer groups: one fold per group, leave-one-group-out).
        ridge: L2 penalty on the standardised weights (not on the intercept).
        seed: how groups are dealt to folds.

    Raises:
        UserError: fewer than two groups, or mismatched lengths.
    """
    x = np.asarray(features, dtype=np.float64)
    y = np.asarray(targets, dtype=np.float64)
    y = y[:, None] if y.ndim == 1 else y
    g = np.asarray(groups)
    if not (len(x) == len(y) == len(g)):
        raise UserError(f"probe: {len(x)} feature rows, {len(y)} targets and {len(g)} group labels; give one each")
    names = np.unique(g)
    if len(names) < 2:
        raise UserError(f"a probe tested on unseen groups needs samples from at least 2 groups (bowl positions), "
                        f"got {len(names)}; add episodes at other bowl positions (e.g. workbench plan-dataset "
                        f"--grid 3)")
    folds = int(min(max(folds, 2), len(names)))
    order = np.random.default_rng(seed).permutation(len(names))
    predictions = np.empty_like(y)
    baseline = np.empty_like(y)
    for fold in range(folds):
        test = np.isin(g, names[order[fold::folds]])
        mu, sd = x[~test].mean(0), x[~test].std(0) + 1e-8
        design = np.c_[(x - mu) / sd, np.ones(len(x))]
        a = design[~test]
        penalty = ridge * len(a) * np.eye(a.shape[1])
        penalty[-1, -1] = 0.0
        weights = np.linalg.solve(a.T @ a + penalty, a.T @ y[~test])
        predictions[test] = design[test] @ weights
        baseline[test] = y[~test].mean(0)
    errors = np.linalg.norm(predictions - y, axis=1)
    baseline_errors = np.linalg.norm(baseline - y, axis=1)
    return ProbeResult(predictions, errors, baseline_errors, baseline, folds, len(names), g)


__all__ = ["ProbeResult", "linear_probe"]
