"""Feature statistics the way LeRobot computes them (`lerobot/datasets/compute_stats.py`, 0.4.4).

Per episode: min, max, mean, std, count and the q01/q10/q50/q90/q99 quantiles of each feature, over frames
for vectors (shape (D,)) and over frames and pixels per channel for images (shape (C, 1, 1), values scaled to
[0, 1] for 8-bit images as LeRobot does). Over the dataset: `aggregate`, LeRobot's `aggregate_stats`
(count-weighted means, pooled variance, min of mins, max of maxes, count-weighted quantiles).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from workbench.interop.lerobot_format import DEFAULT_QUANTILES


def _q_name(q: float) -> str:
    return f"q{round(q * 100):02d}"


def feature_stats(values: np.ndarray, image: bool = False) -> dict[str, np.ndarray]:
    """Stats of one episode's feature: `values` (T, D) for a vector, (T, H, W, C) for an image (channels last)."""
    values = np.asarray(values, dtype=np.float64)
    if image:
        flat = values.reshape(-1, values.shape[-1])  # pixels x channels
        keep = (-1, 1, 1)
    else:
        flat = values.reshape(values.shape[0], -1)
        keep = (-1,)
    stats = {"min": flat.min(0), "max": flat.max(0), "mean": flat.mean(0), "std": flat.std(0)}
    for q, value in zip(DEFAULT_QUANTILES, np.quantile(flat, DEFAULT_QUANTILES, axis=0), strict=True):
        stats[_q_name(q)] = value
    stats = {k: v.reshape(keep) for k, v in stats.items()}
    stats["count"] = np.array([values.shape[0]], dtype=np.int64)
    return stats


def aggregate(per_episode: Sequence[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """One feature's stats over several episodes (LeRobot's `aggregate_feature_stats`)."""
    counts = np.array([s["count"][0] for s in per_episode], dtype=np.float64)
    weights = counts / counts.sum()
    means = np.stack([s["mean"] for s in per_episode])
    w = weights.reshape((-1,) + (1,) * (means.ndim - 1))
    mean = (means * w).sum(0)
    variances = np.stack([s["std"] ** 2 for s in per_episode])
    var = ((variances + (means - mean) ** 2) * w).sum(0)
    out = {"min": np.stack([s["min"] for s in per_episode]).min(0),
           "max": np.stack([s["max"] for s in per_episode]).max(0), "mean": mean, "std": np.sqrt(var),
           "count": np.array([int(counts.sum())], dtype=np.int64)}
    for q in DEFAULT_QUANTILES:
        name = _q_name(q)
        out[name] = (np.stack([s[name] for s in per_episode]) * w).sum(0)
    return out


def to_json(stats: dict[str, np.ndarray]) -> dict[str, list]:
    """Stats as JSON lists (meta/stats.json, the `stats/...` columns of the episodes parquet)."""
    return {k: np.asarray(v).tolist() for k, v in stats.items()}


__all__ = ["aggregate", "feature_stats", "to_json"]
