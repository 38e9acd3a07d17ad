"""Confidence signals, their quantile calibration and a hysteresis hand-over gate.

Signals (higher = less familiar):
    ``novelty``     the DCAE's reconstruction error on the current crop (mean squared error over
                    pixels in [0, 1]); the paper's experiment 2 fails on exactly a bowl the DCAE
                    does not reconstruct.
    ``surprise``    the LSTM's surprise: the mean squared difference, in the LSTM's normalised
                    units, between the features it predicted for this step and the DCAE features
                    of the crop that actually arrived.
    ``mc_variance`` optional MC-dropout spread: the mean over features of the variance of the DCAE
                    features across dropout draws of its fully connected head.
    ``feature_novelty`` how far the LSTM's current normalised input ``[features, joints]`` is from
                    the training inputs at the same phase of the scoop: the mean RMS distance to the
                    5 nearest training inputs within +-10 steps of the same step since the start
                    (``learners.feature_bank``; the bank travels in the LSTM checkpoint). High when the
                    DCAE reconstructs a crop well but the LSTM never saw its features with these joints.
    ``ensemble``    the disagreement of K LSTMs (the main one and K - 1 trained on bootstrap resamples
                    of the training episodes, ``learners.ensemble``): the mean over joints of the
                    variance across members of the predicted next joints, normalised units. High
                    where the demonstrations did not go and each member extrapolates its own way.
    ``force``       the wrist force |F| (low-passed), calibrated on the demonstrations; measured by the
                    hybrid executor, not by the predictor (which sees no wrench).
    ``force_surprise`` a force-aware LSTM's surprise at the contact: |the contact force it predicted for
                    this step - the one sensed| (N, the 5 Hz-filtered contact force), read whether or not the
                    force is an input. High when it expects the demonstrator's press where the spoon meets
                    nothing (passing above thin barley), or meets what it did not expect. Emitted, not
                    calibrated (no threshold: no gate watches it) until its worth is measured
                    (`workbench eval confidence` scores every emitted signal).

Each is calibrated on held-out in-distribution data into a high threshold (quantile ``q``, 0.99 by
default, as ThriftyDAgger) and a lower one (0.90) for switching back (hysteresis); both travel in
the checkpoint as a ``Calibration``. ``novelty`` and ``mc_variance`` are in the DCAE checkpoint (on its
held-out crops) and again in the LSTM checkpoint (on the LSTM's held-out episodes' crops, which the predictor
uses: familiar for the learned policy is what it learned from); ``surprise``, ``feature_novelty``, ``ensemble``,
and ``force`` are the LSTM checkpoint's. An LSTM checkpoint
from before ``feature_novelty`` and ``ensemble`` existed lacks their thresholds, bank and members; the
predictor then leaves them out of its signals, and the hybrid notes it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from learners.episodes.errors import UserError
from learners.episodes.force import FORCE_CUTOFF_HZ, LowPass

if TYPE_CHECKING:  # torch only for the signals' type hints: the gate and calibration import without it
    import torch

    from learners.dcae import DCAE

SIGNALS = ("novelty", "surprise", "mc_variance", "force", "feature_novelty", "ensemble", "force_surprise")


def reconstruction_error(model: DCAE, images: torch.Tensor) -> torch.Tensor:
    """Per-image reconstruction MSE ``(B,)`` of float images ``(B, C, H, W)`` in [0, 1] (call in eval mode)."""
    recon, _ = model(images)
    return (recon.float() - images.float()).pow(2).flatten(1).mean(1)


def mc_dropout_variance(model: DCAE, images: torch.Tensor, samples: int) -> torch.Tensor:
    """Per-image MC-dropout variance ``(B,)``: mean over features of the variance across ``samples`` draws."""
    if samples < 2:
        raise UserError(f"MC-dropout needs at least 2 samples, got {samples}")
    return model.mc_features(images, samples).float().var(0).mean(1)


def feature_surprise(predicted: torch.Tensor | np.ndarray, actual: torch.Tensor | np.ndarray) -> np.ndarray:
    """Mean squared difference over the last axis between predicted and actual normalised features."""
    p = predicted.detach().cpu().numpy() if hasattr(predicted, "detach") else np.asarray(predicted)
    a = actual.detach().cpu().numpy() if hasattr(actual, "detach") else np.asarray(actual)
    return np.mean((p.astype(np.float64) - a) ** 2, axis=-1)


@dataclass(frozen=True)
class Threshold:
    """One signal's calibrated thresholds.

    Attributes:
        signal: one of ``SIGNALS``.
        high: hand over above this value (the ``quantile`` of the calibration values).
        low: resume below this value (the ``low_quantile``).
        quantile, low_quantile: the quantiles used.
        samples: how many values the quantiles were taken over.
        source: ``"held-out"`` or ``"training"`` (no held-out data: thresholds are optimistic).
        mean, std, maximum: statistics of the calibration values.
        params: how the signal is computed (e.g. ``{"samples": 8}`` for ``mc_variance``).
    """

    signal: str
    high: float
    low: float
    quantile: float
    low_quantile: float
    samples: int
    source: str = "held-out"
    mean: float = 0.0
    std: float = 0.0
    maximum: float = 0.0
    params: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {k: (dict(v) if isinstance(v, dict) else v) for k, v in self.__dict__.items()}


def force_magnitudes(ft: np.ndarray, rate_hz: float, cutoff_hz: float = FORCE_CUTOFF_HZ) -> np.ndarray:
    """The ``force`` signal: |F| of wrist wrenches ``ft`` ``(T, 6)`` (N, N m) sampled at ``rate_hz``,
    low-passed at ``cutoff_hz`` (the protective stop's filter, ``learners.episodes.force.LowPass``), N ``(T,)``."""
    dt, contact = 1.0 / rate_hz, LowPass(cutoff_hz)
    out = np.zeros(len(ft))
    for k, wrench in enumerate(np.asarray(ft, dtype=np.float64)):
        out[k] = np.linalg.norm(contact.update(wrench[:3], dt))
    return out


def demonstrated_peak(force: Threshold) -> float:
    """The largest filtered |F| (N) among the calibration values of a ``force`` threshold: the hardest press
    of the demonstrations, which a learned scoop is held to. ``force.high`` where the checkpoint predates
    ``maximum`` (stored as 0)."""
    if force.signal != "force":
        raise UserError(f"demonstrated_peak needs the force threshold, got {force.signal!r}")
    return force.maximum if force.maximum > 0 else force.high


def calibrate(signal: str, values: np.ndarray, quantile: float = 0.99, low_quantile: float = 0.90,
              source: str = "held-out", params: Mapping | None = None) -> Threshold:
    """Thresholds for ``signal`` from in-distribution ``values`` (finite ones only).

    Raises:
        ValueError: unknown signal, bad quantiles, or no finite values.
    """
    if signal not in SIGNALS:
        raise UserError(f"unknown confidence signal {signal!r}; use one of {SIGNALS}")
    if not 0.0 < low_quantile <= quantile < 1.0:
        raise UserError(f"need 0 < low_quantile <= quantile < 1, got {low_quantile}, {quantile}; e.g. 0.90 and 0.99")
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    v = v[np.isfinite(v)]
    if v.size == 0:
        raise UserError(f"no finite {signal} values to calibrate on; hold out at least one episode")
    return Threshold(signal, float(np.quantile(v, quantile)), float(np.quantile(v, low_quantile)), quantile,
                     low_quantile, int(v.size), source, float(v.mean()), float(v.std()), float(v.max()),
                     dict(params or {}))


@dataclass(frozen=True)
class Confidence:
    """One step's signals against their high thresholds. Signals not available this step are absent
    (``surprise`` on the first step after ``reset()``, ``mc_variance`` when MC-dropout is off,
    ``feature_novelty`` and ``ensemble`` with an LSTM checkpoint from before them or trained without)."""

    signals: dict[str, float]
    thresholds: dict[str, float]

    @property
    def ratios(self) -> dict[str, float]:
        """``signal / high threshold`` for each calibrated signal; above 1 means unfamiliar."""
        return {k: v / max(self.thresholds[k], 1e-12) for k, v in self.signals.items() if k in self.thresholds}

    @property
    def ratio(self) -> float:
        """The largest ratio (0 when no calibrated signal is available)."""
        return max(self.ratios.values(), default=0.0)

    @property
    def exceeded(self) -> tuple[str, ...]:
        """Signals above their high threshold."""
        return tuple(k for k, r in self.ratios.items() if r > 1.0)

    @property
    def is_confident(self) -> bool:
        """True when no signal exceeds its high threshold."""
        return not self.exceeded


@dataclass(frozen=True)
class Calibration:
    """The thresholds of a model (or, merged, of a DCAE + LSTM pair)."""

    thresholds: tuple[Threshold, ...] = ()

    def get(self, signal: str) -> Threshold | None:
        return next((t for t in self.thresholds if t.signal == signal), None)

    @property
    def signals(self) -> tuple[str, ...]:
        return tuple(t.signal for t in self.thresholds)

    def merged(self, other: Calibration) -> Calibration:
        """This calibration plus ``other``'s signals (``other`` wins where both have one)."""
        mine = [t for t in self.thresholds if other.get(t.signal) is None]
        return Calibration(tuple(mine) + other.thresholds)

    def assess(self, signals: Mapping[str, float]) -> Confidence:
        """Wrap one step's signal values with the high thresholds."""
        return Confidence({k: float(v) for k, v in signals.items()},
                          {t.signal: t.high for t in self.thresholds})

    def to_dict(self) -> dict:
        return {"thresholds": [t.to_dict() for t in self.thresholds]}

    @classmethod
    def from_dict(cls, d: Mapping) -> Calibration:
        return cls(tuple(Threshold(**t) for t in d.get("thresholds", [])))


@dataclass(frozen=True)
class GateSwitch:
    """Why a ``HandoverGate`` switched.

    Attributes:
        to_learner: True for a hand-back to the learner, False for a hand-over away from it.
        signal: the deciding signal: on a hand-over the one furthest above its threshold at the switching
            step; on a hand-back the one closest to its low threshold ("" when no calibrated signal was
            available).
        value: that signal's value at the switching step, in the signal's own units.
        threshold: its calibrated threshold: the high one on a hand-over, the low one on a hand-back.
        ticks: consecutive steps the condition held (``persistence`` or ``patience``).
        margin: the hand-over's factor on the high threshold (1 on a hand-back).
    """

    to_learner: bool
    signal: str
    value: float
    threshold: float
    ticks: int
    margin: float = 1.0

    @property
    def ratio(self) -> float:
        """``value / threshold``."""
        return self.value / max(self.threshold, 1e-12)

    def describe(self) -> str:
        """One line for logs, e.g. "surprise above 2x its threshold for 3 ticks (now 3.41x: 0.0123 vs 0.0036)"."""
        if self.to_learner:
            detail = f" ({self.signal} {self.value:.3g} < {self.threshold:.3g})" if self.signal else ""
            return f"every signal below its low threshold for {self.ticks} ticks{detail}"
        return (f"{self.signal} above {self.margin:g}x its threshold for {self.ticks} ticks "
                f"(now {self.ratio:.2f}x: {self.value:.3g} vs threshold {self.threshold:.3g})")


class HandoverGate:
    """Hysteresis over confidence signals (ThriftyDAgger style), with persistence against one-step spikes.

    ``update(confidence)`` returns True while the learner may act. It hands over (returns False) once some
    calibrated signal has been above ``margin`` x its high threshold for ``persistence`` consecutive steps.
    With ``patience`` set it hands back after every available calibrated signal has stayed below its low
    threshold for ``patience`` consecutive steps; with ``patience=None`` a hand-over is final.
    ``switched`` tells what the latest ``update`` did (a ``GateSwitch``, or None) and ``switches`` lists
    every switch since ``reset()``.

    Args:
        calibration: the low thresholds for the hand-back (high ones come with each ``Confidence``);
            may be None when ``patience`` is None.
        patience: calm steps before handing back; None: never hand back.
        margin: a signal counts as unfamiliar above ``margin`` x its high threshold (1: the threshold).
        persistence: consecutive unfamiliar steps before the hand-over (1: at the first).
    """

    def __init__(self, calibration: Calibration | None = None, patience: int | None = 3, margin: float = 1.0,
                 persistence: int = 1) -> None:
        if patience is not None and patience < 1:
            raise UserError(f"patience must be >= 1 step (or None: never hand back), got {patience}")
        if patience is not None and calibration is None:
            raise UserError("handing back needs the calibration's low thresholds: pass calibration= or "
                             "patience=None")
        if persistence < 1:
            raise UserError(f"persistence must be at least 1 tick, got {persistence}")
        if not margin > 0:
            raise UserError(f"margin must be positive, got {margin}; e.g. 2.0 for twice the threshold")
        self.calibration = calibration
        self.patience, self.margin, self.persistence = patience, margin, persistence
        self.reset()

    def reset(self) -> None:
        """Start in the learner's hands."""
        self.learner_in_control = True
        self.switched: GateSwitch | None = None
        self.switches: list[GateSwitch] = []
        self._low_steps = 0
        self._calm_steps = 0

    def update(self, confidence: Confidence) -> bool:
        """Feed one step's signals; True while the learner may act."""
        self.switched = None
        if self.learner_in_control:
            ratios = confidence.ratios
            low = {k: r for k, r in ratios.items() if r > self.margin}
            self._low_steps = self._low_steps + 1 if low else 0
            if self._low_steps >= self.persistence:
                worst = max(low, key=low.get)
                self._switch(GateSwitch(False, worst, confidence.signals[worst], confidence.thresholds[worst],
                                        self._low_steps, self.margin))
        elif self.patience is not None:
            lows = {k: (v, t.low) for k, v in confidence.signals.items()
                    if (t := self.calibration.get(k)) is not None}
            calm = all(v < lo for v, lo in lows.values())
            self._calm_steps = self._calm_steps + 1 if calm else 0
            if self._calm_steps >= self.patience:
                closest = max(lows, key=lambda k: lows[k][0] / max(lows[k][1], 1e-12), default="")
                value, low = lows.get(closest, (0.0, 0.0))
                self._switch(GateSwitch(True, closest, value, low, self._calm_steps))
        return self.learner_in_control

    def _switch(self, switch: GateSwitch) -> None:
        self.learner_in_control = switch.to_learner
        self.switched = switch
        self.switches.append(switch)
        self._low_steps = self._calm_steps = 0
