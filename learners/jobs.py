"""End-to-end training jobs: episodes in, a calibrated checkpoint and its figures out.

``train_dcae_job`` and ``train_lstm_job`` are what ``workbench train dcae|lstm`` run. Each selects
episodes by attributes, holds out whole episodes (``/mask/valid`` when the files have one), trains,
calibrates the confidence thresholds on the held-out episodes, and writes next to ``out``:

    DCAE.pt                  the checkpoint (learners.checkpoint)
    DCAE_loss.png            training / held-out loss per epoch
    DCAE_reconstruction.png  Fig. 7 style: originals over reconstructions, training and held-out crops
    LSTM.pt, LSTM_loss.png, LSTM_prediction.png (held-out joints against one-step predictions)

The LSTM job also trains the ensemble's extra members (``LSTMTrainConfig.ensemble``, ``learners.ensemble``)
and builds the feature bank (``learners.feature_bank``) from the training episodes, and calibrates their
signals (``ensemble``, ``feature_novelty``) on the held-out episodes as it does ``surprise``; it also
calibrates the DCAE's signals (``novelty``, ``mc_variance``) again on those episodes' crops, and these override
the DCAE checkpoint's in the predictor (``_lstm_crop_thresholds`` says why).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from learners.checkpoint import load_dcae, save_dcae, save_lstm
from learners.confidence import Calibration, calibrate, feature_surprise, force_magnitudes
from learners.configs import CalibrationConfig
from learners.data import (
    EpisodeFilter,
    EpisodeInfo,
    list_episodes,
    load_images,
    load_sequences,
    provenance,
    read_contact_force,
    read_wrench,
    select_episodes,
    split_episodes,
)
from learners.dcae import DCAE, DCAEConfig
from learners.ensemble import disagreement, ensemble_predictions, fit_main_and_members
from learners.episodes.errors import UserError
from learners.episodes.spec import DEFAULT_RATE_HZ
from learners.feature_bank import FeatureBank
from learners.figures import plot_joint_predictions, plot_loss_curves, plot_reconstructions
from learners.lstm import LSTMConfig, MinMaxNormaliser, fit_increment_scale, queue_predictions
from learners.train import (
    DCAETrainConfig,
    LSTMTrainConfig,
    evaluate_dcae,
    fit_dcae,
    reconstruct_crops,
    resolve_device,
    seed_everything,
    thread_limit,
)


@dataclass
class JobResult:
    """What a training job wrote: the checkpoint, its figures and a summary of the run."""

    checkpoint: Path
    figures: list[Path] = field(default_factory=list)
    summary: dict = field(default_factory=dict)


def sibling(out: str | os.PathLike, suffix: str) -> Path:
    """``runs/DCAE.pt`` + ``"loss"`` -> ``runs/DCAE_loss.png``."""
    out = Path(out)
    return out.with_name(f"{out.stem}_{suffix}.png")


def _pick(n: int, k: int) -> np.ndarray:
    return np.unique(np.linspace(0, n - 1, num=min(k, n)).round().astype(int)) if n else np.zeros(0, int)


def train_dcae_job(data: Sequence[str | os.PathLike], filters: Sequence[EpisodeFilter], modality: str,
                   out: str | os.PathLike, model_config: DCAEConfig | None = None,
                   train_config: DCAETrainConfig | None = None, calibration: CalibrationConfig | None = None,
                   selection: str = "",
                   spoon_masks: Callable[[Sequence[EpisodeInfo], int], np.ndarray] | None = None) -> JobResult:
    """Train, calibrate and save a DCAE on the crops of the selected episodes.

    ``spoon_masks(episodes, side)``: the pixels the spoon covers in every crop of ``episodes``, bool
    ``(N, 1, side, side)`` in their order, needed by ``train_config.spoon_weight``
    (``workbench.perception.spoon.episode_spoon_masks``: the learners do not simulate the arm).

    Raises:
        FileNotFoundError: a data file is missing.
        ValueError: no episode matches, the modality is missing, or the crops do not fit the config.
    """
    tcfg, ccfg = train_config or DCAETrainConfig(), calibration or CalibrationConfig()
    start = time.perf_counter()
    chosen = select_episodes(list_episodes(data), filters)
    train_eps, held_eps = split_episodes(chosen, ccfg.holdout, tcfg.seed)
    train_set = load_images(train_eps, modality)
    held_set = load_images(held_eps, modality, train_set.normaliser) if held_eps else None
    side = train_set.images.shape[-1]
    if model_config is None:
        model_config = DCAEConfig(modality=modality, image_size=side)
    if model_config.modality != modality:
        raise UserError(f"the DCAE config is for {model_config.modality} but modality is {modality!r}")
    if (model_config.image_size, model_config.image_size) != train_set.images.shape[-2:]:
        raise UserError(f"the crops are {train_set.images.shape[-2]}x{train_set.images.shape[-1]} but the DCAE "
                         f"expects {model_config.image_size}x{model_config.image_size}; set image_size accordingly")
    seed_everything(tcfg.seed)
    model = DCAE(model_config)
    # Per-episode labels, spread to the crops by their episode index (one lookup per episode, not per crop).
    positions = np.array([e.bowl_xy for e in train_set.episodes], dtype=np.float32).reshape(-1, 2)[train_set.episode]
    volumes = np.array([e.volume == "high" for e in train_set.episodes], dtype=np.float32)[train_set.episode]
    spoon = None
    if tcfg.spoon_weight > 0:
        if spoon_masks is None:
            raise UserError("spoon_weight needs the spoon's pixels in each crop: pass train_dcae_job(..., "
                            "spoon_masks=workbench.perception.spoon.episode_spoon_masks)")
        spoon = spoon_masks(train_set.episodes, side)
    history = fit_dcae(model, train_set.images, held_set.images if held_set else None, tcfg,
                       episode=train_set.episode,  # scene_weight's per-episode scenes
                       positions=positions,  # position_weight's targets
                       volumes=volumes,  # volume_weight's targets: 1 high, 0 low
                       spoon=spoon,  # spoon_weight's pixels
                       resume_path=Path(out).with_name(f"{Path(out).stem}.training_state.pt"))

    calib_images, source = (held_set.images, "held-out") if held_set else (train_set.images, "training")
    device = resolve_device(tcfg.device)
    with thread_limit(tcfg.threads):
        model.to(device)
        thresholds = crop_thresholds(model, calib_images, ccfg.mc_samples, ccfg, source, tcfg.seed,
                                     tcfg.eval_batch_size, device)
        train_novelty = evaluate_dcae(model, train_set.images[_pick(len(train_set), 512)], tcfg.eval_batch_size,
                                      device=device)
        model.cpu()
    prov = provenance(train_eps, held_eps, selection)
    training = {"config": asdict(tcfg), "calibration": asdict(ccfg), "history": history,
                "train_novelty_mean": float(train_novelty["novelty"].mean()), "job_wall_s": 0.0}
    training["job_wall_s"] = time.perf_counter() - start
    save_dcae(out, model, train_set.normaliser, Calibration(tuple(thresholds)), prov, training)

    figures = [plot_loss_curves(sibling(out, "loss"), {
        "training (dropout on)": (list(range(1, len(history["train_loss"]) + 1)), history["train_loss"]),
        "held-out": (list(range(1, len(history["held_out_loss"]) + 1)), history["held_out_loss"]),
    }, f"DCAE ({modality}) reconstruction loss", "epoch")]
    panels = {}
    model.eval()
    for name, images in (("training", train_set.images), ("held-out", held_set.images if held_set else None)):
        if images is None:
            continue
        x, recon = reconstruct_crops(model, images[_pick(len(images), ccfg.figure_images)])
        psnr = 10 * math.log10(1.0 / max(float(((recon - x) ** 2).mean()), 1e-12))  # images in [0, 1]
        panels[f"{name} ({psnr:.1f} dB)"] = (x, recon)
    # The figure says which model it is and how it was trained: a blurred row means little without that.
    epochs = f"{tcfg.epochs} epoch{'' if tcfg.epochs == 1 else 's'}"
    figures.append(plot_reconstructions(sibling(out, "reconstruction"), panels,
                                        f"DCAE {Path(out).name} ({modality}, {epochs} on {len(train_set)} crops"
                                        f"{', ' + selection if selection else ''})\n"
                                        f"originals (upper), reconstructions (lower); dB: PSNR of the crops shown"))
    summary = {"train_images": len(train_set), "held_out_images": len(held_set) if held_set else 0,
               "final_train_loss": history["train_loss"][-1],
               "final_held_out_loss": history["held_out_loss"][-1] if history["held_out_loss"] else None,
               "images_per_s": history["images_per_s"], "wall_s": training["job_wall_s"],
               "device": history["device"], "precision": history["precision"],
               "thresholds": {t.signal: t.high for t in thresholds}, "calibrated_on": source}
    return JobResult(Path(out), figures, summary)


def _demonstrated_forces(episodes) -> tuple[np.ndarray, str]:
    """The force calibration's values, N per frame, and which quantity they are. "contact_force": the slave's
    contact force as recorded by teleoperation (``obs/reflected_force``, low-passed at 5 Hz every physics step:
    what the protective stop watches and a run's ``peak_force`` reports). "wrist_ft" where an episode lacks it
    (planner or imported data): |F| of ``obs/ft`` low-passed at the recording rate, raw F/T samples whose contact
    spikes and tool dynamics read up to 5x the contact force (68.6 N against 17.0 N on the paper's 140)."""
    try:
        return np.concatenate([np.linalg.norm(read_contact_force(e), axis=1) for e in episodes]), "contact_force"
    except UserError:
        return np.concatenate([force_magnitudes(read_wrench(e), DEFAULT_RATE_HZ) for e in episodes]), "wrist_ft"


def _episode_inputs(dcae, sequences, batch_size: int, device: torch.device, forces=None,
                    phase: bool = False) -> list[np.ndarray]:
    """Raw LSTM inputs ``(T, F + J [+ 3] [+ 1])`` per episode: DCAE features, joint angles, with ``forces`` (one
    ``(T, 3)`` contact force per episode, N) the force, with ``phase`` the step index 0 .. T-1."""
    out = []
    dcae.model.to(device)
    for k, seq in enumerate(sequences):
        feats = evaluate_dcae(dcae.model, seq.images, batch_size, device=device)["features"]
        parts = [feats, seq.joints.astype(np.float64)] + ([forces[k].astype(np.float64)] if forces else [])
        if phase:
            parts.append(np.arange(len(feats), dtype=np.float64)[:, None])
        out.append(np.concatenate(parts, axis=1))
    dcae.model.cpu()
    return out


def train_lstm_job(data: Sequence[str | os.PathLike], filters: Sequence[EpisodeFilter], dcae_path: str | os.PathLike,
                   out: str | os.PathLike, model_config: LSTMConfig | None = None,
                   train_config: LSTMTrainConfig | None = None, calibration: CalibrationConfig | None = None,
                   selection: str = "") -> JobResult:
    """Train, calibrate (surprise, feature_novelty, ensemble, force, novelty, mc_variance) and save an LSTM-RNN
    on the DCAE features + joints of the selected episodes, with its ensemble members and feature bank."""
    tcfg, ccfg = train_config or LSTMTrainConfig(), calibration or CalibrationConfig()
    start = time.perf_counter()
    dcae = load_dcae(dcae_path)
    chosen = select_episodes(list_episodes(data), filters)
    train_eps, held_eps = split_episodes(chosen, ccfg.holdout, tcfg.seed)
    modality = dcae.config.modality
    device = resolve_device(tcfg.device)
    force_dim = model_config.force_dim if model_config is not None else 0
    phase = model_config is not None and model_config.phase_input
    with thread_limit(tcfg.threads):
        train_forces = [read_contact_force(e) for e in train_eps] if force_dim else None
        held_forces = [read_contact_force(e) for e in held_eps] if force_dim else None
        train_sequences = load_sequences(train_eps, modality, dcae.normaliser)
        held_sequences = load_sequences(held_eps, modality, dcae.normaliser)
        train_raw = _episode_inputs(dcae, train_sequences, 256, device, train_forces, phase)
        held_raw = _episode_inputs(dcae, held_sequences, 256, device, held_forces, phase)
    joint_dim = train_raw[0].shape[1] - dcae.config.feature_dim - force_dim - int(phase)
    if model_config is None:
        model_config = LSTMConfig(feature_dim=dcae.config.feature_dim, joint_dim=joint_dim)
    if (model_config.feature_dim, model_config.joint_dim) != (dcae.config.feature_dim, joint_dim):
        raise UserError(f"the LSTM config takes {model_config.feature_dim} features + {model_config.joint_dim} "
                         f"joints, but the DCAE gives {dcae.config.feature_dim} and the episodes hold {joint_dim}")
    lo, hi = model_config.norm_range
    normaliser = MinMaxNormaliser.fit(train_raw, lo, hi)
    train_seqs = [normaliser.normalise(r) for r in train_raw]
    held_seqs = [normaliser.normalise(r) for r in held_raw]
    model_config = fit_increment_scale(model_config, train_seqs)
    model, history, members, ensemble_info = fit_main_and_members(model_config, train_seqs, held_seqs, tcfg)

    calib_seqs, source = (held_seqs, "held-out") if held_seqs else (train_seqs, "training")
    f = model_config.feature_dim
    with thread_limit(tcfg.threads):
        preds = [queue_predictions(model, s, model_config.window) for s in calib_seqs]
    surprise = np.concatenate([feature_surprise(p[:-1, :f], s[1:, :f]) for p, s in zip(preds, calib_seqs, strict=True)])
    threshold = calibrate("surprise", surprise, ccfg.quantile, ccfg.low_quantile, source)
    js = model_config.joints
    joint_err = np.concatenate([np.abs(normaliser.denormalise(p[:-1])[:, js] - normaliser.denormalise(s[1:])[:, js])
                                for p, s in zip(preds, calib_seqs, strict=True)])
    # The force signal: over every selected demonstration (the range the policy has felt).
    forces, quantity = _demonstrated_forces(chosen)
    force_threshold = calibrate("force", forces, ccfg.quantile, ccfg.low_quantile, "training",
                                {"quantity": quantity})
    bank = (FeatureBank.build(train_seqs, ccfg.feature_k, ccfg.feature_window, ccfg.feature_bank_size)
            if ccfg.feature_bank_size else None)
    with thread_limit(tcfg.threads):
        learned = _learned_thresholds(members, bank, calib_seqs, preds, model_config, ccfg, source)
        crops = _lstm_crop_thresholds(dcae, held_sequences if held_seqs else train_sequences, ccfg, source,
                                      tcfg.seed, device)
    thresholds = (threshold, *learned, force_threshold, *crops)
    prov = provenance(train_eps, held_eps, selection)
    training = {"config": asdict(tcfg), "calibration": asdict(ccfg), "history": history,
                "one_step_joint_mae_rad": float(joint_err.mean()), "ensemble": ensemble_info,
                "job_wall_s": time.perf_counter() - start}
    save_lstm(out, model, normaliser, Calibration(thresholds), prov, training, dcae, members, bank,
              {k: ensemble_info[k] for k in ("seeds", "resamples")} if ensemble_info else None)

    figures = [plot_loss_curves(sibling(out, "loss"), {
        "training (noisy inputs)": (history["iteration"], history["train_loss"]),
        "held-out": (history["iteration"][: len(history["held_out_loss"])], history["held_out_loss"]),
    }, "LSTM-RNN next-step loss (normalised units)", "iteration")]
    seq0, pred0 = calib_seqs[0], preds[0]
    shown = slice(f, model_config.force.stop)  # joints and force: the phase is a clock, not a prediction
    figures.append(plot_joint_predictions(sibling(out, "prediction"), normaliser.denormalise(seq0[1:])[:, shown],
                                          normaliser.denormalise(pred0[:-1])[:, shown],
                                          f"LSTM one-step joint predictions ({source} episode)"))
    summary = {"train_episodes": len(train_eps), "held_out_episodes": len(held_eps),
               "final_train_loss": history["train_loss"][-1],
               "final_held_out_loss": history["held_out_loss"][-1] if history["held_out_loss"] else None,
               "one_step_joint_mae_rad": training["one_step_joint_mae_rad"], "wall_s": training["job_wall_s"],
               "device": history["device"], "thresholds": {t.signal: t.high for t in thresholds},
               "calibrated_on": source, "ensemble_members": len(members) + 1 if members else 0,
               "ensemble_wall_s": ensemble_info["wall_s"] if ensemble_info else 0.0}
    return JobResult(Path(out), figures, summary)


def crop_thresholds(model: DCAE, images: np.ndarray, mc_samples: int, ccfg: CalibrationConfig, source: str,
                    seed: int, batch_size: int, device) -> list:
    """``novelty`` and (with ``mc_samples >= 2``) ``mc_variance`` thresholds on uint8 crops ``images``, computed as
    the predictor does online; the DCAE job's on its held-out crops, the LSTM job's on its episodes' (the model
    already on ``device``; ``seed`` fixes the MC-dropout draws)."""
    torch.manual_seed(seed)
    signals = evaluate_dcae(model, images, batch_size, mc_samples, device)
    out = [calibrate("novelty", signals["novelty"], ccfg.quantile, ccfg.low_quantile, source)]
    if "mc_variance" in signals:
        out.append(calibrate("mc_variance", signals["mc_variance"], ccfg.quantile, ccfg.low_quantile, source,
                             {"samples": mc_samples}))
    return out


def _lstm_crop_thresholds(dcae, sequences, ccfg: CalibrationConfig, source: str, seed: int, device) -> list:
    """``crop_thresholds`` on the crops of the LSTM's calibration episodes, with the DCAE's MC-dropout draws, for
    the LSTM checkpoint (where they override the DCAE checkpoint's).

    Why again here: the DCAE's own thresholds come from its held-out crops, mostly planned views of bowl
    positions the DCAE never saw, so they sit far above what the scoops the LSTM learned look like (measured on
    the demo: MC-dropout variance 0.0006-0.014 along a learned scoop at s1 against a threshold of 0.28), and a
    gate on them never fires. Familiar, for the learned policy, is its own demonstrations."""
    mc = dcae.calibration.get("mc_variance")
    samples = int(mc.params.get("samples", 0)) if mc is not None else 0
    dcae.model.to(device)
    out = crop_thresholds(dcae.model, np.concatenate([seq.images for seq in sequences]), samples, ccfg, source,
                          seed, 256, device)
    dcae.model.cpu()
    return out


def _learned_thresholds(members, bank: FeatureBank | None, calib_seqs, preds, config: LSTMConfig,
                        ccfg: CalibrationConfig, source: str) -> list:
    """The ``feature_novelty`` and ``ensemble`` thresholds on the calibration episodes, computed as the predictor
    does online (``preds``: the main LSTM's queue predictions of each episode)."""
    out = []
    if bank is not None:
        # The bank holds the training episodes only: a held-out episode never finds itself, and on training
        # data (no held-out episode) each episode is compared against the others.
        values = np.concatenate([bank.distances(s, exclude=e if source == "training" else None)
                                 for e, s in enumerate(calib_seqs)])
        if np.isfinite(values).any():  # a single training episode, no held-out one: nothing to compare with
            out.append(calibrate("feature_novelty", values, ccfg.quantile, ccfg.low_quantile, source, bank.params()))
    if members:
        joints = config.joints
        every = [np.concatenate([p[None], ensemble_predictions(members, s, config.window)])  # (K, T, D)
                 for p, s in zip(preds, calib_seqs, strict=True)]
        values = np.concatenate([disagreement(e, joints) for e in every])
        out.append(calibrate("ensemble", values, ccfg.quantile, ccfg.low_quantile, source,
                             {"members": len(members) + 1}))
    return out
