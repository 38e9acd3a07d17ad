"""The planner's eyes: find the bowl in the Kinect's 130x130 RGB-D crop, with no help from the simulator.

    rgb, depth = cell.camera.capture()
    est = locate_bowl(rgb, depth, cell.camera)      # est.xy (m), est.bowl ("yellow" | "green"), ...

The pipeline:

1. Colour segmentation in HSV: a bowl is a hue band with a high saturation. Shading scales value but
   keeps hue and saturation, so the rule holds in the shaded inner wall as on the lit rim; the barley
   (hue 42 deg, saturation 0.40), the table (30 deg, 0.46), the grey arm and steel spoon (< 0.1) and
   the blue arm links (216 deg) all fall outside both bands. Connected components drop stray
   pixels; the pieces of a bowl cut by an arm across it are kept together.
2. Rim edge: the bowl's walls flare outward, so from above its outer silhouette is the rim. An edge
   pixel is a bowl pixel whose 4-neighbour is outside the bowl's silhouette (not a hole in it, where
   the barley is) and at least `rim_step` farther from the camera: the table around the bowl. An arm
   or spoon in front of the rim is nearer, so the rim it hides yields no edge pixels at all.
3. Depth back-projection: the rim height is the median height of the edge pixels back-projected
   through the intrinsics and the inverse view; each edge pixel's ray is then cut with that plane,
   which is far less noisy than the Kinect's depth of one pixel (7 mm steps at 1.6 m).
4. A RANSAC circle fit in the rim plane, refined by geometric least squares on its inliers.

Pixel convention: `deproject` takes the continuous crop coordinates that `KinectCamera.crop_pixel`
returns. Where a pixel (column c, row r) samples the scene depends on the renderer, measured against
bowls across the grid: EGL at OpenGL's (c + 0.5, r + 0.5); TinyRenderer at (c, r + 1), half a pixel
left and down of it (`PIXEL_SAMPLE`). Ignoring that would bias every estimate by 1.8 mm.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from workbench.errors import UserError
from workbench.sim.camera import KINECT_HEIGHT, KINECT_WIDTH

# Continuous crop coordinates (u, v) sampled by pixel (c, r) = (c, r) + offset, per renderer (0.02 px std).
PIXEL_SAMPLE: dict[str, tuple[float, float]] = {"egl": (0.5, 0.5), "tiny": (0.0, 1.0)}


class PerceptionError(ValueError):
    """The image does not show what was asked for (no bowl, or too little of its rim)."""


@dataclass(frozen=True)
class ColourRule:
    """One bowl colour in HSV: hue in degrees [lo, hi], saturation and value in 0-1."""

    hue_deg: tuple[float, float]
    min_saturation: float
    min_value: float = 0.12

    def __post_init__(self):
        lo, hi = self.hue_deg
        if not 0.0 <= lo < hi <= 360.0:
            raise UserError(f"hue_deg {self.hue_deg} must satisfy 0 <= lo < hi <= 360 (degrees)")
        if not (0.0 <= self.min_saturation <= 1.0 and 0.0 <= self.min_value <= 1.0):
            raise UserError("min_saturation and min_value are fractions in [0, 1]")


# Rendered bowls: yellow hue 48 deg, saturation 0.90; green 127 deg, 0.68 (asset_builder.BOWLS).
BOWL_COLOURS: dict[str, ColourRule] = {
    "yellow": ColourRule(hue_deg=(38.0, 62.0), min_saturation=0.65),
    "green": ColourRule(hue_deg=(95.0, 160.0), min_saturation=0.45),
}


@dataclass(frozen=True)
class PerceptionConfig:
    """Thresholds of `locate_bowl`.

    Args:
        colours: bowl name -> colour rule.
        min_pixels: fewest bowl pixels that count as a bowl.
        rim_step: least depth step (m) from the rim down to the table beside it; bowls stand >= 5 cm.
        min_edge_points: fewest rim edge pixels to fit a circle to.
        radius_range: plausible rim radii (m).
        inlier_tol: RANSAC inlier distance from the circle (m); one pixel is 2.6 mm at the rim.
        iterations: RANSAC samples (three points each).
        seed: RANSAC's generator: the same image always gives the same estimate.
    """

    colours: dict[str, ColourRule] = field(default_factory=lambda: dict(BOWL_COLOURS))
    min_pixels: int = 40
    rim_step: float = 0.025
    min_edge_points: int = 12
    radius_range: tuple[float, float] = (0.02, 0.15)
    inlier_tol: float = 0.003
    iterations: int = 256
    seed: int = 0

    def __post_init__(self):
        if not self.colours:
            raise UserError("colours is empty: give at least one bowl colour rule")
        if self.min_pixels < 1 or self.min_edge_points < 3 or self.iterations < 1:
            raise UserError("min_pixels >= 1, min_edge_points >= 3 and iterations >= 1 are required")
        if not 0.0 < self.radius_range[0] < self.radius_range[1]:
            raise UserError(f"radius_range {self.radius_range} must be 0 < lo < hi (metres)")
        if self.rim_step <= 0 or self.inlier_tol <= 0:
            raise UserError("rim_step and inlier_tol are positive distances in metres")


@dataclass(frozen=True)
class BowlEstimate:
    """Where the bowl is, seen from the Kinect.

    Attributes:
        xy: rim centre in the world frame (m).
        bowl: the detected colour name ("yellow" or "green").
        rim_z: rim height above the table (m).
        radius: outer rim radius (m): the fitted circle through the edge pixels plus half a pixel.
        pixels: bowl pixels segmented in the crop.
        edge_points: rim edge pixels found; `inliers` of them lie on the fitted circle.
        inliers: edge pixels within `inlier_tol` of the circle.
        residual: RMS distance of the inliers from the circle (m).
        coverage: fraction of the circle's circumference (in 10-degree sectors) with an inlier: 1 for a
            fully visible rim, lower where an arm or the crop's border hides it.
    """

    xy: tuple[float, float]
    bowl: str
    rim_z: float
    radius: float
    pixels: int
    edge_points: int
    inliers: int
    residual: float
    coverage: float


# --- geometry ------------------------------------------------------------------------------------
def _rays(camera, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Camera centre (3,) and per-pixel directions (N,3) scaled so that `centre + depth * dir` is the
    world point at z-depth `depth` (m) along the optical axis."""
    cam_to_world = np.linalg.inv(np.array(camera.view, dtype=np.float64).reshape(4, 4).T)
    u0, v0 = camera.crop_origin
    cfg = camera.config
    x = (np.asarray(u, dtype=np.float64) + u0 - KINECT_WIDTH / 2) / cfg.fx
    y = -(np.asarray(v, dtype=np.float64) + v0 - KINECT_HEIGHT / 2) / cfg.fy
    local = np.stack([x, y, -np.ones_like(x)], axis=-1)  # OpenGL camera: looks along its -z
    return cam_to_world[:3, 3], local @ cam_to_world[:3, :3].T


def _sample_offset(camera) -> tuple[float, float]:
    return PIXEL_SAMPLE.get(getattr(camera, "renderer", "egl"), (0.5, 0.5))


def deproject(camera, u: np.ndarray, v: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """World points (N,3) (m) of crop points at continuous crop coordinates u, v (N,) (px, u right, v down;
    pixel (c, r) of a captured image samples (c, r) + `PIXEL_SAMPLE[camera.renderer]`) with z-depths
    `depth` (N,) (m) along the optical axis, as `camera.capture` gives them.

    Inverts `camera.crop_pixel`: the Kinect intrinsics (fx, fy, principal point at the 640x480 image
    centre), the crop's offset and the inverse of the view matrix.
    """
    centre, dirs = _rays(camera, np.ravel(u), np.ravel(v))
    return centre + np.ravel(np.asarray(depth, dtype=np.float64))[:, None] * dirs


def _rgb_to_hsv(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hue (degrees), saturation and value (0-1) of a uint8 (H,W,3) image."""
    x = rgb.astype(np.float32) / 255.0
    r, g, b = x[..., 0], x[..., 1], x[..., 2]
    vmax, vmin = x.max(axis=-1), x.min(axis=-1)
    chroma = vmax - vmin
    safe = np.where(chroma > 0, chroma, 1.0)
    hue = np.where(vmax == r, (g - b) / safe % 6.0, np.where(vmax == g, (b - r) / safe + 2.0, (r - g) / safe + 4.0))
    hue = np.where(chroma > 0, hue * 60.0, 0.0)
    sat = np.where(vmax > 0, chroma / np.where(vmax > 0, vmax, 1.0), 0.0)
    return hue, sat, vmax


def colour_mask(image: np.ndarray | tuple[np.ndarray, np.ndarray, np.ndarray], rule: ColourRule) -> np.ndarray:
    """Boolean (H,W) mask of the pixels that satisfy `rule`, from an (H,W,3) uint8 RGB image or its
    (hue, saturation, value) planes."""
    hue, sat, val = _rgb_to_hsv(image) if isinstance(image, np.ndarray) else image
    lo, hi = rule.hue_deg
    return (hue >= lo) & (hue <= hi) & (sat >= rule.min_saturation) & (val >= rule.min_value)


def _bbox(mask: np.ndarray, pad: int = 0) -> tuple[slice, slice]:
    """The smallest window holding every True pixel of a non-empty mask, grown by `pad` (clipped)."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    return (slice(max(rows[0] - pad, 0), rows[-1] + 1 + pad), slice(max(cols[0] - pad, 0), cols[-1] + 1 + pad))


def _components(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """4-connected components: labels (H,W) (-1 off the mask, else 0..K-1) and sizes (K,)."""
    out = np.full(mask.shape, -1, dtype=np.int64)
    if not mask.any():
        return out, np.zeros(0, dtype=np.int64)
    window = _bbox(mask)
    sub = mask[window]
    h, w = sub.shape
    big = h * w
    lab = np.where(sub, np.arange(big).reshape(h, w), big)
    while True:
        m = lab.copy()
        np.minimum(m[1:], lab[:-1], out=m[1:])
        np.minimum(m[:-1], lab[1:], out=m[:-1])
        np.minimum(m[:, 1:], lab[:, :-1], out=m[:, 1:])
        np.minimum(m[:, :-1], lab[:, 1:], out=m[:, :-1])
        m = np.where(sub, m, big)
        m = np.append(m.ravel(), big)[m]  # pointer jumping: take the label of the pixel my label names
        if np.array_equal(m, lab):
            break
        lab = m
    _, labels = np.unique(lab[sub], return_inverse=True)
    out[window][sub] = labels
    return out, np.bincount(labels)


def _bowl_pixels(mask: np.ndarray) -> np.ndarray:
    """The largest blob and every blob at least a tenth of its size (an arm across a bowl cuts it)."""
    labels, sizes = _components(mask)
    if len(sizes) == 0:
        return np.zeros_like(mask)
    keep = np.flatnonzero(sizes >= 0.1 * sizes.max())
    return np.isin(labels, keep)


def _rim_edge(bowl: np.ndarray, depth: np.ndarray, rim_step: float) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns of bowl pixels next to the table: a 4-neighbour outside the silhouette that is
    at least `rim_step` (m) farther from the camera."""
    # Off the bowl's window (grown by a pixel) everything is outside; inside it, what touches its frame.
    window = _bbox(bowl, pad=1)
    labels, _ = _components(~bowl[window])
    frame = np.unique(np.r_[labels[0], labels[-1], labels[:, 0], labels[:, -1]])
    outside = np.ones_like(bowl)
    outside[window] = np.isin(labels, frame[frame >= 0])
    table = outside & (depth > 0)
    edge = np.zeros_like(bowl)
    reading = bowl & (depth > 0)
    for axis in (0, 1):
        for step in (1, -1):
            nb_table = np.roll(table, -step, axis=axis)
            nb_depth = np.roll(depth, -step, axis=axis)
            hit = reading & nb_table & (nb_depth - depth >= rim_step)
            sl = [slice(None), slice(None)]
            sl[axis] = slice(-1, None) if step == 1 else slice(0, 1)  # np.roll wraps: no neighbour there
            hit[tuple(sl)] = False
            edge |= hit
    return np.nonzero(edge)


def _circumcircles(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centres (K,2) and radii (K,) of the circles through point triples p (K,3,2); nan if collinear."""
    a, b, c = p[:, 0], p[:, 1], p[:, 2]
    d = 2.0 * (a[:, 0] * (b[:, 1] - c[:, 1]) + b[:, 0] * (c[:, 1] - a[:, 1]) + c[:, 0] * (a[:, 1] - b[:, 1]))
    sa, sb, sc = (a**2).sum(1), (b**2).sum(1), (c**2).sum(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ux = (sa * (b[:, 1] - c[:, 1]) + sb * (c[:, 1] - a[:, 1]) + sc * (a[:, 1] - b[:, 1])) / d
        uy = (sa * (c[:, 0] - b[:, 0]) + sb * (a[:, 0] - c[:, 0]) + sc * (b[:, 0] - a[:, 0])) / d
    centres = np.c_[ux, uy]
    return centres, np.hypot(*(a - centres).T)


def fit_circle(xy: np.ndarray, tol: float, radius_range: tuple[float, float], iterations: int = 256,
               seed: int = 0) -> tuple[np.ndarray, float, np.ndarray]:
    """Robust circle through points xy (N,2) (m): RANSAC on point triples, then Gauss-Newton on the
    inliers. Returns centre (2,), radius and the inlier mask (N,). Raises PerceptionError if no circle
    with a radius in `radius_range` fits."""
    idx = np.random.default_rng(seed).integers(0, len(xy), size=(iterations, 3))  # repeats are collinear: nan
    centres, radii = _circumcircles(xy[idx])
    ok = np.isfinite(radii) & (radii >= radius_range[0]) & (radii <= radius_range[1])
    if not ok.any():
        raise PerceptionError(f"no circle of radius {radius_range[0]}-{radius_range[1]} m fits the rim edge")
    centres, radii = centres[ok], radii[ok]
    dist = np.hypot(xy[None, :, 0] - centres[:, None, 0], xy[None, :, 1] - centres[:, None, 1])
    best = int(np.argmax((np.abs(dist - radii[:, None]) < tol).sum(axis=1)))
    centre, radius = centres[best], float(radii[best])
    for _ in range(3):  # re-select inliers around the refined circle
        inliers = np.abs(np.hypot(*(xy - centre).T) - radius) < tol
        if inliers.sum() < 3:
            break
        pts = xy[inliers]
        for _ in range(10):  # Gauss-Newton on the geometric distance
            diff = pts - centre
            rho = np.maximum(np.hypot(*diff.T), 1e-9)
            jac = np.c_[-diff / rho[:, None], -np.ones(len(pts))]
            step = np.linalg.lstsq(jac, -(rho - radius), rcond=None)[0]
            centre, radius = centre + step[:2], radius + float(step[2])
            if np.abs(step).max() < 1e-7:
                break
    return centre, radius, np.abs(np.hypot(*(xy - centre).T) - radius) < tol


# --- the detector --------------------------------------------------------------------------------
def _segment(rgb: np.ndarray, config: PerceptionConfig, bowl: str | None) -> tuple[str, np.ndarray]:
    """The bowl's colour name and pixel mask; PerceptionError if no colour has `min_pixels`."""
    if bowl is not None and bowl not in config.colours:
        raise UserError(f"unknown bowl {bowl!r}: choose one of {', '.join(config.colours)} or None")
    names = [bowl] if bowl is not None else list(config.colours)
    hsv = _rgb_to_hsv(rgb)
    masks = {n: _bowl_pixels(colour_mask(hsv, config.colours[n])) for n in names}
    name = max(names, key=lambda n: int(masks[n].sum()))
    size = int(masks[name].sum())
    if size < config.min_pixels:
        raise PerceptionError(f"no {' or '.join(names)} bowl in the Kinect crop (largest blob {size} px, "
                              f"{config.min_pixels} needed)")
    return name, masks[name]


def _rim_points(depth: np.ndarray, mask: np.ndarray, camera, config: PerceptionConfig):
    """Edge pixel (rows, cols), their xy (N,2) in the rim plane and the rim height (m)."""
    rows, cols = _rim_edge(mask, depth, config.rim_step)
    if len(rows) < config.min_edge_points:
        raise PerceptionError(f"the bowl is visible ({int(mask.sum())} px) but only {len(rows)} pixels of its "
                              f"rim edge are ({config.min_edge_points} needed): is the rim hidden?")
    du, dv = _sample_offset(camera)
    u, v = cols + du, rows + dv
    rim_z = float(np.median(deproject(camera, u, v, depth[rows, cols])[:, 2]))
    centre, dirs = _rays(camera, u, v)
    on_plane = centre + ((rim_z - centre[2]) / dirs[:, 2])[:, None] * dirs
    return rows, cols, on_plane[:, :2], rim_z


def locate_bowl(rgb: np.ndarray, depth: np.ndarray, camera, bowl: str | None = None,
                config: PerceptionConfig = PerceptionConfig()) -> BowlEstimate:
    """Find the bowl in one Kinect crop.

    Args:
        rgb: (130,130,3) uint8 crop, as `KinectCamera.capture` returns it.
        depth: (130,130) float32 z-depth (m), 0 where the Kinect has no reading.
        camera: the `KinectCamera` that took them (its view matrix, intrinsics and crop origin).
        bowl: look only for this colour ("yellow" or "green"); None takes the larger of the two.
        config: thresholds.

    Returns:
        The rim circle in the world frame (see `BowlEstimate`).

    Raises:
        PerceptionError: no bowl in the crop, too little of its rim visible, or no circle fits.
    """
    return _locate(rgb, depth, camera, bowl, config)[0]


def _locate(rgb: np.ndarray, depth: np.ndarray, camera, bowl: str | None, config: PerceptionConfig):
    """`locate_bowl`, also returning the mask, the edge pixels (rows, cols) and their inlier flags."""
    if rgb.ndim != 3 or rgb.shape[:2] != depth.shape:
        raise ValueError(f"rgb {rgb.shape} and depth {depth.shape} must be (H,W,3) and (H,W) of one frame")
    name, mask = _segment(rgb, config, bowl)
    rows, cols, xy, rim_z = _rim_points(depth, mask, camera, config)
    centre, radius, inliers = fit_circle(xy, config.inlier_tol, config.radius_range, config.iterations, config.seed)
    resid = np.hypot(*(xy[inliers] - centre).T) - radius
    angles = np.arctan2(*(xy[inliers] - centre).T[::-1])
    sectors = np.unique(((angles + np.pi) / (2 * np.pi) * 36).astype(int) % 36)
    # Edge pixel centres lie half a pixel, on average, inside the silhouette: add it back to the radius.
    half_pixel = 0.5 * float(np.median(depth[rows, cols])) / camera.config.fx
    est = BowlEstimate(xy=(float(centre[0]), float(centre[1])), bowl=name, rim_z=rim_z, radius=radius + half_pixel,
                       pixels=int(mask.sum()), edge_points=len(xy), inliers=int(inliers.sum()),
                       residual=float(np.sqrt(np.mean(resid**2))), coverage=len(sectors) / 36)
    return est, mask, rows, cols, inliers


def perception_error(estimate: BowlEstimate, cell) -> float:
    """Distance (m) from the estimated bowl centre to the simulator's ground truth (for reporting only)."""
    return float(np.hypot(estimate.xy[0] - cell.bowl_xy[0], estimate.xy[1] - cell.bowl_xy[1]))


def save_perception_figure(rgb: np.ndarray, depth: np.ndarray, estimate: BowlEstimate, camera,
                           path: str | Path, config: PerceptionConfig = PerceptionConfig()) -> Path:
    """Write a PNG: the crop with the bowl mask, the rim edge pixels (inliers and outliers) and the fitted
    circle and centre; beside it the depth image with the same circle. Returns the path."""
    from matplotlib.figure import Figure

    _, mask, rows, cols, inl = _locate(rgb, depth, camera, estimate.bowl, config)
    a = np.linspace(0, 2 * np.pi, 181)
    ring = np.c_[estimate.xy[0] + estimate.radius * np.cos(a), estimate.xy[1] + estimate.radius * np.sin(a),
                 np.full_like(a, estimate.rim_z)]
    offset = np.array(_sample_offset(camera))  # imshow draws pixel c centred at c
    ring_uv = camera.crop_pixel(ring) - offset
    centre_uv = camera.crop_pixel(np.array([[*estimate.xy, estimate.rim_z]]))[0] - offset
    overlay = rgb.astype(np.float32) / 255.0
    overlay[mask] = 0.5 * overlay[mask] + 0.5 * np.array([1.0, 0.0, 1.0])
    fig = Figure(figsize=(9, 4.6), dpi=110)
    for ax, img, title in ((fig.add_subplot(1, 2, 1), overlay, f"{estimate.bowl} bowl mask ({estimate.pixels} px)"),
                           (fig.add_subplot(1, 2, 2), np.where(depth > 0, depth, np.nan), "Kinect depth (m)")):
        im = ax.imshow(img, cmap="viridis")
        ax.plot(ring_uv[:, 0], ring_uv[:, 1], "c-", lw=1.2, label=f"rim r = {estimate.radius * 100:.1f} cm")
        ax.plot(*centre_uv, "c+", ms=12, mew=2, label=f"centre ({estimate.xy[0]:.3f}, {estimate.xy[1]:.3f}) m")
        ax.set_title(title, fontsize=9)
        ax.set_xlim(-0.5, rgb.shape[1] - 0.5)
        ax.set_ylim(rgb.shape[0] - 0.5, -0.5)
    ax0 = fig.axes[0]
    ax0.plot(cols[inl], rows[inl], "w.", ms=2.5, label=f"rim edge inliers ({int(inl.sum())})")
    ax0.plot(cols[~inl], rows[~inl], "r.", ms=3, label=f"outliers ({int((~inl).sum())})")
    ax0.legend(loc="lower right", fontsize=6.5, framealpha=0.7)
    fig.colorbar(im, ax=fig.axes[1], fraction=0.046)
    fig.suptitle(f"rim z {estimate.rim_z * 100:.1f} cm, residual {estimate.residual * 1000:.1f} mm, "
                 f"coverage {estimate.coverage:.0%}", fontsize=9)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path
