"""What the DCAE's training minimises besides plain reconstruction: weighted pixels, random shifts, the scene head.

``learners.train.fit_dcae`` uses them. On a 130x130 crop the table is most of the pixels and the arm most of
the rest, so plain MSE is nearly met without placing the bowl or drawing the spoon: ``reconstruction_loss``
counts the foreground, the episode's static scene and the spoon more (``DCAETrainConfig.foreground_weight``,
``scene_weight``, ``spoon_weight``); ``random_shifts`` moves each image (and its masks) by a few pixels
(``shift_px``); ``SceneHead`` asks the code to carry the bowl's position and the barley's level linearly
(``position_weight``, ``volume_weight``).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from learners.configs import DCAETrainConfig
from learners.episodes.errors import UserError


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
    terms = []
    if background is not None and foreground_weight > 0:
        terms.append(foreground_weight * ((x - background).abs().amax(1, keepdim=True) > FOREGROUND_TOLERANCE))
    terms += [extra * mask for mask, extra in ((scene, scene_weight), (spoon, spoon_weight))
              if mask is not None and extra > 0]
    if not terms:  # the paper's plain MSE: one fused kernel forward and back instead of five temporaries
        return F.mse_loss(recon.float(), x)
    err = (recon.float() - x).pow(2)
    weight = torch.ones_like(err[:, :1])
    for term in terms:  # added in this order, as before
        weight = weight + term
    return (err * weight).mean() / weight.mean()


def shift_with_masks(x: torch.Tensor, masks: list, max_px: int, gen: torch.Generator) -> tuple[torch.Tensor, list]:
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
