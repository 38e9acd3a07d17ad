"""Feature statistics the way LeRobot computes them (`lerobot/datasets/compute_stats.py`, lerobot 0.4.4).

Per episode (LeRobot's `compute_episode_stats` -> `get_feature_stats`): min, max, mean, std, count and the
q01/q10/q50/q90/q99 quantiles of each feature, the quantiles read off LeRobot's histogram
(`RunningQuantileStats`: 5000 bins spanning min - 1e-10 .. max + 1e-10, interpolated within the bin where
the cumulative count reaches q * count) rather than `np.quantile`'s linear interpolation, which differs from
it by up to a bin. The mean is the float mean of the values in their own dtype (float32 stays float32), the
std sqrt(max(0, mean of squares - mean^2)); an episode of one frame gets numpy's std and every quantile equal
to the mean, as LeRobot's `_compute_basic_stats`.

- `numeric_stats`: a numeric feature, (T,) or (T, ..., D): statistics per last axis, shape (D,) ((1,) for a
  scalar), `count` T.
- `image_stats`: an image or video feature, (T, H, W, C) uint8 as the frames are stored: LeRobot's sample of
  the frames (`sample_indices`), each shrunk by striding when a side is 300 pixels or more
  (`auto_downsample_height_width`), statistics per channel over frames and pixels scaled to [0, 1], shape
  (C, 1, 1), `count` the number of frames sampled. One difference, on purpose: lerobot 0.4.4 squares the
  uint8 pixels for the std, which wraps around, so its own image std is wrong (fixed upstream,
  huggingface/lerobot#3697); ours is the true std.
- `aggregate`: one feature over episodes, LeRobot 0.4.4's `aggregate_feature_stats` (count-weighted means and
  quantiles, pooled variance, min of mins, max of maxes).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from workbench.interop.lerobot_format import DEFAULT_QUANTILES

NUM_QUANTILE_BINS = 5000  # RunningQuantileStats(num_quantile_bins=5000)


def q_name(q: float) -> str:
    """A quantile's key: 0.01 -> "q01" (LeRobot: f"q{int(q * 100):02d}")."""
    return f"q{int(q * 100):02d}"


def _histogram_quantile(cumsum: np.ndarray, edges: np.ndarray, target: float):
    """LeRobot's `_compute_single_quantile`: the bin where the cumulative count reaches `target`, interpolated."""
    idx = int(np.searchsorted(cumsum, target))
    if idx == 0:
        return edges[0]
    if idx >= len(cumsum):
        return edges[-1]
    before = cumsum[idx - 1]
    in_bin = cumsum[idx] - before
    if in_bin == 0:
        return edges[idx]
    return edges[idx] + (target - before) / in_bin * (edges[idx + 1] - edges[idx])


def _edges(lo, hi) -> np.ndarray:
    """The histogram's bin edges of one component (in the components' dtype, as LeRobot's `np.linspace`)."""
    return np.linspace(lo - 1e-10, hi + 1e-10, NUM_QUANTILE_BINS + 1)


def _quantiles(hists: list[np.ndarray], edges: list[np.ndarray], n: int) -> dict[str, np.ndarray]:
    cumsums = [np.cumsum(h) for h in hists]
    return {q_name(q): np.array([_histogram_quantile(c, e, q * n) for c, e in zip(cumsums, edges, strict=True)])
            for q in DEFAULT_QUANTILES}


def numeric_stats(values: np.ndarray) -> dict[str, np.ndarray]:
    """One episode's stats of a numeric feature, `values` (T,) or (T, ..., D) in the dtype LeRobot holds it in
    (float32 vectors, int64 counters, float64 timestamps; bools count as 0/1): per last axis, shape (D,), or
    (1,) for (T,)."""
    values = np.asarray(values)
    if values.dtype == np.bool_:
        values = values.astype(np.float32)
    flat = values.reshape(-1, 1) if values.ndim == 1 else values.reshape(-1, values.shape[-1])
    count = np.array([values.shape[0]])
    if values.shape[0] < 2:  # LeRobot's `_compute_basic_stats`
        stats = {"min": flat.min(0), "max": flat.max(0), "mean": flat.mean(0), "std": flat.std(0), "count": count}
        return {**stats, **{q_name(q): stats["mean"].copy() for q in DEFAULT_QUANTILES}}
    mean = np.mean(flat, axis=0)
    variance = np.mean(flat**2, axis=0) - mean**2
    lo, hi = np.min(flat, axis=0), np.max(flat, axis=0)
    edges = [_edges(lo[i], hi[i]) for i in range(flat.shape[1])]
    hists = [np.histogram(flat[:, i], bins=edges[i])[0].astype(np.float64) for i in range(flat.shape[1])]
    return {"min": lo, "max": hi, "mean": mean, "std": np.sqrt(np.maximum(0, variance)), "count": count,
            **_quantiles(hists, edges, flat.shape[0])}


def sample_indices(length: int) -> list[int]:
    """The frames LeRobot samples for an episode's image stats (`estimate_num_samples`, `sample_indices`)."""
    num = length if length < 100 else max(100, min(int(length**0.75), 10_000))
    return np.round(np.linspace(0, length - 1, num)).astype(int).tolist()


def _stride(height: int, width: int) -> int:
    """LeRobot's `auto_downsample_height_width`: the stride of an image of that size (1: kept whole)."""
    if max(width, height) < 300:
        return 1
    return int(width / 150) if width > height else int(height / 150)


def image_stats(frames: np.ndarray, scale: int = 1) -> dict[str, np.ndarray]:
    """One episode's stats of an image or video feature: per channel, scaled to [0, 1], shape (C, 1, 1); `count`
    the frames sampled.

    Args:
        frames: (T, H, W, C) uint8.
        scale: the frames are stored enlarged `scale` times, nearest-neighbour (the export's `video_scale`):
            the stats are those of the enlarged frames, which LeRobot would see, computed from the small ones.

    Computed from each channel's counts of the 256 levels, which gives LeRobot's histogram exactly (every
    pixel of a level falls in the same bin) without sorting millions of pixels; the mean and std in float64,
    what 0.4.4 computes for the mean (numpy's mean of uint8) and would for the std without the overflow."""
    frames = np.asarray(frames)
    if frames.dtype != np.uint8:
        raise ValueError(f"image stats take uint8 frames, got {frames.dtype}")
    picked = frames[sample_indices(len(frames))]
    n, height, width, channels = picked.shape
    stride = _stride(height * scale, width * scale)
    weight = scale * scale  # an enlarged frame has each pixel scale^2 times
    if stride > 1:  # the pixels LeRobot's stride keeps of the enlarged frame
        rows, cols = np.arange(0, height * scale, stride) // scale, np.arange(0, width * scale, stride) // scale
        picked = picked[:, rows][:, :, cols]
        weight = 1
    levels = np.arange(256, dtype=np.float64)
    out: dict[str, list] = {"min": [], "max": [], "mean": [], "std": []}
    hists, edges = [], []
    for c in range(channels):
        counts = np.bincount(np.ascontiguousarray(picked[..., c]).reshape(-1), minlength=256) * float(weight)
        total = counts.sum()
        present = np.flatnonzero(counts)
        mean = (levels * counts).sum() / total
        variance = (levels**2 * counts).sum() / total - mean**2
        edges.append(_edges(np.float64(present[0]), np.float64(present[-1])))
        bins = np.minimum(np.searchsorted(edges[-1], levels[present], side="right") - 1, NUM_QUANTILE_BINS - 1)
        hists.append(np.bincount(bins, weights=counts[present], minlength=NUM_QUANTILE_BINS))
        out["min"].append(present[0])
        out["max"].append(present[-1])
        out["mean"].append(mean)
        out["std"].append(np.sqrt(max(0.0, variance)))
    stats = {k: np.asarray(v, dtype=np.float64) for k, v in out.items()}
    stats.update(_quantiles(hists, edges, int(total)))
    stats = {k: v.reshape(channels, 1, 1) / 255.0 for k, v in stats.items()}
    stats["count"] = np.array([n])
    return stats


def aggregate(per_episode: Sequence[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """One feature's stats over several episodes: LeRobot 0.4.4's `aggregate_feature_stats`."""
    means = np.stack([s["mean"] for s in per_episode])
    variances = np.stack([s["std"] ** 2 for s in per_episode])
    counts = np.stack([np.asarray(s["count"]) for s in per_episode])
    total = counts.sum(axis=0)
    while counts.ndim < means.ndim:
        counts = np.expand_dims(counts, axis=-1)
    mean = (means * counts).sum(axis=0) / total
    variance = ((variances + (means - mean) ** 2) * counts).sum(axis=0) / total
    out = {"min": np.min(np.stack([s["min"] for s in per_episode]), axis=0),
           "max": np.max(np.stack([s["max"] for s in per_episode]), axis=0),
           "mean": mean, "std": np.sqrt(variance), "count": total}
    for q in DEFAULT_QUANTILES:
        out[q_name(q)] = (np.stack([s[q_name(q)] for s in per_episode]) * counts).sum(axis=0) / total
    return out


def to_json(stats: dict[str, np.ndarray]) -> dict[str, list]:
    """Stats as JSON lists (meta/stats.json, the `stats/...` columns of the episodes parquet)."""
    return {k: np.asarray(v).tolist() for k, v in stats.items()}


__all__ = ["NUM_QUANTILE_BINS", "aggregate", "image_stats", "numeric_stats", "q_name", "sample_indices", "to_json"]
