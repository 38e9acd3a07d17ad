"""The cell seen from outside: a third-person overview (`workbench.viz.scene` writes it with the Kinect's images)."""

from __future__ import annotations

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
