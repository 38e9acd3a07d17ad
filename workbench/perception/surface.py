"""The barley's surface as the Kinect sees it: what the planner plans its dip against.

(`workbench.planning.scoop.true_barley_surface_z` reads the same height from the simulator's grain
positions; it exists for datasets and tests, where the truth is available.)
"""

from __future__ import annotations

import numpy as np

from workbench.perception.bowl import PIXEL_SAMPLE, deproject

# Barley heaps no higher than a grain above the rim: a point higher than this over the bowl is the arm or the
# spoon (a hybrid's planner perceives with the spoon still over the bowl, after the learned scoop).
ABOVE_RIM_M = 0.01


def barley_surface_from_depth(depth: np.ndarray, camera, estimate, inner: float = 0.6) -> float | None:
    """Median height (m) of the depth points inside the inner `inner` fraction of the perceived bowl and no higher
    than `ABOVE_RIM_M` over its rim: the barley's surface as the Kinect sees it (None when nothing valid is there).
    """
    v, u = np.nonzero(depth > 0)
    du, dv = PIXEL_SAMPLE[camera.renderer]  # where the renderer samples inside a pixel
    points = deproject(camera, u + du, v + dv, depth[v, u])
    r = np.hypot(points[:, 0] - estimate.xy[0], points[:, 1] - estimate.xy[1])
    inside = points[(r < inner * estimate.radius) & (points[:, 2] <= estimate.rim_z + ABOVE_RIM_M)]
    return float(np.median(inside[:, 2])) if len(inside) else None
