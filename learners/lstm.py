"""The LSTM-RNN (sections III-B, IV-B): DCAE features + 6 joint angles at t -> both at t+1.

The input vector is ``x_t = [z_t (F features), q_t (6 joint angles, rad)]``, min-max normalised per
dimension into ``norm_range`` with statistics fitted on the training sequences (EIPL's convention)
and stored in the checkpoint; the output is the normalised ``x_{t+1}``, "a mixture of the next
motion and surrounding situation". Training adds Gaussian noise to the inputs only (EIPL), and
trains on windows of ``window`` steps that start from a zero state, exactly as the online predictor
runs its fixed-length queue.

Shapes: ``(B, T, D)`` with ``D = F + 6``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import torch
from torch import nn

from learners.configs import LSTMConfig  # noqa: F401 - re-exported: it lived here
from learners.episodes.errors import UserError


@dataclass(frozen=True)
class MinMaxNormaliser:
    """Per-dimension min-max normalisation into ``[low, high]``; constant dimensions map to the middle."""

    minimum: tuple[float, ...]
    maximum: tuple[float, ...]
    low: float = -0.9
    high: float = 0.9

    def __post_init__(self) -> None:
        object.__setattr__(self, "minimum", tuple(float(v) for v in self.minimum))
        object.__setattr__(self, "maximum", tuple(float(v) for v in self.maximum))
        if len(self.minimum) != len(self.maximum):
            raise ValueError("MinMaxNormaliser: minimum and maximum differ in length")

    @classmethod
    def fit(cls, arrays: Sequence[np.ndarray], low: float = -0.9, high: float = 0.9) -> MinMaxNormaliser:
        """Fit on sequences ``(T_i, D)``."""
        stacked = np.concatenate([np.asarray(a, dtype=np.float64) for a in arrays])
        return cls(tuple(stacked.min(0)), tuple(stacked.max(0)), low, high)

    @property
    def dim(self) -> int:
        return len(self.minimum)

    def _scale(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = np.asarray(self.minimum), np.asarray(self.maximum)
        span = np.where(hi - lo > 1e-8, hi - lo, 1.0)
        centre = np.where(hi - lo > 1e-8, lo, lo - 0.5 * span)
        return centre, span

    def normalise(self, x: np.ndarray) -> np.ndarray:
        """Raw ``(..., D)`` -> normalised float32."""
        centre, span = self._scale()
        return ((np.asarray(x) - centre) / span * (self.high - self.low) + self.low).astype(np.float32)

    def denormalise(self, y: np.ndarray) -> np.ndarray:
        """Normalised ``(..., D)`` -> raw float64."""
        centre, span = self._scale()
        return (np.asarray(y, dtype=np.float64) - self.low) / (self.high - self.low) * span + centre

    def tensors(self, device: torch.device | str = "cpu") -> tuple[torch.Tensor, torch.Tensor]:
        """``(scale, offset)`` float32 tensors with ``normalised = raw * scale + offset``."""
        centre, span = self._scale()
        scale = (self.high - self.low) / span
        return (torch.tensor(scale, dtype=torch.float32, device=device),
                torch.tensor(self.low - centre * scale, dtype=torch.float32, device=device))

    def to_dict(self) -> dict:
        return {"minimum": list(self.minimum), "maximum": list(self.maximum), "low": self.low, "high": self.high}

    @classmethod
    def from_dict(cls, d: dict) -> MinMaxNormaliser:
        return cls(tuple(d["minimum"]), tuple(d["maximum"]), float(d["low"]), float(d["high"]))


class SequenceLSTM(nn.Module):
    """Stacked LSTM plus a linear read-out.

    ``forward(x (B, T, D), state=None) -> (y (B, T, chunk * D), (h, c))``; ``y_t`` predicts ``x_{t+1}`` (with
    ``chunk`` K > 1, ``x_{t+1} .. x_{t+K}`` one after the other; ``chunk_outputs`` splits them).
    """

    def __init__(self, config: LSTMConfig | None = None) -> None:
        super().__init__()
        self.config = cfg = config or LSTMConfig()
        self.lstm = nn.LSTM(cfg.input_dim, cfg.hidden_size, cfg.num_layers, batch_first=True,
                            dropout=cfg.dropout if cfg.num_layers > 1 else 0.0)
        self.head = nn.Linear(cfg.hidden_size, cfg.output_dim)

    def forward(self, x: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor] | None = None
                ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        out, state = self.lstm(self.read(x), state)
        return self.head(out), state

    def read(self, x: torch.Tensor) -> torch.Tensor:
        """The inputs as the LSTM reads them (``mask_inputs``: a force kept out of the input is held constant);
        ``x`` itself is left as it is."""
        cfg = self.config
        return mask_inputs(cfg, x.clone()) if cfg.force_dim and not cfg.force_input else x

    def last_output(self, x: torch.Tensor) -> torch.Tensor:
        """The head's output after the last step of ``x`` ``(1, T, D)`` from a zero state: ``(chunk * D,)``."""
        out, _ = self.lstm(self.read(x))
        return self.head(out[0, -1])


def chunk_outputs(config: LSTMConfig, y):
    """A head output ``(..., chunk * D)`` as ``(..., chunk, D)``: row k stands for the input k + 1 steps ahead."""
    return y.reshape(*y.shape[:-1], config.chunk, config.input_dim)


def step_targets(config: LSTMConfig, x_now, x_next):
    """What the head learns to output after input ``x_now`` when ``x_next`` follows (normalised ``(..., D)``, numpy
    or torch): ``x_next`` itself, with ``joint_target`` "increment" the joints' scaled change instead."""
    y = x_next.clone() if isinstance(x_next, torch.Tensor) else np.array(x_next, copy=True)
    if config.joint_target == "increment":
        js = config.joints
        y[..., js] = (x_next[..., js] - x_now[..., js]) * _scale_like(config, x_next)
    return y


def predicted_inputs(config: LSTMConfig, x_now, y):
    """The normalised next input ``(..., D)`` a head output ``y`` stands for after input ``x_now``: ``y`` itself, with
    ``joint_target`` "increment" the input's joints plus the unscaled increment (the inverse of ``step_targets``)."""
    if config.joint_target != "increment":
        return y
    out = y.clone() if isinstance(y, torch.Tensor) else np.array(y, copy=True)
    js = config.joints
    out[..., js] = x_now[..., js] + y[..., js] / _scale_like(config, y)
    return out


def _scale_like(config: LSTMConfig, like):
    if len(config.increment_scale) != config.joint_dim:
        raise UserError(f"joint_target 'increment' needs increment_scale for {config.joint_dim} joints (fitted by "
                        f"fit_increment_scale on the training sequences); this config has {config.increment_scale}")
    if isinstance(like, torch.Tensor):
        return torch.tensor(config.increment_scale, dtype=like.dtype, device=like.device)
    return np.asarray(config.increment_scale, dtype=np.asarray(like).dtype)


def fit_increment_scale(config: LSTMConfig, sequences: Sequence[np.ndarray]) -> LSTMConfig:
    """``config`` with ``increment_scale`` fitted on normalised training sequences ``(T_i, D)`` (each joint's
    1 / (3 std) of its one-step change: three standard deviations map to 1); unchanged for absolute targets."""
    if config.joint_target != "increment":
        return config
    steps = np.concatenate([np.diff(np.asarray(s, dtype=np.float64)[:, config.joints], axis=0) for s in sequences])
    std = steps.std(0)
    return replace(config, increment_scale=tuple(float(1.0 / (3.0 * max(v, 1e-6))) for v in std))


def mask_inputs(config: LSTMConfig, x):
    """Normalised inputs ``(..., D)`` as the LSTM reads them: with ``force_input`` False the force slot held at the
    normalised range's middle (in place for numpy and torch alike; returns ``x``)."""
    if config.force_dim and not config.force_input:
        x[..., config.force] = 0.5 * sum(config.norm_range)
    return x


def make_windows(sequences: Sequence[np.ndarray], window: int) -> list[tuple[int, int, int]]:
    """Training windows ``(sequence index, start, length)``: every start of a full window of ``window``
    inputs (each with its next-step target), or the whole sequence when it is shorter."""
    out = []
    for k, seq in enumerate(sequences):
        steps = len(seq) - 1  # inputs that have a next-step target
        if steps < 1:
            continue
        length = min(window, steps)
        out += [(k, s, length) for s in range(steps - length + 1)]
    if not out:
        raise UserError("no sequence has two or more steps; the LSTM needs episodes of at least 2 frames")
    return out


def window_batch(sequences: Sequence[np.ndarray], windows: Sequence[tuple[int, int, int]],
                 config: LSTMConfig | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(inputs (B, L, D), targets (B, L, chunk * D), mask (B, L))`` for the given windows, zero padded to the
    longest; the targets are ``step_targets`` under ``config`` (None: the next inputs themselves). A chunk's steps
    past a sequence's end hold its last input, as the recorded actions hold the last pose."""
    length = max(w[2] for w in windows)
    dim = sequences[windows[0][0]].shape[1]
    chunk = 1 if config is None else config.chunk
    x = np.zeros((len(windows), length, dim), np.float32)
    y = np.zeros((len(windows), length, chunk, dim), np.float32)
    mask = np.zeros((len(windows), length), np.float32)
    for b, (k, s, n) in enumerate(windows):
        seq = sequences[k]
        x[b, :n] = seq[s:s + n]
        for ahead in range(chunk):
            following = seq[np.minimum(np.arange(s + 1 + ahead, s + 1 + ahead + n), len(seq) - 1)]
            y[b, :n, ahead] = following if config is None else step_targets(config, seq[s:s + n], following)
        mask[b, :n] = 1.0
    return x, y.reshape(len(windows), length, chunk * dim), mask


def queue_predictions(model: SequenceLSTM, sequence: np.ndarray, window: int) -> np.ndarray:
    """Offline, batched equivalent of the online queue: the prediction made after each input.

    Args:
        sequence: normalised ``(T, D)``.

    Returns:
        ``(T, D)``; row t is the next input the predictor predicts after pushing ``sequence[t]`` with a queue of
        ``window`` (from a zero state over ``sequence[max(0, t - window + 1): t + 1]``), as ``predicted_inputs``;
        with ``chunk`` > 1 the chunk's first step (the online predictor's temporal ensemble also weighs the
        earlier chunks' predictions for that step).
    """
    x = torch.as_tensor(np.asarray(sequence, dtype=np.float32))
    n = len(x)
    was = model.training
    model.eval()
    with torch.inference_mode():
        head, _ = model(x[None, : min(window, n)])
        parts = [head[0]]
        if n > window:
            tails = x.unfold(0, window, 1)[1:].transpose(1, 2)  # windows starting at 1 .. n - window
            y, _ = model(tails)
            parts.append(y[:, -1])
    model.train(was)
    first = chunk_outputs(model.config, torch.cat(parts))[:, 0]
    return predicted_inputs(model.config, np.asarray(sequence, dtype=np.float32), first.numpy())
