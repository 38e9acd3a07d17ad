"""Pictures of the cell: a third-person overview and the images `scene` writes."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from workbench.sim.quiet import quiet_c_output

OVERVIEW_EYE = (1.25, 0.75, 0.85)
OVERVIEW_TARGET = (0.35, -0.25, 0.05)


def overview_image(client, width: int = 640, height: int = 480) -> np.ndarray:
    """A third-person view of the whole cell (both arms, table, bowl), (H,W,3) uint8."""
    view = client.computeViewMatrix(OVERVIEW_EYE, OVERVIEW_TARGET, (0, 0, 1))
    proj = client.computeProjectionMatrixFOV(50, width / height, 0.05, 6.0)
    with quiet_c_output():  # a loaded EGL plugin prints its GL vendor ("ven = ...") even on this render
        _, _, rgba, _, _ = client.getCameraImage(width, height, view, proj, renderer=client.ER_TINY_RENDERER,
                                                 flags=client.ER_NO_SEGMENTATION_MASK, shadow=1,
                                                 lightDirection=(0.4, 0.6, 1.0))
    return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[..., :3].copy()


def save_scene_images(cell, out_dir: Path) -> list[Path]:
    """Write rgb.png, depth.png, rgbd.npz and overview.png for the cell's current state."""
    import imageio.v3 as iio

    from workbench.viz.images import colorize_depth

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
