"""Image helpers for figures and videos: colour-mapped depth, nearest-neighbour enlargement."""

from __future__ import annotations

import numpy as np


def colorize_depth(depth: np.ndarray, lo: float | None = None, hi: float | None = None) -> np.ndarray:
    """Depth (H,W) metres -> (H,W,3) uint8 with matplotlib's 'viridis' (near = bright); 0 = black."""
    from matplotlib import colormaps

    valid = depth > 0
    if not valid.any():
        return np.zeros((*depth.shape, 3), dtype=np.uint8)
    # Robust range: a spoon close to the camera should not flatten the contrast of the bowl.
    lo = float(np.percentile(depth[valid], 1)) if lo is None else lo
    hi = float(np.percentile(depth[valid], 99.5)) if hi is None else hi
    norm = np.clip((hi - depth) / max(hi - lo, 1e-6), 0.0, 1.0)
    rgb = (colormaps["viridis"](norm)[..., :3] * 255).astype(np.uint8)
    rgb[~valid] = 0
    return rgb


def upscale(image: np.ndarray, factor: int) -> np.ndarray:
    """Nearest-neighbour enlargement, so 130x130 crops are readable in figures."""
    return np.repeat(np.repeat(image, factor, axis=0), factor, axis=1)
