"""The online predictor (section IV-B): sense, predict, act, with a fixed-length queue of past inputs.

    predictor = load_predictor("LSTM.pt")          # finds and checks the DCAE it was trained on
    predictor.reset()                              # at the start of every scoop
    next_joints, next_features, confidence = predictor.step({"rgb": crop, "joint_pos": q})

Each ``step`` encodes the crop with the DCAE (features and reconstruction error), measures the
LSTM's surprise (the features it predicted for this step against the ones that arrived) and, with a
checkpoint that has a feature bank, the sensed input's ``feature_novelty`` at this step since
``reset()``; appends the normalised ``[features, joints]`` to the queue (``window`` long: the paper
keeps "each input sequence in a queue with fixed length" for computational efficiency) and runs the
LSTM over the queue from a zero state, exactly as it was trained; with ensemble members, runs each of
them over the same queue for the ``ensemble`` disagreement. EIPL's closed-loop mixing is available:
``input_ratio`` r feeds ``r * sensed + (1 - r) * previous prediction``.

Runs on one torch thread by default: on a 2-core machine two threads make a step far slower.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from learners.checkpoint import LoadedDCAE, LoadedLSTM, check_pair, load_dcae, load_lstm
from learners.confidence import Confidence
from learners.ensemble import disagreement
from learners.episodes.errors import MissingFileError, UserError
from learners.lstm import MinMaxNormaliser, SequenceLSTM, chunk_outputs, predicted_inputs


@dataclass(frozen=True)
class Prediction:
    """What ``OnlinePredictor.step`` returns; it unpacks as ``(next_joints, next_features, confidence)``.

    Attributes:
        next_joints: float64 ``(6,)``, the slave joint targets for t+1, radians.
        next_features: float64 ``(F,)``, the DCAE features predicted for t+1 (DCAE units).
        confidence: this step's signals against the calibrated thresholds.
        next_force: float64 ``(3,)``, a force-aware LSTM's contact force for t+1 (N, world frame); None otherwise.
    """

    next_joints: np.ndarray
    next_features: np.ndarray
    confidence: Confidence
    next_force: np.ndarray | None = None

    def __iter__(self):  # the three it has always unpacked to; a force-aware LSTM's force is read by name
        return iter((self.next_joints, self.next_features, self.confidence))


TEMPORAL_ENSEMBLE_M = 0.01  # ACT's (Zhao et al. 2023) weight decay over a chunk's age


class QueuedLSTM:
    """The LSTM over a fixed-length queue of normalised inputs; ``push(x) -> prediction for t+1``.

    Each push runs the LSTM from a zero state over the last ``window`` inputs (fewer right after
    ``reset()``), matching the training windows; cost is bounded by ``window`` steps.
    """

    def __init__(self, model: SequenceLSTM, window: int) -> None:
        if window < 1:
            raise UserError(f"window must be at least 1 step, got {window}")
        self.model = model.eval()
        self.window = window
        self._queue = torch.zeros(1, window, model.config.input_dim)
        self._count = 0

    def reset(self) -> None:
        self._count = 0

    def __len__(self) -> int:
        return self._count

    def run(self, model: SequenceLSTM) -> np.ndarray:
        """Another model's predicted next input ``(D,)`` over the current queue (an ensemble member; push first)."""
        with torch.inference_mode():
            y = model.last_output(self._queue[:, : self._count]).numpy().copy()
        return self._inputs(model.config, self._queue[0, self._count - 1].numpy(), y)[0]

    @staticmethod
    def _inputs(config, x_now: np.ndarray, y: np.ndarray) -> np.ndarray:
        """A head output ``(chunk * D,)`` as the normalised inputs it predicts, ``(chunk, D)``."""
        return predicted_inputs(config, x_now, chunk_outputs(config, y))

    def push(self, x: np.ndarray | torch.Tensor) -> np.ndarray:
        """Append normalised input ``(D,)``; return the normalised next input ``(D,)`` it predicts
        (``learners.lstm.predicted_inputs`` of the head's output; with ``chunk`` > 1 the chunk's first step, and
        ``last_chunk`` ``(chunk, D)`` holds all of them)."""
        x = torch.as_tensor(x, dtype=torch.float32)
        with torch.inference_mode():
            if self._count < self.window:
                self._queue[0, self._count] = x
                self._count += 1
            else:
                self._queue[0, :-1] = self._queue[0, 1:].clone()
                self._queue[0, -1] = x
            y = self.model.last_output(self._queue[:, : self._count]).numpy().copy()
        self.last_chunk = self._inputs(self.model.config, x.numpy(), y)
        return self.last_chunk[0]

    def rollout(self, prefix: np.ndarray, steps: int) -> np.ndarray:
        """Closed loop: push the ``(P, D)`` normalised ``prefix``, then feed each prediction back ``steps`` times.

        Returns:
            ``(steps, D)`` normalised predictions after the prefix (the first one follows the prefix's last input).
        """
        self.reset()
        y = None
        for x in prefix:
            y = self.push(x)
        out = []
        for _ in range(steps):
            out.append(y)
            y = self.push(y)
        return np.asarray(out)


class OnlinePredictor:
    """DCAE + LSTM online, with confidence. See the module docstring for the step contract."""

    def __init__(self, dcae: LoadedDCAE, lstm: LoadedLSTM, window: int | None = None, input_ratio: float = 1.0,
                 mc_samples: int | None = None, threads: int | None = 1) -> None:
        """
        Args:
            dcae, lstm: loaded checkpoints; ``check_pair`` must pass.
            window: queue length; defaults to the LSTM's training window.
            input_ratio: r in ``r * sensed + (1 - r) * predicted`` (1 = sensed only).
            mc_samples: MC-dropout draws per step (>= 2) for ``mc_variance``; defaults to the DCAE
                calibration's when it has that signal, else off. 0 turns it off.
            threads: ``torch.set_num_threads`` value (process-wide); None leaves it alone.
        """
        check_pair(dcae, lstm)
        if not 0.0 <= input_ratio <= 1.0:
            raise UserError(f"input_ratio must be in [0, 1] (EIPL uses 0.8-1.0), got {input_ratio}")
        if threads is not None:
            torch.set_num_threads(threads)
        self.dcae, self.lstm = dcae, lstm
        self.modality = dcae.config.modality
        self.input_ratio = float(input_ratio)
        self.calibration = dcae.calibration.merged(lstm.calibration)
        mc = self.calibration.get("mc_variance")
        if mc_samples is None:
            mc_samples = int(mc.params.get("samples", 0)) if mc is not None else 0
        if mc_samples == 1 or mc_samples < 0:
            raise UserError(f"mc_samples must be 0 (off) or >= 2, got {mc_samples}")
        self.mc_samples = mc_samples
        self.feature_dim = lstm.config.feature_dim
        self._norm: MinMaxNormaliser = lstm.normaliser
        self._scale, self._offset = (t.numpy() for t in self._norm.tensors())
        self.queue = QueuedLSTM(lstm.model.cpu(), window or lstm.config.window)
        self.members = tuple(m.cpu().eval() for m in lstm.members)  # the ensemble's extra members
        self.bank = lstm.bank  # the feature_novelty bank
        self.dcae.model.cpu().eval()
        self.reset()

    def reset(self) -> None:
        """Forget the past: empty the queue and the pending prediction (call at every scoop's start)."""
        self.queue.reset()
        self._predicted: np.ndarray | None = None
        self._step = 0  # the scoop's phase for feature_novelty
        self._chunks: list[np.ndarray] = []  # the last ``chunk`` chunks, oldest first (chunk > 1)

    def encode(self, crop: np.ndarray) -> tuple[np.ndarray, float, float | None]:
        """One raw crop -> (features ``(F,)``, reconstruction error, MC variance or None)."""
        u8 = self.dcae.normaliser.to_uint8(np.asarray(crop))
        model = self.dcae.model
        size = model.config.image_size
        if u8.shape[-2:] != (size, size):
            raise ValueError(f"the DCAE reads {size}x{size} crops, got {u8.shape[-2]}x{u8.shape[-1]}: crop the "
                             f"Kinect image as the cell's camera does (KinectCamera.capture)")
        with torch.inference_mode():
            x = torch.from_numpy(u8).float().mul_(1.0 / 255.0)
            trunk = model.encoder_conv(x)
            z = model.encoder_fc(trunk)
            recon = model.decode(z)
            novelty = float((recon - x).pow(2).mean())
            mc = None
            if self.mc_samples:
                mc = float(model.mc_features_from_trunk(trunk, self.mc_samples).var(0).mean())
        return z[0].numpy().astype(np.float64), novelty, mc

    def step(self, obs: Mapping[str, np.ndarray]) -> Prediction:
        """Advance one control period.

        Args:
            obs: one frame, keyed as the HDF5 ``obs`` group: ``"joint_pos"`` float ``(6,)`` radians and
                the DCAE's modality, ``"rgb"`` uint8 ``(130, 130, 3)`` or ``"depth"`` float32 ``(130, 130)`` metres;
                for a force-aware LSTM also ``"reflected_force"`` ``(3,)`` or ``(6,)`` (N, world frame, filtered).

        Returns:
            ``Prediction(next_joints (6,) rad, next_features (F,), confidence)``. ``confidence.signals``
            holds ``novelty`` always, ``surprise`` from the second step after ``reset()``,
            ``mc_variance`` when MC-dropout is on, ``feature_novelty`` when the LSTM checkpoint has a
            feature bank and ``ensemble`` when it has ensemble members.
        """
        if self.modality not in obs:
            raise UserError(f"obs has no {self.modality!r} crop (keys: {', '.join(sorted(obs))}); this DCAE "
                             f"is for {self.modality} images")
        if "joint_pos" not in obs:
            raise ValueError(f"obs has no 'joint_pos' (keys: {', '.join(sorted(obs))})")
        joints = np.asarray(obs["joint_pos"], dtype=np.float64).reshape(-1)
        if joints.shape[0] != self.lstm.config.joint_dim:
            raise UserError(f"joint_pos has {joints.shape[0]} angles, the LSTM expects {self.lstm.config.joint_dim}")
        if not np.all(np.isfinite(joints)):
            raise ValueError(f"joint_pos must be finite angles (rad), got {np.round(joints, 4).tolist()}")
        config = self.lstm.config
        parts = [joints]
        if config.force_dim and not config.force_input:
            parts.append(np.zeros(config.force_dim))  # the LSTM never reads it (SequenceLSTM.read)
        elif config.force_dim:
            if obs.get("reflected_force") is None:
                raise UserError("this LSTM is force-aware (trained with --force): obs needs 'reflected_force', the "
                                "slave's 5 Hz-filtered contact force (N, world frame), as the execution loop gives it")
            parts.append(np.asarray(obs["reflected_force"], dtype=np.float64).reshape(-1)[: config.force_dim])
        if config.phase_input:
            parts.append(np.array([float(self._step)]))  # steps since reset(), as the training sequences count them
        features, novelty, mc = self.encode(obs[self.modality])
        sensed = (np.concatenate([features, *parts]) * self._scale + self._offset).astype(np.float32)
        signals = {"novelty": novelty}
        if self._predicted is not None:
            f = self.feature_dim
            signals["surprise"] = float(np.mean((self._predicted[:f] - sensed[:f]) ** 2))
            if config.force_dim and obs.get("reflected_force") is not None:
                signals["force_surprise"] = self._force_surprise(obs["reflected_force"])
            x = self.input_ratio * sensed + (1.0 - self.input_ratio) * self._predicted
        else:
            x = sensed
        if mc is not None:
            signals["mc_variance"] = mc
        if self.bank is not None:
            signals["feature_novelty"] = self.bank.distance(sensed, self._step)
        self._step += 1
        self._predicted = self.queue.push(x)
        if config.chunk > 1:
            self._predicted = self._temporal_ensemble(self.queue.last_chunk)
        if self.members:
            every = np.stack([self._predicted] + [self.queue.run(m) for m in self.members])
            signals["ensemble"] = float(disagreement(every, config.joints))
        raw = (self._predicted.astype(np.float64) - self._offset) / self._scale
        return Prediction(raw[config.joints], raw[: self.feature_dim], self.calibration.assess(signals),
                          raw[config.force] if config.force_dim else None)


    def _force_surprise(self, reflected_force) -> float:
        """|the contact force predicted for this step - the one sensed| (N): a force-aware LSTM expecting the
        demonstrator's contact where there is none (a spoon passing above the barley), or meeting one it did not
        expect. Read whether or not the LSTM takes the force as an input."""
        config = self.lstm.config
        predicted = ((self._predicted.astype(np.float64) - self._offset) / self._scale)[config.force]
        sensed = np.asarray(reflected_force, dtype=np.float64).reshape(-1)[: config.force_dim]
        return float(np.linalg.norm(predicted - sensed))

    def _temporal_ensemble(self, chunk: np.ndarray) -> np.ndarray:
        """ACT's temporal ensemble: the weighted mean of every kept chunk's prediction for the next step, the
        oldest weighted most (``exp(-TEMPORAL_ENSEMBLE_M * i)``, i = 0 the oldest)."""
        self._chunks = [*self._chunks, chunk][-len(chunk):]
        # The chunk made j pushes ago predicts the next step in its row j.
        rows = np.stack([c[len(self._chunks) - 1 - i] for i, c in enumerate(self._chunks)])
        weights = np.exp(-TEMPORAL_ENSEMBLE_M * np.arange(len(rows)))
        return (weights[:, None] * rows).sum(0) / weights.sum()


def load_predictor(lstm_path: str | os.PathLike, dcae_path: str | os.PathLike | None = None,
                   **kwargs) -> OnlinePredictor:
    """Load an LSTM checkpoint and its DCAE (the path it records unless ``dcae_path`` is given), check them, and
    build an ``OnlinePredictor`` (``kwargs`` go to its constructor).

    Raises:
        FileNotFoundError: a checkpoint is missing.
        CheckpointError: a checkpoint is corrupt or the two do not belong together.
    """
    lstm = load_lstm(lstm_path)
    if dcae_path is None:
        dcae_path = recorded_dcae(lstm_path, lstm.dcae.get("path", ""))
    return OnlinePredictor(load_dcae(dcae_path), lstm, **kwargs)


def recorded_dcae(lstm_path: str | os.PathLike, recorded: str) -> Path:
    """The DCAE an LSTM checkpoint records: at its recorded (absolute) path, else a file of that name beside the
    LSTM, as after moving or committing the two together; at either place the name may end in the other
    format's suffix (`.pt` / `.safetensors`: a converted copy holds the same weights). ``check_pair`` then
    checks its fingerprint.

    Raises:
        FileNotFoundError: none exists.
    """
    beside = Path(lstm_path).parent / Path(recorded).name
    for place in (Path(recorded), beside):
        for candidate in (place, *(place.with_suffix(s) for s in (".safetensors", ".pt") if s != place.suffix)):
            if recorded and candidate.is_file():
                return candidate
    raise MissingFileError(f"LSTM {lstm_path} was trained on DCAE {recorded}, which does not exist (nor beside the "
                           f"LSTM); pass the DCAE checkpoint explicitly (--dcae DCAE.pt on the command line, "
                           f"dcae_path= in Python)")
