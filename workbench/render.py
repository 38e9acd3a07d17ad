"""Pictures of the cell: colour-mapped depth, a third-person overview, the images `scene` writes."""

from __future__ import annotations

from pathlib import Path

import numpy as np

OVERVIEW_EYE = (1.25, 0.75, 0.85)
OVERVIEW_TARGET = (0.35, -0.25, 0.05)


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


def overview_image(client, width: int = 640, height: int = 480) -> np.ndarray:
    """A third-person view of the whole cell (both arms, table, bowl), (H,W,3) uint8."""
    view = client.computeViewMatrix(OVERVIEW_EYE, OVERVIEW_TARGET, (0, 0, 1))
    proj = client.computeProjectionMatrixFOV(50, width / height, 0.05, 6.0)
    _, _, rgba, _, _ = client.getCameraImage(width, height, view, proj, renderer=client.ER_TINY_RENDERER,
                                             flags=client.ER_NO_SEGMENTATION_MASK, shadow=1,
                                             lightDirection=(0.4, 0.6, 1.0))
    return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[..., :3].copy()


def upscale(image: np.ndarray, factor: int) -> np.ndarray:
    """Nearest-neighbour enlargement, so 130x130 crops are readable in figures."""
    return np.repeat(np.repeat(image, factor, axis=0), factor, axis=1)


def save_scene_images(cell, out_dir: Path) -> list[Path]:
    """Write rgb.png, depth.png, rgbd.npz and overview.png for the cell's current state."""
    import imageio.v3 as iio

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rgb, depth = cell.camera.capture()
    paths = [out_dir / "rgb.png", out_dir / "depth.png", out_dir / "rgbd.npz", out_dir / "overview.png"]
    iio.imwrite(paths[0], rgb)
    iio.imwrite(paths[1], colorize_depth(depth))
    np.savez_compressed(paths[2], rgb=rgb, depth=depth, crop_origin=np.array(cell.camera.crop_origin),
                        config=cell.config.to_json())
    iio.imwrite(paths[3], overview_image(cell.client))
    return paths
