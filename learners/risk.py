"""A learned risk signal (ThriftyDAgger's risk, Hoque et al. 2021): P(this learned scoop fails | what it sensed so far).

The learner's own signals (novelty, surprise, ensemble disagreement, ...) say how unfamiliar its inputs are. They do
not see the two ways a learned scoop fails where its inputs look ordinary (docs/results/grid_lstm/): the spoon passing
above thin barley (shallow, little contact) and the cup resting on the rim. ThriftyDAgger's answer is a second
estimate, of *risk*: a model of whether the task will succeed from here, trained on the learner's own rollouts and
their outcomes. Here the rollouts are `workbench eval confidence` runs (every tick's signals and spoon tip, and the
physical outcome) at positions no held-out evaluation uses.

At every prediction tick `RiskFeatures.update` turns the history so far into one causal feature vector (`FEATURES`):
the phase, each learner signal now and its running maximum (log), the contact force now and its running maximum
(log1p N), the spoon tip's height now and its lowest so far, its horizontal distance from the perceived bowl now and
at its lowest point, and the lowest height and largest force times the phase. Not the bowl's distance from the
demonstrated positions (the hybrid's placement rule): rollouts at the positions the LSTM was trained on all have it 0,
so no model fitted on them could weigh it. `RiskModel` maps that to
a probability: logistic regression (or one small hidden layer), standardised inputs, L2, every run weighted equally
and the classes left at their natural rates (so the ticks before anything is known sit at the base rate, and a run's
maximum over ticks, which is what `workbench eval confidence` scores, is not lifted by them). The same `RiskFeatures`
runs offline over recorded ticks (training, scoring) and online in the hybrid: one code path.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from learners.episodes.errors import UserError

FORMAT = "scoop-workbench/risk"
# The learner's signals the features read: the ones every recent LSTM checkpoint's predictor emits with MC dropout
# off (the loop's default), so the hybrid needs nothing extra to compute the risk.
RISK_SIGNALS = ("novelty", "surprise", "feature_novelty", "ensemble")
_EPS = 1e-9


def feature_names() -> tuple[str, ...]:
    names = ["phase"]
    for signal in RISK_SIGNALS:
        names += [f"log_{signal}", f"max_log_{signal}"]
    # The products with the phase let a linear model read "still this high, this late" (early in every run the spoon
    # is high and has felt nothing, whatever the outcome).
    return (*names, "log_force", "max_log_force", "tip_z", "min_tip_z", "tip_offset", "offset_at_lowest",
            "phase_x_min_tip_z", "phase_x_max_log_force")


FEATURES = feature_names()


class RiskFeatures:
    """The causal feature vector of one run, tick by tick (`update`); `reset` before the next run.

    Args:
        horizon_s: the learned run's length (the phase is t / horizon_s).
    """

    def __init__(self, horizon_s: float):
        if not horizon_s > 0:
            raise UserError(f"the risk features need a positive horizon, got {horizon_s}")
        self.horizon_s = float(horizon_s)
        self.reset()

    def reset(self) -> None:
        self.bowl_xy: np.ndarray | None = None
        self._max = {s: np.nan for s in RISK_SIGNALS}
        self._max_force = 0.0
        self._lowest: tuple[float, float] | None = None  # (z, horizontal offset there)

    def start(self, bowl_xy: Sequence[float] | None) -> None:
        """The bowl as perceived at the first tick (None: not found; the offsets are then 0)."""
        self.bowl_xy = None if bowl_xy is None else np.asarray(bowl_xy, dtype=float)[:2]

    def update(self, t: float, signals: Mapping[str, float], force: float | None, tip: Sequence[float]) -> np.ndarray:
        """This tick's features (`FEATURES` order; a signal not emitted yet is NaN, which the model reads as its
        training mean). `force`: the contact force |F| (N) the loop filters; `tip`: the spoon cup's far end (m)."""
        row = [t / self.horizon_s]
        for signal in RISK_SIGNALS:
            value = signals.get(signal)
            now = np.log(max(float(value), 0.0) + _EPS) if value is not None else np.nan
            if np.isfinite(now):
                self._max[signal] = now if np.isnan(self._max[signal]) else max(self._max[signal], now)
            row += [now, self._max[signal]]
        f = 0.0 if force is None else float(force)
        self._max_force = max(self._max_force, f)
        tip = np.asarray(tip, dtype=float)
        offset = 0.0 if self.bowl_xy is None else float(np.hypot(*(tip[:2] - self.bowl_xy)))
        if self._lowest is None or tip[2] < self._lowest[0]:
            self._lowest = (float(tip[2]), offset)
        phase = row[0]
        row += [np.log1p(f), np.log1p(self._max_force), tip[2], self._lowest[0], offset, self._lowest[1],
                phase * self._lowest[0], phase * np.log1p(self._max_force)]
        return np.asarray(row, dtype=float)


def run_features(ticks: Sequence[Mapping], bowl_xy: Sequence[float] | None, horizon_s: float) -> np.ndarray:
    """`(T, len(FEATURES))` over a recorded run's ticks (`eval confidence`'s: t, signals with `force`, tip)."""
    features = RiskFeatures(horizon_s)
    features.start(bowl_xy)
    rows = [features.update(tick["t"], tick["signals"], tick["signals"].get("force"), tick["tip"]) for tick in ticks]
    return np.asarray(rows, dtype=float).reshape(len(rows), len(FEATURES))


@dataclass
class RiskModel:
    """P(failure) per tick from `RiskFeatures` rows.

    Attributes:
        mean, std: the inputs' standardisation (training ticks).
        weights: [(W, b), ...] layer by layer; one layer: logistic regression; two: one tanh hidden layer.
        threshold: hand over above this probability (`calibrate_threshold`; None until calibrated).
        info: how it was trained (runs, failures, hidden size, L2, cross-validation, the checkpoint's fingerprint).
    """

    mean: np.ndarray
    std: np.ndarray
    weights: list[tuple[np.ndarray, np.ndarray]]
    threshold: float | None = None
    info: dict = field(default_factory=dict)

    def probability(self, x: np.ndarray) -> np.ndarray:
        """`(T,)` probabilities of failure for feature rows `(T, F)`."""
        h = np.asarray(x, dtype=float).reshape(-1, len(FEATURES))
        h = np.nan_to_num((h - self.mean) / self.std, nan=0.0)
        for k, (w, b) in enumerate(self.weights):
            h = h @ w + b
            if k < len(self.weights) - 1:
                h = np.tanh(h)
        return 1.0 / (1.0 + np.exp(-h[:, 0]))

    def run_score(self, x: np.ndarray) -> float:
        """A run's risk: its largest per-tick probability (as `workbench eval confidence` scores every signal)."""
        return float(self.probability(x).max()) if len(x) else 0.0

    def to_dict(self) -> dict:
        return {"format": FORMAT, "version": 1, "features": list(FEATURES), "mean": self.mean.tolist(),
                "std": self.std.tolist(), "weights": [[w.tolist(), b.tolist()] for w, b in self.weights],
                "threshold": self.threshold, "info": self.info}

    @classmethod
    def from_dict(cls, d: Mapping) -> RiskModel:
        if d.get("format") != FORMAT:
            raise UserError(f"not a risk model (format {d.get('format')!r}): write one with `workbench eval risk`")
        if tuple(d["features"]) != FEATURES:
            raise UserError("the risk model was trained on other features (an older version): train it again with "
                            "`workbench eval risk`")
        return cls(np.asarray(d["mean"]), np.asarray(d["std"]),
                   [(np.asarray(w, dtype=float), np.asarray(b, dtype=float)) for w, b in d["weights"]],
                   d.get("threshold"), dict(d.get("info") or {}))


def fit_risk(runs: Sequence[tuple[np.ndarray, bool]], hidden: int = 0, l2: float = 1e-2, seed: int = 0,
             iterations: int = 400) -> RiskModel:
    """Fit a `RiskModel` to runs `(features (T, F), failed)`: every tick labelled with its run's outcome, each run
    weighing 1 in all (its ticks 1/T each), full-batch Adam on the weighted cross-entropy + `l2` x the weights' mean
    square. `hidden` 0: logistic regression; else one tanh layer of that width."""
    import torch

    torch.set_num_threads(1)  # a few thousand rows: threads only contend with the simulation workers
    if not runs:
        raise UserError("no runs to fit the risk model on: record some with `workbench eval confidence`")
    labels = np.array([bool(failed) for _, failed in runs])
    if labels.all() or not labels.any():
        raise UserError(f"the risk model needs failing and succeeding runs ({int(labels.sum())} of {len(runs)} "
                        f"failed): add positions where the learned policy fails (or succeeds) to the rollouts")
    x = np.concatenate([f for f, _ in runs])
    y = np.concatenate([np.full(len(f), float(failed)) for f, failed in runs])
    w = np.concatenate([np.full(len(f), 1.0 / max(len(f), 1)) for f, _ in runs])
    mean = np.nanmean(x, axis=0)
    std = np.nanstd(x, axis=0)
    std = np.where(std > 1e-12, std, 1.0)
    xs = np.nan_to_num((x - mean) / std, nan=0.0)
    gen = torch.Generator().manual_seed(seed)
    sizes = [len(FEATURES), *([hidden] if hidden else []), 1]
    params = []
    for a, b in zip(sizes[:-1], sizes[1:], strict=True):
        params += [(torch.randn(a, b, generator=gen, dtype=torch.float64) / np.sqrt(a)).requires_grad_(),
                   torch.zeros(b, dtype=torch.float64, requires_grad=True)]
    X, Y, W = (torch.as_tensor(v, dtype=torch.float64) for v in (xs, y, w / w.sum()))
    optimiser = torch.optim.Adam(params, lr=0.05)
    for _ in range(iterations):
        optimiser.zero_grad()
        h = X
        for k in range(0, len(params), 2):
            h = h @ params[k] + params[k + 1]
            if k < len(params) - 2:
                h = torch.tanh(h)
        loss = (W * torch.nn.functional.binary_cross_entropy_with_logits(h[:, 0], Y, reduction="none")).sum()
        loss = loss + l2 * sum((p ** 2).mean() for p in params[0::2])
        loss.backward()
        optimiser.step()
    weights = [(params[k].detach().numpy().copy(), params[k + 1].detach().numpy().copy())
               for k in range(0, len(params), 2)]
    return RiskModel(mean, std, weights, info={"runs": len(runs), "failed_runs": int(labels.sum()), "hidden": hidden,
                                               "l2": l2, "seed": seed, "iterations": iterations})


def calibrate_threshold(model: RiskModel, succeeded_scores: Sequence[float], quantile: float = 0.95) -> float:
    """The hand-over threshold as ThriftyDAgger calibrates its risk: a high `quantile` of the risk of runs that
    succeeded (validation runs the model was not fitted on), so at most ~(1 - quantile) of such scoops are handed
    over needlessly. Needs no failures in the validation set."""
    values = np.asarray(succeeded_scores, dtype=float)
    if values.size == 0:
        raise UserError("no succeeding validation run to calibrate the risk threshold on: add validation positions "
                        "where the learned policy succeeds")
    if not 0 < quantile < 1:
        raise UserError(f"the risk quantile must be in (0, 1), got {quantile}; e.g. 0.95")
    return float(np.quantile(values, quantile))
