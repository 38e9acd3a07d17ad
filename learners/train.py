"""Training loops for the DCAE and the LSTM-RNN: seeds, devices, precision, progress bars.

The paper's hyper-parameters are the defaults: DCAE Adam, batch 32, 50 epochs (dropout 0.4 is in
``DCAEConfig``); LSTM Adam, batch 32, 3000 iterations. The learning rate (1e-3, Adam's usual) is
our choice.

The DCAE loop is built for CPU speed (see docs/learners.md for the figures): the crops are
preloaded once as one uint8 tensor and converted to float per batch (no DataLoader, no workers);
activations are channels-last for oneDNN; the transposed convolutions run as sub-pixel
convolutions (``learners.layers``); on CPUs with native bf16 (AVX512-BF16 / AMX) and on CUDA the
forward and backward passes run under bf16 autocast (``precision="auto"``; weights, optimiser and
loss stay float32); evaluation runs under ``torch.inference_mode``. With ``device="cuda"`` the
whole uint8 set is moved to the GPU once.
"""

from __future__ import annotations

import contextlib
import math
import os
import random
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from tqdm.auto import tqdm

from learners.confidence import mc_dropout_variance, reconstruction_error
from learners.configs import DCAETrainConfig, LSTMTrainConfig  # noqa: F401 - re-exported: they lived here
from learners.dcae import DCAE, to_float_images
from learners.episodes.errors import UserError
from learners.lstm import SequenceLSTM, make_windows, window_batch
from learners.training_state import EpochState, data_digest, restore_rng_states, rng_states


def resolve_device(name: str) -> torch.device:
    """``auto`` -> cuda when available, else cpu. Raises ValueError for cuda without a GPU."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise UserError(f"device {name!r} asked for, but torch sees no CUDA device; use device 'cpu' or 'auto'")
    return torch.device(name)


def cpu_has_native_bf16() -> bool:
    """True on x86 CPUs with AVX512-BF16 or AMX (Linux: read from /proc/cpuinfo); False when unknown."""
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    return " avx512_bf16" in flags or " amx_bf16" in flags


def resolve_precision(name: str, device: torch.device) -> str:
    """``auto`` -> ``bf16`` on CUDA with bf16 and on CPUs with native bf16, else ``fp32``."""
    if name != "auto":
        return name
    if device.type == "cuda":
        return "bf16" if torch.cuda.is_bf16_supported() else "fp32"
    return "bf16" if cpu_has_native_bf16() else "fp32"


def seed_everything(seed: int) -> None:
    """Seed python, numpy and torch (CPU and CUDA)."""
    random.seed(seed)
    np.random.seed(seed % 2**32)  # noqa: NPY002 - seeds legacy global users too
    torch.manual_seed(seed)


@contextlib.contextmanager
def thread_limit(threads: int | None) -> Iterator[None]:
    """Run with ``torch.set_num_threads(threads)`` (None: unchanged), restoring the old value after."""
    old = torch.get_num_threads()
    if threads is not None:
        torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(old)


def _batches(images: np.ndarray, batch_size: int) -> Iterator[torch.Tensor]:
    data = torch.from_numpy(images)
    for start in range(0, len(data), batch_size):
        yield data[start:start + batch_size]


def reconstruct_crops(model: DCAE, images: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """uint8 crops ``(N, C, H, W)`` -> (originals, reconstructions), float ``(N, C, H, W)`` in [0, 1]: a figure's
    panel (`learners.figures.plot_reconstructions`). The model's mode is the caller's (eval for figures)."""
    with torch.inference_mode():
        x = torch.from_numpy(images).float() / 255.0
        return x.numpy(), model(x)[0].clamp(0, 1).numpy()


def evaluate_dcae(model: DCAE, images: np.ndarray, batch_size: int = 256, mc_samples: int = 0,
                  device: torch.device | str = "cpu") -> dict[str, np.ndarray]:
    """Per-image signals of uint8 images ``(N, C, H, W)`` in eval mode and float32.

    Returns:
        ``{"features": (N, F), "novelty": (N,)}`` plus ``"mc_variance": (N,)`` when ``mc_samples >= 2``.
    """
    was = model.training
    model.eval()
    out: dict[str, list] = {"features": [], "novelty": [], "mc_variance": []}
    with torch.inference_mode():
        for batch in _batches(images, batch_size):
            x = to_float_images(batch.to(device), channels_last=False)
            out["novelty"].append(reconstruction_error(model, x).cpu())
            out["features"].append(model.encode(x).float().cpu())
            if mc_samples >= 2:
                out["mc_variance"].append(mc_dropout_variance(model, x, mc_samples).cpu())
    model.train(was)
    return {k: torch.cat(v).numpy().astype(np.float64) for k, v in out.items() if v}


def background_image(images: np.ndarray, max_images: int = 512) -> np.ndarray:
    """The per-pixel median of up to ``max_images`` evenly spaced uint8 images ``(N, C, H, W)``: the scene
    without what moves (table, and whatever stays put), float32 ``(C, H, W)`` in [0, 1]."""
    pick = np.unique(np.linspace(0, len(images) - 1, num=min(max_images, len(images))).round().astype(int))
    return (np.median(images[pick], axis=0) / 255.0).astype(np.float32)


# A pixel is foreground where some channel differs from the background by more than this ([0, 1] units).
FOREGROUND_TOLERANCE = 0.1


def scene_masks(images: np.ndarray, episode: np.ndarray, background: np.ndarray) -> np.ndarray:
    """Per episode, the pixels where its median frame differs from the table ``background``: what stays put
    while the arm moves (the bowl and its barley), bool ``(E, 1, H, W)`` indexed like ``episode``'s values."""
    masks = np.zeros((int(episode.max()) + 1, 1, *images.shape[-2:]), bool)
    for e in np.unique(episode):
        median = np.median(images[episode == e], axis=0) / 255.0
        masks[e, 0] = np.abs(median - background).max(0) > FOREGROUND_TOLERANCE
    return masks


def reconstruction_loss(recon: torch.Tensor, x: torch.Tensor, background: torch.Tensor | None,
                        foreground_weight: float, scene: torch.Tensor | None = None,
                        scene_weight: float = 0.0, spoon: torch.Tensor | None = None,
                        spoon_weight: float = 0.0) -> torch.Tensor:
    """MSE, with pixels that differ from ``background`` (the bowl, the barley, the spoon, the arm) counted
    ``1 + foreground_weight`` times, the episode's static scene (``scene`` masks ``(B, 1, H, W)``: the
    bowl and its barley) ``1 + scene_weight`` times and the spoon's pixels (``spoon`` masks ``(B, 1, H, W)``)
    ``1 + spoon_weight`` times: on a 130x130 crop the table is most of the pixels and the arm most of the
    rest, so plain MSE is nearly satisfied without placing the bowl or drawing the spoon. The weights are
    normalised to mean 1 per batch."""
    err = (recon.float() - x).pow(2)
    weight = torch.ones_like(err[:, :1])
    if background is not None and foreground_weight > 0:
        weight = weight + foreground_weight * ((x - background).abs().amax(1, keepdim=True) > FOREGROUND_TOLERANCE)
    for mask, extra in ((scene, scene_weight), (spoon, spoon_weight)):
        if mask is not None and extra > 0:
            weight = weight + extra * mask
    return (err * weight).mean() / weight.mean()


def _shift_with_masks(x: torch.Tensor, masks: list, max_px: int, gen: torch.Generator) -> tuple[torch.Tensor, list]:
    """`random_shifts` of the images and, by the same offsets, of their masks (``None`` entries stay None)."""
    present = [m for m in masks if m is not None]
    both = random_shifts(torch.cat([x, *present], 1), max_px, gen)
    shifted = iter(both[:, x.shape[1] + k:x.shape[1] + k + 1] for k in range(len(present)))
    return both[:, :x.shape[1]], [None if m is None else next(shifted) for m in masks]


def random_shifts(x: torch.Tensor, max_px: int, gen: torch.Generator) -> torch.Tensor:
    """Each image of ``x`` ``(B, C, H, W)`` translated by its own random whole-pixel offset in
    [-max_px, max_px]^2, the border replicated (the crop's edge is table): the bowl and spoon appear at
    positions between those recorded, so the features interpolate instead of memorising a few places."""
    if max_px <= 0:
        return x
    b, _, h, w = x.shape
    padded = F.pad(x, (max_px, max_px, max_px, max_px), mode="replicate")
    offsets = torch.randint(0, 2 * max_px + 1, (b, 2), generator=gen).tolist()
    out = torch.stack([padded[i, :, dy:dy + h, dx:dx + w] for i, (dy, dx) in enumerate(offsets)])
    return out.contiguous(memory_format=torch.channels_last) if x.is_contiguous(
        memory_format=torch.channels_last) else out


class SceneHead(torch.nn.Module):
    """The auxiliary objectives of ``DCAETrainConfig.position_weight`` and ``volume_weight``: a linear map from
    the features to the bowl's position (2 columns) and/or the barley's level (1 for high, 0 for low), each
    column standardised with the training set's statistics (so a weight does not depend on the table's units
    or the grid's extent). Reconstruction alone is met by a code that entangles the bowl with the arm's pose,
    which moves far more pixels, and barely tells the two barley levels apart (docs/learners.md); this asks the
    code to carry them linearly, the way the LSTM and a linear probe read it."""

    def __init__(self, feature_dim: int, targets: torch.Tensor, column_weights: torch.Tensor,
                 columns: tuple[str, ...]) -> None:
        super().__init__()
        self.columns = columns
        self.linear = torch.nn.Linear(feature_dim, targets.shape[1])
        self.register_buffer("mean", targets.mean(0))
        self.register_buffer("std", targets.std(0).clamp_min(1e-6))
        self.register_buffer("targets", (targets - self.mean) / self.std)
        self.register_buffer("column_weights", column_weights)

    @classmethod
    def for_config(cls, feature_dim: int, cfg: DCAETrainConfig, n: int, positions: np.ndarray | None,
                   volumes: np.ndarray | None) -> SceneHead | None:
        """The head ``cfg`` asks for (None when both weights are 0), checking the labels it needs."""
        parts, weights, columns = [], [], []
        if cfg.position_weight > 0:
            if positions is None or np.shape(positions) != (n, 2):
                got = None if positions is None else np.shape(positions)
                raise UserError(f"position_weight needs each training image's bowl position, (N, 2) = ({n}, 2) "
                                 f"metres (fit_dcae(..., positions=)); got {got}")
            parts.append(np.asarray(positions, dtype=np.float32))
            weights += [cfg.position_weight / 2] * 2  # the mean over x and y, times the weight
            columns += ["x", "y"]
        if cfg.volume_weight > 0:
            if volumes is None or np.shape(volumes) != (n,):
                got = None if volumes is None else np.shape(volumes)
                raise UserError(f"volume_weight needs each training image's barley level, (N,) = ({n},) with 1 "
                                 f"for high and 0 for low (fit_dcae(..., volumes=)); got {got}")
            parts.append(np.asarray(volumes, dtype=np.float32)[:, None])
            weights.append(cfg.volume_weight)
            columns.append("level")
        if not parts:
            return None
        return cls(feature_dim, torch.from_numpy(np.concatenate(parts, 1)), torch.tensor(weights), tuple(columns))

    def column_losses(self, features: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        """Each column's MSE (standardised units: 1 is always guessing the mean) ``(D,)``."""
        return (self.linear(features.float()) - self.targets.index_select(0, idx)).pow(2).mean(0)

    def to_dict(self) -> dict:
        return {"columns": list(self.columns), "weight": self.linear.weight.tolist(),
                "bias": self.linear.bias.tolist(), "mean": self.mean.tolist(), "std": self.std.tolist()}


def _lr_factor(schedule: str, total_steps: int) -> Callable[[int], float]:
    if schedule == "cosine":  # decay to 0 over the run: large steps early, fine ones at the end
        return lambda step: 0.5 * (1.0 + math.cos(math.pi * min(step, total_steps) / max(total_steps, 1)))
    return lambda step: 1.0


def fit_dcae(model: DCAE, train_images: np.ndarray, held_out_images: np.ndarray | None = None,
             config: DCAETrainConfig | None = None,
             on_epoch: Callable[[int, float, float | None], None] | None = None,
             episode: np.ndarray | None = None, positions: np.ndarray | None = None,
             volumes: np.ndarray | None = None, resume_path: str | os.PathLike | None = None,
             spoon: np.ndarray | None = None) -> dict:
    """Train ``model`` in place to reconstruct ``train_images`` (uint8 ``(N, C, H, W)``) with MSE.

    ``episode`` ``(N,)``: each image's episode index, needed by ``config.scene_weight`` (the static scene of
    an episode is its median frame's difference from the table). ``positions`` ``(N, 2)``: each image's bowl
    position in metres, needed by ``config.position_weight``; ``volumes`` ``(N,)``: 1 where the barley is high,
    0 where low, needed by ``config.volume_weight`` (see ``SceneHead``). ``spoon`` bool ``(N, 1, H, W)``: the
    pixels each image's spoon covers, needed by ``config.spoon_weight``. ``resume_path``: where the state
    at the end of each epoch is kept (``learners.training_state``): a rerun with the same settings and
    data continues from the last finished epoch, to the same weights as an uninterrupted run.

    Seed the model's initialisation yourself (``seed_everything``) before building it; this seeds
    the batch order from ``config.seed``.

    Returns:
        history: ``train_loss`` and ``held_out_loss`` per epoch, ``images_per_s``, ``wall_s``,
        ``device``, ``precision``, ``threads``, ``steps``.
    """
    cfg = config or DCAETrainConfig()
    if train_images.dtype != np.uint8 or train_images.ndim != 4:
        raise ValueError(f"train_images must be uint8 (N, C, H, W), got {train_images.dtype} {train_images.shape}")
    if len(train_images) == 0:
        raise UserError("no training images; select more episodes")
    device = resolve_device(cfg.device)
    precision = resolve_precision(cfg.precision, device)
    memory_format = torch.channels_last if cfg.channels_last else torch.contiguous_format
    history: dict = {"train_loss": [], "held_out_loss": [], "device": str(device), "precision": precision}
    with thread_limit(cfg.threads):
        history["threads"] = torch.get_num_threads()
        if device.type == "cuda":
            torch.backends.cudnn.benchmark = True  # static shapes: let cuDNN pick its fastest kernels
        model.to(device=device, memory_format=memory_format)
        data = torch.from_numpy(train_images)
        if device.type == "cuda":
            data = data.to(device)
        head = SceneHead.for_config(model.config.feature_dim, cfg, len(data), positions, volumes)
        if head is not None:
            head = head.to(device)
        params = list(model.parameters()) + (list(head.parameters()) if head is not None else [])
        opt = torch.optim.Adam(params, lr=cfg.lr, weight_decay=cfg.weight_decay,
                               fused=device.type == "cuda")
        gen = torch.Generator().manual_seed(cfg.seed)
        n = len(data)
        steps_per_epoch = -(-n // cfg.batch_size)
        schedule = torch.optim.lr_scheduler.LambdaLR(opt, _lr_factor(cfg.lr_schedule, cfg.epochs * steps_per_epoch))
        background = scene = None
        if cfg.foreground_weight > 0 or cfg.scene_weight > 0:
            table = background_image(train_images)
            background = torch.from_numpy(table).to(device)[None]
        if cfg.scene_weight > 0:
            if episode is None or len(episode) != n:
                raise UserError("scene_weight needs each training image's episode index (fit_dcae(..., episode=))")
            scene = torch.from_numpy(scene_masks(train_images, np.asarray(episode), table)).to(device)
            episode_index = torch.from_numpy(np.asarray(episode, dtype=np.int64)).to(device)
        spoon_masks = None
        if cfg.spoon_weight > 0:
            if spoon is None or np.shape(spoon) != (n, 1, *train_images.shape[-2:]):
                raise UserError(f"spoon_weight needs each training image's spoon pixels, bool (N, 1, H, W) = "
                                f"({n}, 1, {train_images.shape[-2]}, {train_images.shape[-1]}) (fit_dcae(..., spoon=); "
                                f"workbench.perception.spoon.episode_spoon_masks gives them), got "
                                f"{None if spoon is None else np.shape(spoon)}")
            spoon_masks = torch.from_numpy(np.ascontiguousarray(spoon, dtype=bool))
            if device.type == "cuda":
                spoon_masks = spoon_masks.to(device)
        state = None if resume_path is None else EpochState(resume_path, _dcae_state_key(
            cfg, model, train_images, held_out_images, episode, positions, volumes,
            spoon if cfg.spoon_weight > 0 else None))
        first_epoch = _resume_dcae(state, device, model, head, opt, schedule, gen, history)
        bar = tqdm(total=cfg.epochs * steps_per_epoch, initial=first_epoch * steps_per_epoch, desc="DCAE",
                   unit="batch", disable=not cfg.progress, dynamic_ncols=True)
        start = time.perf_counter()
        for epoch in range(first_epoch, cfg.epochs):
            model.train()
            total = torch.zeros((), device=device)
            head_total = torch.zeros(len(head.columns) if head is not None else 0, device=device)
            perm = torch.randperm(n, generator=gen).to(data.device)
            for b in range(steps_per_epoch):
                idx = perm[b * cfg.batch_size:(b + 1) * cfg.batch_size]
                x = to_float_images(data.index_select(0, idx).to(device, non_blocking=True), cfg.channels_last)
                masks = [None if scene is None else scene.index_select(0, episode_index.index_select(0, idx)).float(),
                         None if spoon_masks is None else
                         spoon_masks.index_select(0, idx.to(spoon_masks.device)).to(device).float()]
                if cfg.shift_px > 0:  # the masks move with their images
                    x, masks = _shift_with_masks(x, masks, cfg.shift_px, gen)
                with torch.autocast(device.type, dtype=torch.bfloat16, enabled=precision == "bf16"):
                    recon, features = model(x)
                loss = reconstruction_loss(recon, x, background, cfg.foreground_weight, masks[0], cfg.scene_weight,
                                           masks[1], cfg.spoon_weight)
                total += loss.detach() * len(idx)  # the history's train_loss is the reconstruction's alone
                if head is not None:
                    column_losses = head.column_losses(features, idx)
                    head_total += column_losses.detach() * len(idx)
                    loss = loss + (head.column_weights * column_losses).sum()
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                schedule.step()
                bar.update()
            history["train_loss"].append(float(total) / n)
            if head is not None:  # standardised units: 1 is always guessing the mean
                per_column = dict(zip(head.columns, (head_total / n).tolist(), strict=True))
                if "x" in per_column:
                    history.setdefault("position_loss", []).append((per_column["x"] + per_column["y"]) / 2)
                if "level" in per_column:
                    history.setdefault("volume_loss", []).append(per_column["level"])
            held = None
            if held_out_images is not None and len(held_out_images):
                signals = evaluate_dcae(model, held_out_images, cfg.eval_batch_size, device=device)
                held = float(signals["novelty"].mean())
                history["held_out_loss"].append(held)
            bar.set_postfix(epoch=epoch + 1, loss=f"{history['train_loss'][-1]:.4g}",
                            held_out=f"{held:.4g}" if held is not None else "-")
            if state is not None:
                state.save({"epoch": epoch + 1, "model": model.state_dict(), "opt": opt.state_dict(),
                            "schedule": schedule.state_dict(), "gen": gen.get_state(), "rng": rng_states(device),
                            "head": head.state_dict() if head is not None else None, "history": history})
            if on_epoch:
                on_epoch(epoch, history["train_loss"][-1], held)
        if state is not None:
            state.clear()
        if device.type == "cuda":
            torch.cuda.synchronize()
        wall = time.perf_counter() - start
        bar.close()
    model.to(device="cpu", memory_format=torch.contiguous_format)
    if head is not None:
        history["scene_head"] = head.cpu().to_dict()
    sitting = cfg.epochs - first_epoch  # wall_s and images_per_s are this sitting's
    history.update(wall_s=wall, steps=cfg.epochs * steps_per_epoch, images_per_s=sitting * n / max(wall, 1e-9),
                   resumed_from_epoch=first_epoch)
    return history


def _dcae_state_key(cfg: DCAETrainConfig, model: DCAE, *data) -> dict:
    """What a saved DCAE training state must share with this run: the settings that change the weights
    (not the device, threads, progress bar or evaluation batch), the architecture and the data."""
    settings = {k: v for k, v in asdict(cfg).items() if k not in ("device", "threads", "progress", "eval_batch_size")}
    return {"kind": "dcae", "settings": settings, "model": asdict(model.config), "data": data_digest(*data)}


def _resume_dcae(state, device, model, head, opt, schedule, gen, history: dict) -> int:
    """Load a saved state into the run (model, head, optimiser, schedule, generators, history); returns
    the first epoch still to train (0 without one)."""
    saved = state.load(device) if state is not None else None
    if saved is None:
        if state is not None and state.path.exists():
            print(f"DCAE: {state.path} is from other settings or data (or cut off): training from the start",
                  flush=True)
        return 0
    model.load_state_dict(saved["model"])
    if head is not None and saved["head"] is not None:
        head.load_state_dict(saved["head"])
    opt.load_state_dict(saved["opt"])
    schedule.load_state_dict(saved["schedule"])
    gen.set_state(saved["gen"].cpu())
    restore_rng_states(saved["rng"], device)
    history.update({k: v for k, v in saved["history"].items() if k not in ("device", "precision", "threads")})
    print(f"DCAE: resuming after epoch {saved['epoch']} of {state.path}", flush=True)
    return int(saved["epoch"])


def sequence_loss(model: SequenceLSTM, x: torch.Tensor, y: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Masked next-step MSE over ``(B, L, D)`` windows."""
    pred, _ = model(x)
    per_step = (pred - y).pow(2).mean(-1)
    return (per_step * mask).sum() / mask.sum().clamp_min(1.0)


def fit_lstm(model: SequenceLSTM, train_sequences: Sequence[np.ndarray],
             held_out_sequences: Sequence[np.ndarray] = (), config: LSTMTrainConfig | None = None,
             on_progress: Callable[[int], None] | None = None) -> dict:
    """Train ``model`` in place on normalised sequences ``(T_i, D)`` to predict each next step.

    Each iteration draws ``batch_size`` windows of ``model.config.window`` steps (every start is a
    window; see ``make_windows``), adds Gaussian noise of ``model.config.input_noise_std`` to the
    inputs only, and minimises the masked next-step MSE with Adam. ``on_progress(iterations done)`` is
    called every ``eval_every`` iterations (a parent process's progress bar).

    Returns:
        history: ``iteration``/``train_loss`` (mean over each ``eval_every`` block), ``held_out_loss``
        (teacher-forced, at the same iterations), ``wall_s``, ``device``.
    """
    cfg = config or LSTMTrainConfig()
    device = resolve_device(cfg.device)
    windows = make_windows(train_sequences, model.config.window)
    held_windows = make_windows(held_out_sequences, model.config.window) if held_out_sequences else []
    rng = np.random.default_rng(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)
    history: dict = {"iteration": [], "train_loss": [], "held_out_loss": [], "device": str(device)}
    noise = model.config.input_noise_std
    with thread_limit(cfg.threads):
        model.to(device)
        opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        held = None
        if held_windows:
            batch = window_batch(held_out_sequences, held_windows, model.config)
            held = [torch.from_numpy(a).to(device) for a in batch]
        running, count = 0.0, 0
        start = time.perf_counter()
        bar = tqdm(range(cfg.iterations), desc="LSTM", unit="it", disable=not cfg.progress, dynamic_ncols=True)
        for it in bar:
            model.train()
            pick = rng.integers(len(windows), size=cfg.batch_size)
            x, y, mask = (torch.from_numpy(a).to(device) for a in window_batch(
                train_sequences, [windows[i] for i in pick], model.config))
            if noise > 0:
                x = x + noise * torch.randn(x.shape, generator=gen).to(device)
            loss = sequence_loss(model, x, y, mask)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if cfg.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
            opt.step()
            running += loss.item()
            count += 1
            if (it + 1) % cfg.eval_every == 0 or it + 1 == cfg.iterations:
                history["iteration"].append(it + 1)
                history["train_loss"].append(running / count)
                running, count = 0.0, 0
                if on_progress is not None:
                    on_progress(it + 1)
                if held is not None:
                    model.eval()
                    with torch.inference_mode():
                        history["held_out_loss"].append(float(sequence_loss(model, *held)))
                bar.set_postfix(loss=f"{history['train_loss'][-1]:.4g}",
                                held_out=f"{history['held_out_loss'][-1]:.4g}" if held is not None else "-")
        history["wall_s"] = time.perf_counter() - start
    model.cpu().eval()
    return history
