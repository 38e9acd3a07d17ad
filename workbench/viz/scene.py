"""The images `workbench scene` writes: the Kinect's RGB and depth, its raw arrays, and the overview."""

from __future__ import annotations

from pathlib import Path

import imageio.v3 as iio
import numpy as np

from workbench.viz.images import colorize_depth


def save_scene_images(cell, out_dir: Path) -> list[Path]:
    """Write rgb.png, depth.png, rgbd.npz and overview.png for the cell's current state."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rgb, depth = cell.camera.capture()
    paths = [out_dir / "rgb.png", out_dir / "depth.png", out_dir / "rgbd.npz", out_dir / "overview.png"]
    iio.imwrite(paths[0], rgb)
    iio.imwrite(paths[1], colorize_depth(depth))
    np.savez_compressed(paths[2], rgb=rgb, depth=depth, crop_origin=np.array(cell.camera.crop_origin),
                        config=cell.config.to_json())
    iio.imwrite(paths[3], cell.overview_image())
    return paths
