"""The learners' training and model configurations: frozen dataclasses, numpy-free and torch-free.

They live apart from the models and loops so that a command line (`workbench train`) reads its defaults
from them without importing torch. `learners.train`, `learners.lstm` and `learners.jobs` re-export them:

    DCAETrainConfig, LSTMTrainConfig   optimisation settings (paper: Adam, batch 32, 50 epochs / 3000 iterations)
    LSTMConfig                         the LSTM-RNN's architecture and input handling
    CalibrationConfig                  hold-out fraction and confidence-threshold quantiles
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass, fields

from learners.episodes.errors import UserError

_PRECISIONS = ("auto", "fp32", "bf16")
_LR_SCHEDULES = ("constant", "cosine")
JOINT_TARGETS = ("absolute", "increment")


# The devices training accepts (the CLI checks --device against the same pattern before any work).
TRAINING_DEVICES = re.compile(r"^(auto|cpu|cuda(:\d+)?)$")


def _check_common(cls: str, batch_size: int, lr: float, device: str, threads: int | None) -> None:
    if batch_size < 1:
        raise UserError(f"{cls}.batch_size={batch_size}: must be >= 1 (the paper uses 32)")
    if not lr > 0:
        raise UserError(f"{cls}.lr={lr}: must be > 0, e.g. 1e-3")
    if not TRAINING_DEVICES.match(device):
        raise UserError(f"{cls}.device={device!r}: use auto, cpu, cuda or cuda:N")
    if threads is not None and threads < 1:
        raise UserError(f"{cls}.threads={threads}: must be >= 1, or None for torch's default")


# The bowl-position objective's weight the commands train with (`workbench train dcae`, `workbench demo`): on the
# demo's data it took the bowl probe at positions the DCAE never saw from 4.2 to 1.1 cm for 2.4 dB of PSNR; a
# weight of 1 reaches 0.7-1.1 cm but costs 3.2 dB, and at the paper's scale the bowls' colours and the spoon
# (docs/learners.md, "Asking the code for the bowl"). The library default stays 0, the paper's objective.
RECOMMENDED_POSITION_WEIGHT = 0.3


@dataclass(frozen=True)
class DCAETrainConfig:
    """DCAE optimisation settings (paper: Adam, batch 32, 50 epochs).

    ``position_weight`` > 0 adds an auxiliary objective the paper does not have: a linear head regresses
    each crop's bowl position (standardised) from the 10 features, its MSE weighted by this much beside
    the reconstruction's, so the code carries where the bowl is in a form a linear map reads (docs/learners.md,
    "Asking the code for the bowl"). The encoder and decoder are the paper's either way; the head is
    dropped after training (its weights stay in the history). ``volume_weight`` > 0 asks the same head for the
    barley's level (high or low) as well. ``spoon_weight`` > 0 counts the pixels the spoon covers (masks from
    its forward kinematics, given to ``fit_dcae(..., spoon=)``) ``1 + spoon_weight`` times in the reconstruction's
    MSE: the spoon is ~2 % of a crop, so plain MSE is met with a faint streak where it is.
    """

    epochs: int = 50
    batch_size: int = 32
    lr: float = 1e-3
    weight_decay: float = 0.0
    seed: int = 0
    device: str = "auto"
    precision: str = "auto"
    threads: int | None = None
    channels_last: bool = True
    eval_batch_size: int = 256
    progress: bool = True
    foreground_weight: float = 0.0
    lr_schedule: str = "constant"
    shift_px: int = 0
    scene_weight: float = 0.0
    spoon_weight: float = 0.0
    position_weight: float = 0.0
    volume_weight: float = 0.0

    def __post_init__(self) -> None:
        if self.volume_weight < 0:
            raise UserError(f"DCAETrainConfig.volume_weight={self.volume_weight}: must be >= 0 (0 = off)")
        if self.position_weight < 0:
            raise UserError(f"DCAETrainConfig.position_weight={self.position_weight}: must be >= 0 (0 = reconstruction "
                             f"only, the paper's objective)")
        if self.scene_weight < 0:
            raise UserError(f"DCAETrainConfig.scene_weight={self.scene_weight}: must be >= 0 (0 = off)")
        if self.spoon_weight < 0:
            raise UserError(f"DCAETrainConfig.spoon_weight={self.spoon_weight}: must be >= 0 (0 = off)")
        if self.shift_px < 0:
            raise UserError(f"DCAETrainConfig.shift_px={self.shift_px}: must be >= 0 (0 = no shifts)")
        if self.foreground_weight < 0:
            raise UserError(f"DCAETrainConfig.foreground_weight={self.foreground_weight}: must be >= 0 "
                             f"(0 = plain MSE)")
        if self.lr_schedule not in _LR_SCHEDULES:
            raise UserError(f"DCAETrainConfig.lr_schedule={self.lr_schedule!r}: use one of {_LR_SCHEDULES}")
        if self.epochs < 1:
            raise UserError(f"DCAETrainConfig.epochs={self.epochs}: must be >= 1 (the paper uses 50)")
        _check_common("DCAETrainConfig", self.batch_size, self.lr, self.device, self.threads)
        if self.precision not in _PRECISIONS:
            raise UserError(f"DCAETrainConfig.precision={self.precision!r}: use one of {_PRECISIONS}")


@dataclass(frozen=True)
class LSTMTrainConfig:
    """LSTM optimisation settings (paper: Adam, batch 32, 3000 iterations).

    ``ensemble`` is K, the number of LSTMs trained for the ``ensemble`` confidence signal, the main one
    included (1 = off): the main LSTM trains as without it, the K - 1 others on bootstrap resamples of
    the training episodes under their own seeds (``learners.ensemble``), each with these settings.
    ``workers`` > 1 trains the K LSTMs side by side in that many processes on the CPU, one torch thread
    each (``learners.ensemble.fit_lstms``); 1 trains them one after another in this process.
    ``scheduled_sampling`` p > 0 trains on the model's own predictions (parallel scheduled sampling, Duckworth et
    al. 2019): each input's features and joints are, with a probability ramped linearly from 0 to p over the
    first half of training, the model's own prediction of them from the step before (one teacher-forced pass
    without gradients, then the training pass on the mixed inputs; the targets stay the recorded next steps).
    """

    iterations: int = 3000
    batch_size: int = 32
    lr: float = 1e-3
    weight_decay: float = 0.0
    grad_clip: float = 1.0
    seed: int = 0
    device: str = "auto"
    threads: int | None = None
    eval_every: int = 100
    progress: bool = True
    ensemble: int = 5
    workers: int = 1
    scheduled_sampling: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.scheduled_sampling <= 1.0:
            raise UserError(f"LSTMTrainConfig.scheduled_sampling={self.scheduled_sampling}: give the largest share "
                            f"of inputs replaced by the model's own predictions, in [0, 1] (0: off)")
        if self.workers < 1:
            raise UserError(f"LSTMTrainConfig.workers={self.workers}: must be >= 1 processes (1 = one after another)")
        if self.iterations < 1:
            raise UserError(f"LSTMTrainConfig.iterations={self.iterations}: must be >= 1 (the paper uses 3000)")
        _check_common("LSTMTrainConfig", self.batch_size, self.lr, self.device, self.threads)
        if self.eval_every < 1:
            raise UserError(f"LSTMTrainConfig.eval_every={self.eval_every}: must be >= 1")
        if self.ensemble < 1:
            raise UserError(f"LSTMTrainConfig.ensemble={self.ensemble}: must be >= 1 LSTMs (1 turns the ensemble "
                             f"signal off, 5 is the default)")


@dataclass(frozen=True)
class LSTMConfig:
    """LSTM-RNN architecture and its input handling; the paper leaves all of these open.

    Attributes:
        feature_dim: DCAE features per step (10 in the paper); must match the DCAE.
        joint_dim: joint angles per step (6).
        force_dim: contact-force components per step: 0 (the paper's LSTM, features + joints) or 3 (force-aware:
            the slave's 5 Hz-filtered contact force, world frame, N, in the input and predicted with the next
            joints, as bilateral-control imitation learning does; the episodes' ``obs/reflected_force``).
        hidden_size: LSTM units per layer.
        num_layers: stacked LSTM layers ("the model may contain multiple LSTM layers").
        dropout: dropout between stacked LSTM layers (0 with one layer).
        window: the input queue's length, online and in training (steps of the 10 Hz recording).
        input_noise_std: std of the Gaussian noise added to normalised inputs in training (0 = off).
        norm_range: the interval min-max normalisation maps each input dimension into.
        joint_target: what the head predicts for the joints: ``"absolute"`` (the paper's: the next angles,
            normalised as the inputs) or ``"increment"`` (the change to the next angles, each joint's scaled by
            ``increment_scale``; the next angles are the input's plus it). With absolute angles normalised over
            their whole range one 10 Hz step is ~1 % of it, so "next = now" is nearly free in the loss and a fixed
            point in closed loop; an increment's own scale makes standing still cost as much as any other error.
        increment_scale: per joint, normalised increment -> target (fitted by the training job: 1 / (3 std) of
            the training increments); empty unless ``joint_target`` is ``"increment"``.
        phase_input: a last input dimension, the steps since the scoop began (0, 1, ... at 10 Hz; normalised as
            the rest): the queue of ``window`` steps from a zero state otherwise has no clock, and "sitting in the
            bowl" looks the same at every second of it.
        force_input: with ``force_dim`` 3, False keeps the force out of the input (its slot held at the range's
            middle) while the head still predicts it: the predicted force is fed forward to the executor with
            no loop through the force sensed.
        chunk: steps the head predicts at once (1: the paper's next step). Above 1 the head predicts the next
            ``chunk`` inputs after each one (an action chunk, as ACT), trained on all of them, and the online
            predictor acts on the temporal ensemble of every chunk's prediction for the next step (ACT's
            exponential weights, the oldest first).
    """

    feature_dim: int = 10
    joint_dim: int = 6
    force_dim: int = 0
    hidden_size: int = 100
    num_layers: int = 2
    dropout: float = 0.0
    window: int = 30
    input_noise_std: float = 0.05
    norm_range: tuple[float, float] = (-0.9, 0.9)
    joint_target: str = "absolute"
    increment_scale: tuple[float, ...] = ()
    phase_input: bool = False
    force_input: bool = True
    chunk: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "norm_range", tuple(float(v) for v in self.norm_range))
        object.__setattr__(self, "increment_scale", tuple(float(v) for v in self.increment_scale))
        if self.joint_target not in JOINT_TARGETS:
            raise UserError(f"LSTMConfig.joint_target={self.joint_target!r}: use one of {JOINT_TARGETS}")
        if self.increment_scale and (self.joint_target != "increment" or len(self.increment_scale) != self.joint_dim
                                     or not all(v > 0 for v in self.increment_scale)):
            raise UserError(f"LSTMConfig.increment_scale={self.increment_scale}: give {self.joint_dim} positive "
                             f"scales, and only with joint_target='increment'")
        if not self.force_input and not self.force_dim:
            raise UserError("LSTMConfig.force_input=False needs force_dim=3: there is no force to keep out of the "
                            "input")
        for name in ("feature_dim", "hidden_size", "num_layers", "window", "chunk"):
            if int(getattr(self, name)) < 1:
                raise UserError(f"LSTMConfig.{name}={getattr(self, name)}: must be at least 1")
        if self.joint_dim < 0:
            raise UserError(f"LSTMConfig.joint_dim={self.joint_dim}: must be >= 0 (6 for the UR5)")
        if self.force_dim not in (0, 3):
            raise UserError(f"LSTMConfig.force_dim={self.force_dim}: use 0 (the paper's inputs) or 3 (the contact "
                             f"force, N, world frame)")
        if not 0.0 <= self.dropout < 1.0:
            raise UserError(f"LSTMConfig.dropout={self.dropout}: must be in [0, 1)")
        if self.input_noise_std < 0:
            raise UserError(f"LSTMConfig.input_noise_std={self.input_noise_std}: must be >= 0 (0 turns noise off)")
        lo, hi = self.norm_range
        if not (len(self.norm_range) == 2 and hi > lo):
            raise UserError(f"LSTMConfig.norm_range={self.norm_range}: give (low, high) with high > low, "
                             f"e.g. (-0.9, 0.9)")

    @property
    def input_dim(self) -> int:
        return self.feature_dim + self.joint_dim + self.force_dim + int(self.phase_input)

    @property
    def output_dim(self) -> int:
        """The head's outputs: ``chunk`` predicted inputs, the next step's first."""
        return self.input_dim * self.chunk

    @property
    def joints(self) -> slice:
        """Where the joint angles sit in an input or output vector ``[features, joints, force]``."""
        return slice(self.feature_dim, self.feature_dim + self.joint_dim)

    @property
    def force(self) -> slice:
        """Where the contact force sits (empty with ``force_dim`` 0)."""
        start = self.feature_dim + self.joint_dim
        return slice(start, start + self.force_dim)

    @property
    def phase(self) -> slice:
        """Where the steps since the scoop began sit, the last slot (empty without ``phase_input``)."""
        return slice(self.force.stop, self.input_dim)

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> LSTMConfig:
        unknown = sorted(set(d) - {f.name for f in fields(cls)})
        if unknown:
            raise UserError(f"LSTM config has unknown fields {unknown}; it was written by a newer version of learners")
        return cls(**d)


@dataclass(frozen=True)
class CalibrationConfig:
    """How data is held out and thresholds are set.

    Attributes:
        holdout: fraction of the selected episodes held out (at least one when two or more).
        quantile: the high threshold's quantile of held-out values (hand over above it).
        low_quantile: the low threshold's quantile (hand back below it).
        mc_samples: MC-dropout draws for the ``mc_variance`` signal (0 = not calibrated).
        figure_images: crops per row in the reconstruction figure.
        feature_k: neighbours averaged by the ``feature_novelty`` signal (``learners.feature_bank``).
        feature_window: its phase window, +- steps since the start of the scoop.
        feature_bank_size: the most training inputs its bank keeps (in the LSTM checkpoint; 0 = no bank).
    """

    holdout: float = 0.1
    quantile: float = 0.99
    low_quantile: float = 0.90
    mc_samples: int = 8
    figure_images: int = 8
    feature_k: int = 5
    feature_window: int = 10
    feature_bank_size: int = 4000

    def __post_init__(self) -> None:
        if not 0.0 <= self.holdout < 1.0:
            raise UserError(f"CalibrationConfig.holdout={self.holdout}: must be in [0, 1), e.g. 0.1")
        if not 0.0 < self.low_quantile <= self.quantile < 1.0:
            raise UserError(f"CalibrationConfig: need 0 < low_quantile <= quantile < 1, got "
                             f"{self.low_quantile}, {self.quantile}")
        if self.mc_samples == 1 or self.mc_samples < 0:
            raise UserError(f"CalibrationConfig.mc_samples={self.mc_samples}: use 0 (off) or >= 2")
        if self.feature_k < 1 or self.feature_window < 0:
            raise UserError(f"CalibrationConfig: feature_k={self.feature_k} must be >= 1 and feature_window="
                             f"{self.feature_window} >= 0 steps, e.g. 5 and 10")
        if 0 < self.feature_bank_size < self.feature_k or self.feature_bank_size < 0:
            raise UserError(f"CalibrationConfig.feature_bank_size={self.feature_bank_size}: use 0 (no "
                             f"feature_novelty) or at least feature_k={self.feature_k} rows, e.g. 4000")


__all__ = ["CalibrationConfig", "DCAETrainConfig", "LSTMConfig", "LSTMTrainConfig"]
