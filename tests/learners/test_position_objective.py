"""The DCAE's auxiliary bowl-position objective (``DCAETrainConfig.position_weight``) on images where the answer
is known: a disk (the bowl) placed on a grid, a second disk (the arm) anywhere."""

from __future__ import annotations

import numpy as np
import pytest

from learners.dcae import DCAE, DCAEConfig
from learners.episodes.errors import UserError
from learners.probe import linear_probe
from learners.train import DCAETrainConfig, evaluate_dcae, fit_dcae, seed_everything

SIDE = 32


def _scenes(centres: np.ndarray, per: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """uint8 (N, 3, 32, 32) images, bowl xy in 'metres' (N, 2) and each image's position index."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:SIDE, 0:SIDE]
    images, xy, group = [], [], []
    for g, (cx, cy) in enumerate(centres):
        for _ in range(per):
            img = np.full((SIDE, SIDE, 3), 120, np.uint8)
            img[(xx - cx) ** 2 + (yy - cy) ** 2 < 5**2] = (230, 200, 40)
            ax, ay = rng.uniform(4, SIDE - 4, size=2)  # the arm: large, anywhere, unrelated to the bowl
            img[(xx - ax) ** 2 + (yy - ay) ** 2 < 6**2] = (30, 30, 40)
            images.append(img.transpose(2, 0, 1))
            xy.append((0.4 + 0.01 * cx, -0.1 + 0.01 * cy))
            group.append(g)
    return np.stack(images), np.array(xy), np.array(group)


def _grid(values) -> np.ndarray:
    return np.array([(x, y) for x in values for y in values], dtype=float)


def _config() -> DCAEConfig:
    return DCAEConfig(image_size=SIDE, conv_channels=(8, 8), fc_sizes=(32, 4), dropout=0.0)


def _probe_ratio_at_unseen_positions(position_weight: float) -> tuple[float, dict]:
    """Train on a 5x5 grid of bowl positions; probe the features at a 4x4 grid between them (never trained on):
    the probe's median error over always guessing the mean."""
    train, xy, _ = _scenes(_grid(np.linspace(8, 24, 5)), per=6, seed=0)
    unseen, unseen_xy, unseen_group = _scenes(_grid(np.linspace(10, 22, 4)), per=4, seed=1)
    seed_everything(0)
    model = DCAE(_config())
    history = fit_dcae(model, train, None, DCAETrainConfig(epochs=40, batch_size=16, progress=False, device="cpu",
                                                           threads=1, position_weight=position_weight), positions=xy)
    result = linear_probe(evaluate_dcae(model, unseen)["features"], unseen_xy, unseen_group, folds=4)
    return result.median_error / result.baseline_median_error, history


def test_the_position_objective_puts_unseen_bowl_positions_into_the_features_linearly():
    ratio, history = _probe_ratio_at_unseen_positions(1.0)
    assert ratio < 0.3, ratio
    assert history["position_loss"][-1] < 0.2 * history["position_loss"][0]  # standardised: 1 = the mean
    assert np.shape(history["scene_head"]["weight"]) == (2, 4)
    # Reconstruction alone codes the larger, moving arm disk and not the bowl's place (measured: 0.99).
    assert _probe_ratio_at_unseen_positions(0.0)[0] > 0.6


def test_without_the_weight_no_head_trains_and_no_position_is_needed():
    train, _, _ = _scenes(_grid((10, 20)), per=2, seed=0)
    seed_everything(0)
    history = fit_dcae(DCAE(_config()), train, None, DCAETrainConfig(epochs=1, progress=False, device="cpu"))
    assert "position_loss" not in history and "position_head" not in history


@pytest.mark.parametrize("positions", [None, np.zeros((3, 2))])
def test_a_position_weight_without_one_position_per_image_says_what_to_pass(positions):
    train, _, _ = _scenes(_grid((10, 20)), per=2, seed=0)
    with pytest.raises(UserError, match=r"bowl position, \(N, 2\) = \(8, 2\).*positions="):
        fit_dcae(DCAE(_config()), train, None, DCAETrainConfig(epochs=1, progress=False, device="cpu",
                                                               position_weight=1.0), positions=positions)


def test_a_negative_position_weight_is_refused():
    with pytest.raises(UserError, match="position_weight=-1.*>= 0"):
        DCAETrainConfig(position_weight=-1.0)


def test_the_volume_objective_needs_one_level_per_image_and_reports_its_loss():
    train, xy, group = _scenes(_grid((10, 20)), per=2, seed=0)
    cfg = DCAETrainConfig(epochs=2, progress=False, device="cpu", position_weight=1.0, volume_weight=1.0)
    with pytest.raises(UserError, match=r"barley level, \(N,\) = \(8,\).*volumes="):
        fit_dcae(DCAE(_config()), train, None, cfg, positions=xy)
    history = fit_dcae(DCAE(_config()), train, None, cfg, positions=xy, volumes=(group % 2).astype(float))
    assert len(history["volume_loss"]) == len(history["position_loss"]) == 2
    assert history["scene_head"]["columns"] == ["x", "y", "level"]
