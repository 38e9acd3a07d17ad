"""How raw crops become the DCAE's uint8 images: RGB as it is, depth (metres) min-max scaled to [0, 1].

The depth range is fitted on the training crops' valid readings and travels with the checkpoint
(``learners.checkpoint``); a depth of 0 ("no reading") stays 0. numpy only.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from learners.episodes.errors import UserError

MODALITIES = ("rgb", "depth")


@dataclass(frozen=True)
class ImageNormaliser:
    """Maps raw crops to uint8 ``(N, C, H, W)``; the model divides by 255 to get [0, 1].

    RGB: the bytes as they are. Depth: ``(d - near) / (far - near)`` clipped to [0, 1], 0 for no reading.
    """

    modality: str
    depth_near_m: float = 0.0
    depth_far_m: float = 1.0

    def __post_init__(self) -> None:
        if self.modality not in MODALITIES:
            raise UserError(f"modality {self.modality!r} is not one of {', '.join(MODALITIES)}; "
                             f"use modality 'rgb' or 'depth'")
        if not self.depth_far_m > self.depth_near_m:
            raise UserError(f"depth range [{self.depth_near_m}, {self.depth_far_m}] m is empty; far must exceed near")

    @property
    def channels(self) -> int:
        return 3 if self.modality == "rgb" else 1

    @classmethod
    def fit(cls, modality: str, raw_frames: Iterable[np.ndarray], margin: float = 0.05) -> ImageNormaliser:
        """The normaliser for ``modality``; for depth, the valid range of ``raw_frames`` widened by ``margin``."""
        if modality != "depth":
            return cls(modality)
        lo, hi = np.inf, -np.inf
        for frames in raw_frames:
            valid = frames[frames > 0]
            if valid.size:
                lo, hi = min(lo, float(valid.min())), max(hi, float(valid.max()))
        if not np.isfinite(lo):
            raise UserError("the depth crops hold no valid reading (all 0); check the camera or use modality 'rgb'")
        pad = max(margin * (hi - lo), 1e-3)
        return cls("depth", max(0.0, lo - pad), hi + pad)

    def to_uint8(self, raw: np.ndarray) -> np.ndarray:
        """Raw crops -> uint8 ``(N, C, H, W)``.

        Args:
            raw: RGB uint8 ``(N, H, W, 3)`` or ``(H, W, 3)``; depth float metres ``(N, H, W)`` or ``(H, W)``.
        """
        if self.modality == "rgb":
            if raw.ndim == 3:
                raw = raw[None]
            if raw.ndim != 4 or raw.shape[-1] != 3:
                raise ValueError(f"RGB crops must be (N, H, W, 3) uint8, got shape {raw.shape}")
            if raw.dtype != np.uint8:  # a float image in [0, 1] cast to uint8 would be read as black
                raise ValueError(f"RGB crops must be uint8 (0..255), got {raw.dtype}; convert a float image in "
                                 f"[0, 1] with (image * 255).round().astype(np.uint8)")
            return np.ascontiguousarray(raw.transpose(0, 3, 1, 2))
        if raw.ndim == 2:
            raw = raw[None]
        if raw.ndim != 3:
            raise ValueError(f"depth crops must be (N, H, W) float metres, got shape {raw.shape}")
        scaled = (raw.astype(np.float32) - self.depth_near_m) / (self.depth_far_m - self.depth_near_m)
        scaled = np.where(raw > 0, np.clip(scaled, 0.0, 1.0), 0.0)
        return np.rint(scaled * 255.0).astype(np.uint8)[:, None]

    def to_dict(self) -> dict:
        return {"modality": self.modality, "depth_near_m": self.depth_near_m, "depth_far_m": self.depth_far_m}

    @classmethod
    def from_dict(cls, d: dict) -> ImageNormaliser:
        return cls(str(d["modality"]), float(d["depth_near_m"]), float(d["depth_far_m"]))
