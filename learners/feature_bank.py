"""The ``feature_novelty`` confidence signal: how far the LSTM's current input is from what it was trained on,
at the same phase of the scoop.

The bank holds the training episodes' normalised LSTM inputs ``[DCAE features, joints]`` (the
``MinMaxNormaliser``'s units, [-0.9, 0.9] per coordinate), each with its step index in its episode.
For the input ``x`` at step ``t`` since ``reset()``:

    feature_novelty = mean over the k nearest bank rows r with |step_r - t| <= window of
                      ||x - x_r|| / sqrt(D)                           (RMS per coordinate, normalised units)

Why this design:
    * A crop the DCAE reconstructs well (``novelty`` calm) can still give features, or a feature and joint
      combination, that the LSTM never saw: a bowl at a new place moves the features and the LSTM replays
      the demonstrations' joints against them. The LSTM, not the DCAE, is then out of its depth, and
      only a distance in the LSTM's own input space says so.
    * Per phase: the same pose is ordinary while approaching the bowl and alarming half-way through the
      scoop, so a row only counts as a neighbour when it was seen at about the same time since the start.
      A window of steps rather than the time index appended as an extra coordinate: it needs no scale
      between time and the 16 normalised coordinates, and its width has a meaning (``window=10``: +-1 s at
      10 Hz, about the timing spread between demonstrations of the same scoop).
    * When fewer than ``k`` rows lie within the window (a scoop running longer than every demonstration),
      the window widens to the ``k`` rows nearest in time: such an input is compared with the latest phase
      the bank has rather than reading as infinitely far.
    * The mean over k neighbours (5) rather than the nearest one: one stray training frame near the input
      should not make it familiar.
    * The sensed vector, not the closed-loop mix (``input_ratio`` < 1): the mix is pulled towards the LSTM's
      own prediction, which hides what is new.

The bank is bounded (``size`` rows, 4000 by default, 256 KB): when the training episodes hold more, evenly
spaced rows in episode and step order are kept (deterministic). It holds the training episodes only, so a
held-out episode, which calibrates the threshold, never finds itself; on training data (no held-out
episode) each episode is compared against the others (``exclude``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from learners.episodes.errors import UserError


@dataclass(frozen=True, eq=False)
class FeatureBank:
    """Normalised training inputs with their phase; see the module docstring.

    Attributes:
        inputs: float32 ``(N, D)`` normalised LSTM inputs.
        steps: int32 ``(N,)`` step index of each row in its episode (0 = the first frame).
        episodes: int32 ``(N,)`` index of each row's training episode (the order of the provenance's
            ``train_episodes``).
        k: neighbours averaged.
        window: phase half-width, steps.
        rows: training rows before subsampling.
    """

    inputs: np.ndarray
    steps: np.ndarray
    episodes: np.ndarray
    k: int = 5
    window: int = 10
    rows: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "inputs", np.ascontiguousarray(self.inputs, dtype=np.float32))
        object.__setattr__(self, "steps", np.asarray(self.steps, dtype=np.int32).reshape(-1))
        object.__setattr__(self, "episodes", np.asarray(self.episodes, dtype=np.int32).reshape(-1))
        if self.inputs.ndim != 2 or not len(self.inputs) == len(self.steps) == len(self.episodes):
            raise UserError(f"feature bank: inputs {self.inputs.shape}, steps {self.steps.shape} and episodes "
                             f"{self.episodes.shape} do not match; rebuild it with FeatureBank.build")
        if len(self.inputs) == 0:
            raise UserError("feature bank is empty: train on at least one episode")
        check_params(self.k, self.window)

    @classmethod
    def build(cls, sequences: Sequence[np.ndarray], k: int = 5, window: int = 10, size: int = 4000) -> FeatureBank:
        """A bank of the normalised training ``sequences`` ``(T_i, D)``, at most ``size`` rows."""
        check_params(k, window)
        if size < k:
            raise UserError(f"feature bank size {size} is below its k={k} neighbours; use e.g. 4000")
        seqs = [np.asarray(s, dtype=np.float32) for s in sequences if len(s)]
        if not seqs:
            raise UserError("no training steps for the feature bank; select episodes with frames")
        inputs = np.concatenate(seqs)
        steps = np.concatenate([np.arange(len(s)) for s in seqs])
        episodes = np.concatenate([np.full(len(s), e) for e, s in enumerate(sequences) if len(s)])
        keep = np.unique(np.linspace(0, len(inputs) - 1, num=min(size, len(inputs))).round().astype(int))
        return cls(inputs[keep], steps[keep], episodes[keep], k, window, len(inputs))

    @property
    def dim(self) -> int:
        return self.inputs.shape[1]

    def distance(self, x: np.ndarray, step: int, keep: np.ndarray | None = None) -> float:
        """The signal for one normalised input ``x`` ``(D,)`` at ``step`` since the start (``keep``: a row mask);
        NaN when no row is left."""
        rows, steps = (self.inputs, self.steps) if keep is None else (self.inputs[keep], self.steps[keep])
        if len(rows) == 0:
            return float("nan")
        k = min(self.k, len(rows))
        dt = np.abs(steps - int(step))
        near = dt <= self.window
        if np.count_nonzero(near) < k:  # later than the demonstrations: the k rows nearest in time
            near = dt <= np.partition(dt, k - 1)[k - 1]
        d = np.sqrt(np.mean(np.square(rows[near] - np.asarray(x, dtype=np.float32)), axis=1))
        return float(np.partition(d, k - 1)[:k].mean())

    def distances(self, sequence: np.ndarray, exclude: int | None = None) -> np.ndarray:
        """The signal at every step of one normalised episode ``(T, D)`` (steps 0..T-1), float64 ``(T,)``.

        Args:
            exclude: a training episode's index whose rows are left out (calibrating on training data).
        """
        seq = np.asarray(sequence, dtype=np.float32)
        if seq.ndim != 2 or seq.shape[1] != self.dim:
            raise UserError(f"feature bank holds {self.dim}-dimensional inputs, got an episode of shape {seq.shape}")
        keep = None if exclude is None else self.episodes != exclude
        return np.array([self.distance(x, t, keep) for t, x in enumerate(seq)], dtype=np.float64)

    def params(self) -> dict:
        """What the ``feature_novelty`` threshold records about how it was computed."""
        return {"k": self.k, "window": self.window, "bank": len(self.inputs), "rows": self.rows}

    def arrays(self) -> dict[str, np.ndarray]:
        return {"inputs": self.inputs, "steps": self.steps, "episodes": self.episodes}

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray], params: Mapping) -> FeatureBank:
        return cls(arrays["inputs"], arrays["steps"], arrays["episodes"], int(params["k"]), int(params["window"]),
                   int(params.get("rows", 0)))


def check_params(k: int, window: int) -> None:
    if int(k) < 1:
        raise UserError(f"feature_novelty needs k >= 1 neighbours, got {k}; e.g. 5")
    if int(window) < 0:
        raise UserError(f"feature_novelty's phase window must be >= 0 steps, got {window}; e.g. 10")
