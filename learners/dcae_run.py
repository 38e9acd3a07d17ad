"""One DCAE training run in named steps, for ``learners.train.fit_dcae``: its parts prepared, an epoch, the
state kept after each epoch and a resume from it.

The parts are made in the order the recorded runs made them (the scene head's initialisation draws from
torch's global generator, as the model's dropout does later), so a run's weights are those it gave before
the loop was split into these steps.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np
import torch

from learners.configs import DCAETrainConfig
from learners.dcae import DCAE, to_float_images
from learners.dcae_objectives import SceneHead, background_image, reconstruction_loss, scene_masks, shift_with_masks
from learners.episodes.errors import UserError
from learners.training_state import data_digest, restore_rng_states, rng_states

logger = logging.getLogger(__name__)


def _lr_factor(schedule: str, total_steps: int) -> Callable[[int], float]:
    if schedule == "cosine":  # decay to 0 over the run: large steps early, fine ones at the end
        return lambda step: 0.5 * (1.0 + math.cos(math.pi * min(step, total_steps) / max(total_steps, 1)))
    return lambda step: 1.0


@dataclass
class DCAERun:
    """What one DCAE training run steps: the model and its scene head (None without one), the optimiser and its
    schedule, the batch order's generator, and the training set on its device with what the loss weighs
    (the table's background, the episodes' scene masks and each image's episode, the spoon masks)."""

    cfg: DCAETrainConfig
    device: torch.device
    precision: str
    model: DCAE
    head: SceneHead | None
    opt: torch.optim.Optimizer
    schedule: torch.optim.lr_scheduler.LambdaLR
    gen: torch.Generator
    data: torch.Tensor
    steps_per_epoch: int
    background: torch.Tensor | None = None
    scene: torch.Tensor | None = None
    episode_index: torch.Tensor | None = None
    spoon: torch.Tensor | None = None

    @classmethod
    def prepare(cls, model: DCAE, train_images: np.ndarray, cfg: DCAETrainConfig, device: torch.device,
                precision: str, episode, positions, volumes, spoon) -> DCAERun:
        """The run's parts, checking the labels the weights need. The order is the recorded runs': the head's
        initialisation draws from torch's global generator, as the model's dropout does later."""
        data = torch.from_numpy(train_images)
        if device.type == "cuda":
            data = data.to(device)
        n = len(data)
        head = SceneHead.for_config(model.config.feature_dim, cfg, n, positions, volumes)
        if head is not None:
            head = head.to(device)
        params = list(model.parameters()) + (list(head.parameters()) if head is not None else [])
        # Fused Adam: one kernel for all parameters instead of ~10 ops each (a tenth of a CPU step unfused).
        opt = torch.optim.Adam(params, lr=cfg.lr, weight_decay=cfg.weight_decay, fused=True)
        gen = torch.Generator().manual_seed(cfg.seed)
        steps_per_epoch = -(-n // cfg.batch_size)
        schedule = torch.optim.lr_scheduler.LambdaLR(opt, _lr_factor(cfg.lr_schedule, cfg.epochs * steps_per_epoch))
        run = cls(cfg, device, precision, model, head, opt, schedule, gen, data, steps_per_epoch)
        if cfg.foreground_weight > 0 or cfg.scene_weight > 0:
            table = background_image(train_images)
            run.background = torch.from_numpy(table).to(device)[None]
        if cfg.scene_weight > 0:
            if episode is None or len(episode) != n:
                raise UserError("scene_weight needs each training image's episode index (fit_dcae(..., episode=))")
            run.scene = torch.from_numpy(scene_masks(train_images, np.asarray(episode), table)).to(device)
            run.episode_index = torch.from_numpy(np.asarray(episode, dtype=np.int64)).to(device)
        if cfg.spoon_weight > 0:
            if spoon is None or np.shape(spoon) != (n, 1, *train_images.shape[-2:]):
                raise UserError(f"spoon_weight needs each training image's spoon pixels, bool (N, 1, H, W) = "
                                f"({n}, 1, {train_images.shape[-2]}, {train_images.shape[-1]}) (fit_dcae(..., spoon=); "
                                f"workbench.perception.spoon.episode_spoon_masks gives them), got "
                                f"{None if spoon is None else np.shape(spoon)}")
            run.spoon = torch.from_numpy(np.ascontiguousarray(spoon, dtype=bool))
            if device.type == "cuda":
                run.spoon = run.spoon.to(device)
        return run

    def train_epoch(self, history: dict, bar) -> None:
        """One pass over the training set in a random order; appends the epoch's mean reconstruction loss
        (and the head's position and volume losses) to `history`."""
        self.model.train()
        n = len(self.data)
        total = torch.zeros((), device=self.device)
        head = self.head
        head_total = torch.zeros(len(head.columns) if head is not None else 0, device=self.device)
        perm = torch.randperm(n, generator=self.gen).to(self.data.device)
        for b in range(self.steps_per_epoch):
            idx = perm[b * self.cfg.batch_size:(b + 1) * self.cfg.batch_size]
            loss, features = self._reconstruction_loss(idx)
            total += loss.detach() * len(idx)  # the history's train_loss is the reconstruction's alone
            if head is not None:
                column_losses = head.column_losses(features, idx)
                head_total += column_losses.detach() * len(idx)
                loss = loss + (head.column_weights * column_losses).sum()
            self.opt.zero_grad(set_to_none=True)
            loss.backward()
            self.opt.step()
            self.schedule.step()
            bar.update()
        history["train_loss"].append(float(total) / n)
        if head is not None:  # standardised units: 1 is always guessing the mean
            per_column = dict(zip(head.columns, (head_total / n).tolist(), strict=True))
            if "x" in per_column:
                history.setdefault("position_loss", []).append((per_column["x"] + per_column["y"]) / 2)
            if "level" in per_column:
                history.setdefault("volume_loss", []).append(per_column["level"])

    def _reconstruction_loss(self, idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The weighted reconstruction loss of the images `idx` (shifted with their masks) and their features."""
        cfg, device = self.cfg, self.device
        x = to_float_images(self.data.index_select(0, idx).to(device, non_blocking=True), cfg.channels_last)
        masks = [None if self.scene is None else
                 self.scene.index_select(0, self.episode_index.index_select(0, idx)).float(),
                 None if self.spoon is None else
                 self.spoon.index_select(0, idx.to(self.spoon.device)).to(device).float()]
        if cfg.shift_px > 0:  # the masks move with their images
            x, masks = shift_with_masks(x, masks, cfg.shift_px, self.gen)
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=self.precision == "bf16"):
            recon, features = self.model(x)
        loss = reconstruction_loss(recon, x, self.background, cfg.foreground_weight, masks[0], cfg.scene_weight,
                                   masks[1], cfg.spoon_weight)
        return loss, features

    def state(self, epoch: int, history: dict) -> dict:
        """What `EpochState` keeps after `epoch` epochs, for `resume_dcae`."""
        return {"epoch": epoch, "model": self.model.state_dict(), "opt": self.opt.state_dict(),
                "schedule": self.schedule.state_dict(), "gen": self.gen.get_state(), "rng": rng_states(self.device),
                "head": self.head.state_dict() if self.head is not None else None, "history": history}


def dcae_state_key(cfg: DCAETrainConfig, model: DCAE, *data) -> dict:
    """What a saved DCAE training state must share with this run: the settings that change the weights
    (not the device, threads, progress bar or evaluation batch), the architecture and the data."""
    settings = {k: v for k, v in asdict(cfg).items() if k not in ("device", "threads", "progress", "eval_batch_size")}
    return {"kind": "dcae", "settings": settings, "model": asdict(model.config), "data": data_digest(*data)}


def resume_dcae(state, run: DCAERun, history: dict) -> int:
    """Load a saved state into the run (model, head, optimiser, schedule, generators, history); returns
    the first epoch still to train (0 without one)."""
    saved = state.load(run.device) if state is not None else None
    if saved is None:
        if state is not None and state.path.exists():
            logger.warning(f"DCAE: {state.path} is from other settings or data (or cut off): training from the start")
        return 0
    run.model.load_state_dict(saved["model"])
    if run.head is not None and saved["head"] is not None:
        run.head.load_state_dict(saved["head"])
    run.opt.load_state_dict(saved["opt"])
    run.schedule.load_state_dict(saved["schedule"])
    run.gen.set_state(saved["gen"].cpu())
    restore_rng_states(saved["rng"], run.device)
    history.update({k: v for k, v in saved["history"].items() if k not in ("device", "precision", "threads")})
    logger.info(f"DCAE: resuming after epoch {saved['epoch']} of {state.path}")
    return int(saved["epoch"])
