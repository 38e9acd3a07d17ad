"""The spoon-weighted reconstruction loss (``DCAETrainConfig.spoon_weight``) on images where the answer is known:
a thin bright bar (the spoon) at a random place and angle on a plain table, beside a large disk (the bowl)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from learners.dcae import DCAE, DCAEConfig
from learners.dcae_objectives import reconstruction_loss
from learners.episodes.errors import UserError
from learners.train import DCAETrainConfig, fit_dcae, seed_everything

SIDE = 32


def test_the_spoon_pixels_count_one_plus_the_weight_times():
    x = torch.zeros(1, 3, 2, 2)
    recon = torch.zeros(1, 3, 2, 2)
    recon[0, :, 0, 0] = 1.0  # error 1 on the spoon's pixel, 0 elsewhere
    spoon = torch.zeros(1, 1, 2, 2)
    spoon[0, 0, 0, 0] = 1.0
    # weights (1 + 3, 1, 1, 1): mean over pixels of error x weight = 4/4, over the mean weight 7/4
    loss = reconstruction_loss(recon, x, None, 0.0, spoon=spoon, spoon_weight=3.0)
    assert loss.item() == pytest.approx(1.0 / (7 / 4))
    assert reconstruction_loss(recon, x, None, 0.0).item() == pytest.approx(0.25)


def _scenes(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:SIDE, 0:SIDE] + 0.5
    images = np.full((n, 3, SIDE, SIDE), 110, np.uint8)
    masks = np.zeros((n, 1, SIDE, SIDE), bool)
    for k in range(n):
        bx, by = rng.uniform(9, SIDE - 9, 2)
        images[k][:, (xx - bx) ** 2 + (yy - by) ** 2 < 7**2] = np.array([230, 200, 40])[:, None]
        cx, cy, angle = *rng.uniform(8, SIDE - 8, 2), rng.uniform(0, np.pi)
        along = (xx - cx) * np.cos(angle) + (yy - cy) * np.sin(angle)
        across = -(xx - cx) * np.sin(angle) + (yy - cy) * np.cos(angle)
        bar = (np.abs(along) < 7) & (np.abs(across) < 0.8)
        images[k][:, bar] = 250
        masks[k, 0] = bar
    return images, masks


def _spoon_error(weight: float, images: np.ndarray, masks: np.ndarray) -> float:
    seed_everything(0)
    model = DCAE(DCAEConfig(image_size=SIDE, conv_channels=(8, 8), fc_sizes=(64, 16), dropout=0.0))
    fit_dcae(model, images, None, DCAETrainConfig(epochs=30, batch_size=16, progress=False, device="cpu", threads=1,
                                                  spoon_weight=weight), spoon=masks if weight else None)
    model.eval()
    with torch.no_grad():
        x = torch.from_numpy(images).float() / 255
        err = (model(x)[0] - x).pow(2).mean(1, keepdim=True).numpy()
    return float(err[masks].mean())


def test_weighting_the_spoon_makes_the_dcae_draw_it():
    images, masks = _scenes(192, seed=0)
    plain, weighted = _spoon_error(0.0, images, masks), _spoon_error(20.0, images, masks)
    assert weighted < 0.7 * plain, (weighted, plain)


def test_spoon_weight_without_the_masks_is_refused_naming_them():
    images, masks = _scenes(8, seed=1)
    cfg = DCAETrainConfig(epochs=1, progress=False, device="cpu", spoon_weight=5.0)
    model = DCAE(DCAEConfig(image_size=SIDE, conv_channels=(8, 8), fc_sizes=(16, 4)))
    with pytest.raises(UserError, match="spoon_weight needs each training image's spoon pixels.*episode_spoon_masks"):
        fit_dcae(model, images, None, cfg)
    with pytest.raises(UserError, match=r"\(8, 1, 32, 32\)"):
        fit_dcae(model, images, None, cfg, spoon=masks[:4])
    with pytest.raises(UserError, match="spoon_weight=-1.*>= 0"):
        DCAETrainConfig(spoon_weight=-1.0)


def test_spoon_weight_trains_with_shifted_crops_and_masks():
    images, masks = _scenes(16, seed=2)
    model = DCAE(DCAEConfig(image_size=SIDE, conv_channels=(8, 8), fc_sizes=(16, 4)))
    history = fit_dcae(model, images, None, DCAETrainConfig(epochs=2, batch_size=8, progress=False, device="cpu",
                                                            spoon_weight=5.0, shift_px=2), spoon=masks)
    assert len(history["train_loss"]) == 2 and np.isfinite(history["train_loss"]).all()
