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
whole uint8 set is moved to the GPU once. The DCAE loop's steps are ``learners.dcae_run``, what its
loss weighs besides plain MSE ``learners.dcae_objectives``.
"""

from __future__ import annotations

import contextlib
import os
import random
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from learners.confidence import mc_dropout_variance, reconstruction_error
from learners.configs import DCAETrainConfig, LSTMTrainConfig  # noqa: F401 - re-exported: they lived here
from learners.dcae import DCAE, to_float_images
from learners.dcae_run import DCAERun, dcae_state_key, resume_dcae
from learners.episodes.errors import UserError
from learners.lstm import SequenceLSTM, chunk_outputs, make_windows, predicted_inputs, window_batch
from learners.training_state import EpochState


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
        run = DCAERun.prepare(model, train_images, cfg, device, precision, episode, positions, volumes, spoon)
        state = None if resume_path is None else EpochState(resume_path, dcae_state_key(
            cfg, model, train_images, held_out_images, episode, positions, volumes,
            spoon if cfg.spoon_weight > 0 else None))
        first_epoch = resume_dcae(state, run, history)
        bar = tqdm(total=cfg.epochs * run.steps_per_epoch, initial=first_epoch * run.steps_per_epoch, desc="DCAE",
                   unit="batch", disable=not cfg.progress, dynamic_ncols=True)
        start = time.perf_counter()
        for epoch in range(first_epoch, cfg.epochs):
            run.train_epoch(history, bar)
            held = None
            if held_out_images is not None and len(held_out_images):
                signals = evaluate_dcae(model, held_out_images, cfg.eval_batch_size, device=device)
                held = float(signals["novelty"].mean())
                history["held_out_loss"].append(held)
            bar.set_postfix(epoch=epoch + 1, loss=f"{history['train_loss'][-1]:.4g}",
                            held_out=f"{held:.4g}" if held is not None else "-")
            if state is not None:
                state.save(run.state(epoch + 1, history))
            if on_epoch:
                on_epoch(epoch, history["train_loss"][-1], held)
        if state is not None:
            state.clear()
        if device.type == "cuda":
            torch.cuda.synchronize()
        wall = time.perf_counter() - start
        bar.close()
    model.to(device="cpu", memory_format=torch.contiguous_format)
    if run.head is not None:
        history["scene_head"] = run.head.cpu().to_dict()
    n = len(train_images)
    sitting = cfg.epochs - first_epoch  # wall_s and images_per_s are this sitting's
    history.update(wall_s=wall, steps=cfg.epochs * run.steps_per_epoch, images_per_s=sitting * n / max(wall, 1e-9),
                   resumed_from_epoch=first_epoch)
    return history


def sequence_loss(model: SequenceLSTM, x: torch.Tensor, y: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Masked next-step MSE over ``(B, L, D)`` windows."""
    pred, _ = model(x)
    per_step = (pred - y).pow(2).mean(-1)
    return (per_step * mask).sum() / mask.sum().clamp_min(1.0)


def own_predictions_mixed_in(model: SequenceLSTM, x: torch.Tensor, share: float,
                             gen: torch.Generator) -> torch.Tensor:
    """Parallel scheduled sampling: ``x`` ``(B, L, D)`` with each step's features and joints (after the first)
    replaced, with probability ``share``, by the model's own teacher-forced prediction of them from the step
    before; the clock and the force stay as sensed, as the closed loop senses them."""
    cfg = model.config
    was = model.training
    model.eval()
    with torch.no_grad():
        out, _ = model(x)
        predicted = predicted_inputs(cfg, x, chunk_outputs(cfg, out)[..., 0, :])
    model.train(was)
    own = cfg.feature_dim + cfg.joint_dim  # features, then joints: what the loop's own motion changes
    pick = (torch.rand(x.shape[0], x.shape[1] - 1, 1, generator=gen) < share).to(x.device)
    mixed = x.clone()
    mixed[:, 1:, :own] = torch.where(pick, predicted[:, :-1, :own], x[:, 1:, :own])
    return mixed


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
            if cfg.scheduled_sampling > 0:
                share = cfg.scheduled_sampling * min(1.0, (it + 1) / max(1, cfg.iterations // 2))
                x = own_predictions_mixed_in(model, x, share, gen)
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
