"""A Kinect-v1-like RGB-D camera that renders only the paper's 130x130 crop window.

Intrinsics: 640x480 with a 57 x 43 degree field of view (fx = 320 / tan(28.5 deg) = 589.4 px,
fy = 240 / tan(21.5 deg) = 609.4 px, principal point at the image centre). The crop is a fixed
130x130 window of that image around the workspace (as in the paper); rendering it through an
off-axis projection draws 130x130 pixels instead of 640x480 and gives the same pixels (tested).

Depth is the Kinect's: metric z-depth through a structured-light disparity model,
disparity = f b / z with f = 580 px and baseline b = 7.5 cm, Gaussian disparity noise
(sigma 0.065 px, i.e. 1.5 mm at 1 m) and quantisation to 1/8 px, so the error and the step between
depth levels grow with z squared (about 7 mm steps at 1.6 m). Readings outside 0.8-4.0 m are 0.

With TinyRenderer the crop is drawn in two layers (`KinectCamera.layered`, the default): the bodies
that never move (the table and the bowl: `set_layers`) once per cell into a cached background, and
every capture only the moving bodies (arms, grains), composited per pixel by depth (the nearer
wins). TinyRenderer pays per covered pixel and per triangle; the table covers the whole crop, so the
background costs ~3-4 ms once instead of every frame. A body hidden for a pass (alpha 0) is skipped by
TinyRenderer, colour and depth. The images equal the single pass (`layered = False`: every body,
every capture) up to depth ties: tests/workbench/sim/test_camera_layers.py. EGL and a cell in
PyBullet's window (`ScoopCell(gui=True)`, where a hidden body could flicker) keep the single pass.
"""

from __future__ import annotations

import contextlib
import math
import os
import pkgutil
from dataclasses import dataclass

import numpy as np

from learners.episodes.spec import CROP_SIZE  # the crop is the episode format's image size: one home
from workbench.errors import UserError
from workbench.sim.layout import GRID_X, GRID_Y, WORKSPACE_CENTER_XY
from workbench.sim.quiet import import_pybullet, quiet_c_output

KINECT_WIDTH, KINECT_HEIGHT = 640, 480
KINECT_HFOV_DEG, KINECT_VFOV_DEG = 57.0, 43.0

_DISPARITY_F_PX = 580.0
_BASELINE_M = 0.075
_DISPARITY_SIGMA_PX = 0.065
_DISPARITY_STEP_PX = 1.0 / 8.0
_MIN_RANGE_M, _MAX_RANGE_M = 0.8, 4.0


@dataclass(frozen=True)
class KinectConfig:
    """Pose and crop of the camera. Defaults: 1.6 m above the table, behind-above the workspace."""

    eye: tuple[float, float, float] = (0.40, 0.0, 1.60)
    target: tuple[float, float, float] = (*WORKSPACE_CENTER_XY, 0.0)
    up: tuple[float, float, float] = (1.0, 0.0, 0.0)  # image top points away from the robot
    near: float = 0.3
    far: float = 4.5
    crop: int = CROP_SIZE
    depth_noise: bool = True

    @property
    def fx(self) -> float:
        return (KINECT_WIDTH / 2) / math.tan(math.radians(KINECT_HFOV_DEG / 2))

    @property
    def fy(self) -> float:
        return (KINECT_HEIGHT / 2) / math.tan(math.radians(KINECT_VFOV_DEG / 2))


@dataclass(frozen=True)
class CameraCalibration:
    """What perception and a policy need of the Kinect, and nothing live: intrinsics (`config.fx`,
    `config.fy`, principal point at the image centre), pose (`view`), the crop window and the renderer
    (whose pixel-sampling convention perception corrects for). Equal for every cell built with the same
    `KinectConfig` and renderer, so one calibration serves a policy across cells.

    Attributes:
        config: the camera's pose, clipping planes and crop size.
        renderer: "egl" or "tiny" (resolved, never "auto").
        view: the OpenGL view matrix, 16 floats, column-major (PyBullet's layout).
        crop_origin: (u0, v0), the crop window's top-left pixel in the 640x480 image.
    """

    config: KinectConfig
    renderer: str
    view: tuple[float, ...]
    crop_origin: tuple[int, int]

    @classmethod
    def build(cls, config: KinectConfig = KinectConfig(), renderer: str = "auto") -> CameraCalibration:
        """The calibration of a camera with `config` drawn by `renderer` ("auto" resolves as the cell does)."""
        pybullet = import_pybullet()  # computeViewMatrix is pure arithmetic: no physics server is needed

        if renderer == "auto":
            renderer = default_renderer()
        view = tuple(float(v) for v in pybullet.computeViewMatrix(config.eye, config.target, config.up))
        u, v = _project(view, config, np.array([[x, y, 0.0] for x in GRID_X for y in GRID_Y])).mean(axis=0)
        half = config.crop // 2  # the crop is centred on the image of the bowl workspace
        u0 = int(np.clip(round(u) - half, 0, KINECT_WIDTH - config.crop))
        v0 = int(np.clip(round(v) - half, 0, KINECT_HEIGHT - config.crop))
        return cls(config=config, renderer=renderer, view=view, crop_origin=(u0, v0))

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel coordinates (u right, v down) in the full 640x480 image of world points (N,3), m."""
        return _project(self.view, self.config, points)

    def crop_pixel(self, points: np.ndarray) -> np.ndarray:
        """Pixel coordinates inside the crop of world points (N,3), m."""
        return self.project(points) - np.array(self.crop_origin)


def _project(view, config: KinectConfig, points: np.ndarray) -> np.ndarray:
    V = np.array(view).reshape(4, 4).T  # PyBullet gives column-major matrices
    pts = np.c_[np.atleast_2d(points), np.ones(len(np.atleast_2d(points)))] @ V.T
    z = -pts[:, 2]
    u = KINECT_WIDTH / 2 + config.fx * pts[:, 0] / z
    v = KINECT_HEIGHT / 2 - config.fy * pts[:, 1] / z
    return np.c_[u, v]


def load_egl(client) -> bool:
    """Load PyBullet's EGL renderer plugin into `client`; False where it is unavailable."""
    loader = pkgutil.get_loader("eglRenderer")
    if loader is None:
        return False
    try:
        with quiet_c_output():
            return client.loadPlugin(loader.get_filename(), "_eglRendererPlugin") >= 0
    except Exception:  # noqa: BLE001 - any failure means "no EGL here"; TinyRenderer is the fallback
        return False


def default_renderer() -> str:
    """EGL where a GPU drives it; TinyRenderer on the CPU, where it measured faster at 130x130
    (6-8 ms in one pass, 4-6 ms in two layers, against 13-30 ms for EGL on Mesa llvmpipe:
    benchmarks/bench_cell.py)."""
    return "egl" if os.path.exists("/dev/nvidia0") else "tiny"


class KinectCamera:
    """Renders the RGB-D crop of one world.

    Args:
        client: the world's BulletClient.
        config: pose and crop.
        seed: seeds the depth noise; the same seed and capture sequence give identical images.
        renderer: "egl" (PyBullet's EGL plugin, CPU Mesa or GPU), "tiny" (TinyRenderer), or "auto"
            (see `default_renderer`).
        layered: with TinyRenderer, draw the static bodies named by `set_layers` once into a cached
            background and only the moving ones each capture (see the module's docstring).

    Attributes:
        calibration: the frozen `CameraCalibration` (what perception and policies get).
        layered: True while captures are drawn in two layers; set False for one pass over every body
            (the renderer before issue 14: the reference the layered images are tested against).
    """

    def __init__(self, client, config: KinectConfig = KinectConfig(), seed: int = 0, renderer: str = "auto",
                 layered: bool = True):
        if renderer not in ("auto", "egl", "tiny"):
            raise UserError(f"renderer {renderer!r} is unknown: use auto, egl or tiny")
        self.client = client
        self.config = config
        self.rng = np.random.default_rng(seed)
        if renderer == "auto":
            renderer = default_renderer()
        if renderer == "egl":
            has_egl = load_egl(client)
            if not has_egl:
                raise RuntimeError("PyBullet's EGL renderer plugin failed to load: use renderer 'tiny'")
        self.renderer = renderer
        self._flag = client.ER_BULLET_HARDWARE_OPENGL if renderer == "egl" else client.ER_TINY_RENDERER
        self.calibration = CameraCalibration.build(config, renderer)
        self.view = self.calibration.view
        self.crop_origin = self.calibration.crop_origin
        self.crop_projection = self._projection(*self.crop_origin, config.crop, config.crop)
        self.full_projection = self._projection(0, 0, KINECT_WIDTH, KINECT_HEIGHT)
        # Two-layer rendering (TinyRenderer only: EGL draws a body of alpha 0 as transparent, not absent).
        self.layered = layered and renderer == "tiny"
        self._static: list[tuple[int, list[tuple[int, int, tuple]]]] = []  # (body, [(link, shape, rgba)])
        self._moving: list[tuple[int, list[tuple[int, int, tuple]]]] = []
        self._background: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}  # (w, h, poses) -> (rgba, zbuf)

    # --- layers ----------------------------------------------------------------------------------
    def set_layers(self, static: list[int], moving: list[int]) -> None:
        """Name the bodies that never move (drawn once into the cached background) and those that do.

        A body in neither list is drawn in both passes: right for a body that stays put, a stale copy in
        the background for one that moves. The background is redrawn whenever a static body's pose changes.
        The bodies' colours are read here and restored after every pass: after recolouring a body
        (`changeVisualShape`), call this again.
        """
        self._static = [(b, _visuals(self.client, b)) for b in static]
        self._moving = [(b, _visuals(self.client, b)) for b in moving]
        self._background.clear()

    def _show(self, bodies, visible: bool) -> None:
        change = self.client.changeVisualShape
        for body, shapes in bodies:
            for link, shape, rgba in shapes:
                change(body, link, shapeIndex=shape, rgbaColor=rgba if visible else (*rgba[:3], 0.0))

    def _render(self, width: int, height: int, proj) -> tuple[np.ndarray, np.ndarray]:
        # The EGL plugin prints its GL vendor ("ven = ...") on its first renders; silencing costs ~10 us.
        with quiet_c_output() if self.renderer == "egl" else contextlib.nullcontext():
            _, _, rgba, zbuf, _ = self.client.getCameraImage(
                width, height, self.view, proj, renderer=self._flag, flags=self.client.ER_NO_SEGMENTATION_MASK,
                shadow=0, lightDirection=(0.3, 0.2, 1.0),
            )
        return (np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4),
                np.asarray(zbuf).reshape(height, width))  # float32 from PyBullet

    def _render_layered(self, width: int, height: int, proj) -> tuple[np.ndarray, np.ndarray]:
        poses = tuple(self.client.getBasePositionAndOrientation(b) for b, _ in self._static)
        key = (width, height, poses)
        if key not in self._background:
            self._background = {k: v for k, v in self._background.items() if k[2] == poses}
            self._show(self._moving, False)
            try:
                self._background[key] = self._render(width, height, proj)
            finally:
                self._show(self._moving, True)
        bg_rgba, bg_z = self._background[key]
        self._show(self._static, False)
        try:
            rgba, zbuf = self._render(width, height, proj)
        finally:
            self._show(self._static, True)
        behind = bg_z < zbuf  # the background is nearer there (nothing moving drawn: zbuf = 1)
        # One 32-bit word per RGBA pixel: a quarter of the work of selecting the channels one by one.
        rgba = np.where(behind, _words(bg_rgba), _words(rgba)).view(np.uint8).reshape(height, width, 4)
        return rgba, np.where(behind, bg_z, zbuf)

    # --- geometry --------------------------------------------------------------------------------
    def _projection(self, u0: int, v0: int, width: int, height: int) -> list[float]:
        """OpenGL frustum for pixel columns [u0, u0+width) and rows [v0, v0+height) of the Kinect image."""
        c, n = self.config, self.config.near
        cx, cy = KINECT_WIDTH / 2, KINECT_HEIGHT / 2
        left, right = (u0 - cx) / c.fx * n, (u0 + width - cx) / c.fx * n
        top, bottom = (cy - v0) / c.fy * n, (cy - v0 - height) / c.fy * n
        return self.client.computeProjectionMatrix(left, right, bottom, top, n, c.far)

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel coordinates (u right, v down) in the full 640x480 image of world points (N,3)."""
        return self.calibration.project(points)

    def crop_pixel(self, points: np.ndarray) -> np.ndarray:
        """Pixel coordinates inside the crop of world points (N,3)."""
        return self.calibration.crop_pixel(points)

    # --- capture ---------------------------------------------------------------------------------
    def capture(self, full_frame: bool = False, rng: np.random.Generator | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
        """One RGB-D frame: rgb (H,W,3) uint8 and depth (H,W) float32 metres (0 = no reading).

        H = W = 130 for the crop; `full_frame=True` renders the whole 640x480 Kinect image instead.
        `rng` draws the depth noise instead of the camera's own generator: an observer of the cell (a video)
        passes its own, so that what the policy or the recording sees does not depend on whether it watched.
        """
        if full_frame:
            width, height, proj = KINECT_WIDTH, KINECT_HEIGHT, self.full_projection
        else:
            width = height = self.config.crop
            proj = self.crop_projection
        if self.layered and self._static:
            rgba, zbuf = self._render_layered(width, height, proj)
        else:
            rgba, zbuf = self._render(width, height, proj)
        rgb = rgba[..., :3].copy()
        zbuf = zbuf.astype(np.float64)
        near, far = self.config.near, self.config.far
        depth = far * near / (far - (far - near) * zbuf)
        return rgb, self.kinect_depth(depth, rng)

    def kinect_depth(self, depth: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """Apply the Kinect's disparity noise (drawn from `rng`, else the camera's own generator), quantisation
        and range limits to exact depth (metres)."""
        fb = _DISPARITY_F_PX * _BASELINE_M
        disparity = fb / np.maximum(depth, 1e-6)
        if self.config.depth_noise:
            noise = self.rng if rng is None else rng
            disparity = disparity + noise.normal(0.0, _DISPARITY_SIGMA_PX, size=disparity.shape)
        disparity = np.round(disparity / _DISPARITY_STEP_PX) * _DISPARITY_STEP_PX
        out = fb / np.maximum(disparity, 1e-6)
        out[(depth < _MIN_RANGE_M) | (depth > _MAX_RANGE_M)] = 0.0
        return out.astype(np.float32)


def _words(rgba: np.ndarray) -> np.ndarray:
    """(H, W, 4) uint8 as (H, W) uint32, no copy."""
    return np.ascontiguousarray(rgba).view(np.uint32)[..., 0]


def _visuals(client, body: int) -> list[tuple[int, int, tuple]]:
    """(link, shape index within the link, rgba) of each visual shape of `body`, as loaded."""
    shapes, seen = [], {}
    for entry in client.getVisualShapeData(body):
        link = entry[1]
        shapes.append((link, seen.get(link, 0), tuple(entry[7])))
        seen[link] = seen.get(link, 0) + 1
    return shapes
