"""mp4 videos of headless runs: a writer and the frame layout (third-person view, Kinect inset, force bar).

    with VideoWriter("scoop.mp4", fps=10) as video:
        for ...:
            video.append(compose_frame(cell.overview_image(), rgb, depth, force_n=f, force_max=30.0,
                                       caption="scripted s3 yellow/high seed 3"))
    print(f"wrote {video.path} ({video.frames_written} frames)")

H.264 (libx264) in yuv420p, the format every player reads, through imageio-ffmpeg's bundled ffmpeg.
yuv420p needs even frame sizes: odd ones are padded by one edge row/column, never resized. Text is
drawn from a glyph atlas rendered once by matplotlib (DejaVu Sans Mono), so composing a frame is pure
numpy (~8 ms for a 640x480 overview on one CPU core, most of it the depth colour map).
"""

from __future__ import annotations

import functools
import math
import os
from pathlib import Path

import numpy as np

from workbench.errors import MissingFileError, UserError

INSET_SCALE = 2
DEPTH_RANGE_M = (1.40, 1.64)  # near/far of the colour scale: the spoon over the bowl .. the table at ~1.6 m
_MARGIN = 8
_BAR_WIDTH = 18
_WHITE = np.array([255, 255, 255], dtype=np.uint8)


# --- text ------------------------------------------------------------------------------------------

@functools.lru_cache(maxsize=4)
def _glyph_atlas(size_px: int) -> tuple[dict[str, np.ndarray], int, int]:
    """Alpha masks (h, w) float32 in [0, 1] of printable ASCII in a monospace font, `size_px` tall."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.font_manager import FontProperties

    chars = [chr(c) for c in range(32, 127)]
    cell_w, cell_h = int(math.ceil(size_px * 0.62)) + 1, int(math.ceil(size_px * 1.25))
    cols = 16
    rows = math.ceil(len(chars) / cols)
    fig = Figure(figsize=(cols * cell_w / 100, rows * cell_h / 100), dpi=100)
    canvas = FigureCanvasAgg(fig)
    fig.patch.set_facecolor("black")
    font = FontProperties(family="DejaVu Sans Mono", size=size_px * 72 / 100)
    W, H = cols * cell_w, rows * cell_h
    for i, ch in enumerate(chars):
        r, c = divmod(i, cols)
        # baseline at 80 % of the cell height: room for descenders
        fig.text((c * cell_w + 0.5) / W, 1 - (r * cell_h + 0.8 * cell_h) / H, ch, color="white",
                 fontproperties=font, ha="left", va="baseline")
    canvas.draw()
    image = np.asarray(canvas.buffer_rgba())[..., 0].astype(np.float32) / 255.0
    atlas = {}
    for i, ch in enumerate(chars):
        r, c = divmod(i, cols)
        atlas[ch] = image[r * cell_h:(r + 1) * cell_h, c * cell_w:(c + 1) * cell_w]
    return atlas, cell_w, cell_h


def text_mask(text: str, size_px: int = 14) -> np.ndarray:
    """An alpha mask (h, w) float32 in [0, 1] of one line of text; characters outside printable ASCII
    show as '?'."""
    atlas, cell_w, cell_h = _glyph_atlas(int(size_px))
    if not text:
        return np.zeros((cell_h, 0), dtype=np.float32)
    return np.concatenate([atlas.get(ch, atlas["?"]) for ch in text], axis=1)


def draw_text(frame: np.ndarray, text: str, x: int, y: int, size_px: int = 14,
              color: tuple[int, int, int] = (255, 255, 255), shadow: bool = True) -> None:
    """Draw `text` into `frame` (H,W,3) uint8 in place, top-left corner at pixel (x, y); clipped at
    the frame's edges. A one-pixel dark shadow keeps it readable on any background."""
    mask = text_mask(text, size_px)
    if shadow:
        _blend(frame, mask, x + 1, y + 1, (0, 0, 0))
    _blend(frame, mask, x, y, color)


def _blend(frame: np.ndarray, mask: np.ndarray, x: int, y: int, color: tuple[int, int, int]) -> None:
    H, W = frame.shape[:2]
    h, w = mask.shape
    x0, y0, x1, y1 = max(x, 0), max(y, 0), min(x + w, W), min(y + h, H)
    if x0 >= x1 or y0 >= y1:
        return
    a = mask[y0 - y:y1 - y, x0 - x:x1 - x, None]
    region = frame[y0:y1, x0:x1].astype(np.float32)
    frame[y0:y1, x0:x1] = (region * (1 - a) + np.asarray(color, np.float32) * a).round().astype(np.uint8)


# --- frame layout ----------------------------------------------------------------------------------

def _check_image(name: str, image: np.ndarray, ndim: int) -> np.ndarray:
    image = np.asarray(image)
    if image.ndim != ndim or (ndim == 3 and image.shape[2] != 3):
        want = "(H,W,3)" if ndim == 3 else "(H,W)"
        raise ValueError(f"{name} has shape {image.shape}, expected {want}")
    return image


def _paste(frame: np.ndarray, image: np.ndarray, x: int, y: int, border: bool = True) -> None:
    """Paste `image` (h,w,3) at (x, y), clipped to the frame, with a 1-px white border."""
    H, W = frame.shape[:2]
    h, w = image.shape[:2]
    if border:
        bx0, by0, bx1, by1 = max(x - 1, 0), max(y - 1, 0), min(x + w + 1, W), min(y + h + 1, H)
        if bx0 < bx1 and by0 < by1:
            frame[by0:by1, bx0:bx1] = _WHITE
    x0, y0, x1, y1 = max(x, 0), max(y, 0), min(x + w, W), min(y + h, H)
    if x0 < x1 and y0 < y1:
        frame[y0:y1, x0:x1] = image[y0 - y:y1 - y, x0 - x:x1 - x]


def force_color(fraction: float) -> tuple[int, int, int]:
    """Green (no force) through yellow to red (at the scale's maximum), for a fraction in [0, 1]."""
    f = float(np.clip(fraction, 0.0, 1.0))
    return (int(round(255 * min(1.0, 2 * f))), int(round(255 * min(1.0, 2 * (1 - f)))), 40)


def draw_force_bar(frame: np.ndarray, force_n: float, force_max: float, x: int, y: int, height: int,
                   width: int = _BAR_WIDTH) -> None:
    """A vertical bar filled from the bottom in proportion to |force_n| / force_max (clipped), its value
    in newtons above it and the full scale ("max 30 N") below it; drawn in place."""
    value = abs(force_n) if math.isfinite(force_n) else 0.0
    fraction = min(value / force_max, 1.0)
    frame[y:y + height, x:x + width] = (frame[y:y + height, x:x + width] * 0.35).astype(np.uint8)
    fill = int(round(fraction * (height - 2)))
    if fill:
        frame[y + height - 1 - fill:y + height - 1, x + 1:x + width - 1] = force_color(fraction)
    frame[y:y + height, [x, x + width - 1]] = _WHITE
    frame[[y, y + height - 1], x:x + width] = _WHITE
    label = f"{force_n:.1f} N" if math.isfinite(force_n) else "-- N"
    mask_w = text_mask(label).shape[1]
    draw_text(frame, label, x + width - mask_w, y - 18)
    scale = f"max {force_max:g} N"  # the bar clips there: a full bar is "at least this"
    draw_text(frame, scale, x + width - text_mask(scale, 11).shape[1], y + height + 3, size_px=11)


FORCE_LABEL_PX = 11


def compose_frame(overview: np.ndarray | None, rgb_crop: np.ndarray, depth_crop: np.ndarray, force_n: float,
                  force_max: float, caption: str = "", inset_scale: int = INSET_SCALE,
                  depth_range: tuple[float, float] | None = DEPTH_RANGE_M, force_label: str = "force") -> np.ndarray:
    """One video frame: the third-person view above a strip with the Kinect crops and the force bar.

    Layout: the overview on top, unchanged and uncovered; below it a dark strip holding the RGB crop and
    the colour-mapped depth crop side by side (each enlarged `inset_scale` times, nearest-neighbour,
    labelled), the force bar with its value in newtons and `force_label` saying which force it is, and
    `caption` along the bottom. (Laid
    over a 640x480 overview, two 2x crops would hide the arm: 536 of its 640 columns.) With 130x130 crops
    at 2x the strip is 316 px tall and 626 px wide, so a 640x480 overview gives a 640x796 frame; the
    strip widens the frame only when the overview is narrower than it.

    Args:
        overview: (H,W,3) uint8 third-person image (`workbench.sim.render.overview_image`), e.g. 640x480;
            None for the strip alone (a recorded episode has no third-person view).
        rgb_crop: (h,w,3) uint8 Kinect RGB crop (130x130).
        depth_crop: (h,w) float depth in metres (0 = no reading), colour-mapped here.
        force_n: force magnitude in newtons (the bar shows |force_n|; NaN shows "-- N").
        force_max: the bar's full scale in newtons, > 0.
        caption: one line of text (printable ASCII; other characters show as '?').
        inset_scale: enlargement of the crops (>= 1).
        depth_range: (near, far) metres mapped to the colour scale, the same for every frame so colours
            do not flicker; None picks a robust range per frame.
        force_label: what the bar shows, drawn left of its value (e.g. "contact force, 5 Hz filter"; about
            26 characters fit).
    Returns:
        (H + strip, max(W, strip width), 3) uint8, a new array.
    Raises:
        ValueError: an image of the wrong shape/dtype, force_max <= 0, inset_scale < 1.
    """
    from workbench.viz.images import colorize_depth, upscale

    overview = np.zeros((0, 0, 3), np.uint8) if overview is None else _check_image("overview", overview, 3)
    rgb_crop = _check_image("rgb_crop", rgb_crop, 3)
    depth_crop = _check_image("depth_crop", depth_crop, 2)
    if overview.dtype != np.uint8 or rgb_crop.dtype != np.uint8:
        raise ValueError("overview and rgb_crop must be uint8 images (0-255)")
    if not (math.isfinite(force_max) and force_max > 0):
        raise ValueError(f"force_max must be a positive number of newtons (got {force_max})")
    if int(inset_scale) < 1:
        raise ValueError(f"inset_scale must be >= 1 (got {inset_scale})")
    scale = int(inset_scale)
    H, W = overview.shape[:2]
    h, w = rgb_crop.shape[:2]
    label_h, caption_h = 18, 22
    bar_area = _BAR_WIDTH + 64  # the bar and its "00.0 N" label
    strip_w = 3 * _MARGIN + 2 * w * scale + bar_area
    strip_h = _MARGIN + label_h + h * scale + _MARGIN + caption_h
    frame = np.full((H + strip_h, max(W, strip_w), 3), 32, dtype=np.uint8)
    frame[:H, :W] = overview
    lo, hi = depth_range if depth_range is not None else (None, None)
    depth_rgb = colorize_depth(np.nan_to_num(np.asarray(depth_crop, dtype=np.float32), nan=0.0), lo, hi)
    top = H + _MARGIN + label_h
    for i, (name, image) in enumerate((("rgb", rgb_crop), ("depth", depth_rgb))):
        x = _MARGIN + i * (w * scale + _MARGIN)
        _paste(frame, upscale(image, scale), x, top)
        draw_text(frame, name, x, top - label_h, size_px=13, shadow=False)
    bar_x = frame.shape[1] - _MARGIN - _BAR_WIDTH
    draw_force_bar(frame, float(force_n), float(force_max), bar_x, top, h * scale - 16)
    if force_label:  # right-aligned where the widest value ("653.2 N") ends, so it never jumps
        label_x = bar_x + _BAR_WIDTH - 78 - text_mask(force_label, FORCE_LABEL_PX).shape[1]
        draw_text(frame, force_label, label_x, top - label_h + 2, size_px=FORCE_LABEL_PX, shadow=False)
    if caption:
        draw_text(frame, caption, _MARGIN, frame.shape[0] - caption_h + 2, size_px=14, shadow=False)
    return frame


# --- writer ----------------------------------------------------------------------------------------

class VideoWriter:
    """Write frames to an H.264 mp4 (yuv420p), a context manager.

    Args:
        path: the .mp4 to write (overwritten); its folder must exist.
        fps: frames per second, > 0.
        quality: libx264 quality 0-10 as imageio-ffmpeg defines it (10 = best, default 7).
        keyframe_interval: at most this many frames from one keyframe to the next (ffmpeg's `-g`; None: x264's
            default, 250). Small values make random access fast (a reader seeks to the keyframe before the
            frame it wants and decodes from there) and the file bigger.

    Every frame must have the size of the first; odd widths/heights are padded to even by repeating
    the last row/column. Raises FileNotFoundError (missing folder), ValueError (not .mp4, bad fps,
    bad frame), RuntimeError (ffmpeg failed, with its reason).
    """

    def __init__(self, path: str | os.PathLike, fps: float, quality: float = 7.0,
                 keyframe_interval: int | None = None):
        self.path = Path(path)
        if self.path.suffix.lower() != ".mp4":
            raise UserError(f"video path {self.path} must end in .mp4")
        if not self.path.parent.is_dir():
            raise MissingFileError(f"the folder {self.path.parent} for video {self.path.name} does not exist: "
                                    f"create it first")
        if self.path.is_dir():
            raise UserError(f"video path {self.path} is a folder")
        if not os.access(self.path.parent, os.W_OK):
            raise PermissionError(f"cannot write video {self.path}: its folder is not writable")
        if not (math.isfinite(fps) and fps > 0):
            raise UserError(f"fps must be > 0 (got {fps})")
        if keyframe_interval is not None and not (isinstance(keyframe_interval, int) and keyframe_interval >= 1):
            raise UserError(f"keyframe_interval must be a whole number >= 1 (got {keyframe_interval})")
        self.fps = float(fps)
        self.quality = quality
        self.keyframe_interval = keyframe_interval
        self.frames_written = 0
        self.size: tuple[int, int] | None = None  # (W, H) of the input frames
        self._gen = None
        self._closed = False

    def _start(self, width: int, height: int) -> None:
        import imageio_ffmpeg

        self._gen = imageio_ffmpeg.write_frames(
            str(self.path), (width + width % 2, height + height % 2), pix_fmt_in="rgb24", pix_fmt_out="yuv420p",
            fps=self.fps, codec="libx264", quality=self.quality, macro_block_size=1, ffmpeg_log_level="error",
            output_params=[] if self.keyframe_interval is None else ["-g", str(self.keyframe_interval)],
        )
        self._gen.send(None)

    def append(self, frame: np.ndarray) -> None:
        """Add one (H,W,3) uint8 frame."""
        if self._closed:
            raise ValueError(f"video {self.path} is closed")
        frame = np.asarray(frame)
        if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
            raise ValueError(f"frame {self.frames_written} is {frame.dtype} {frame.shape}: expected (H,W,3) uint8")
        H, W = frame.shape[:2]
        if self.size is None:
            if W < 2 or H < 2:
                raise ValueError(f"frame of {W}x{H} pixels is too small for a video")
            self.size = (W, H)
            self._start(W, H)
        elif self.size != (W, H):
            raise ValueError(f"frame {self.frames_written} is {W}x{H} but the video is {self.size[0]}x{self.size[1]}")
        if W % 2 or H % 2:
            frame = np.pad(frame, ((0, H % 2), (0, W % 2), (0, 0)), mode="edge")
        try:
            self._gen.send(np.ascontiguousarray(frame))
        except (OSError, RuntimeError, StopIteration) as err:
            self._gen = None
            self._closed = True
            raise RuntimeError(f"ffmpeg failed writing {self.path}: {err}") from None
        self.frames_written += 1

    def close(self) -> Path:
        """Finish the file; returns its path. A video with no frames is not written (ValueError)."""
        if self._closed:
            return self.path
        self._closed = True
        if self._gen is None:
            raise ValueError(f"no frames were appended: {self.path} was not written")
        try:
            self._gen.close()
        except (OSError, RuntimeError) as err:
            raise RuntimeError(f"ffmpeg failed finishing {self.path}: {err}") from None
        finally:
            self._gen = None
        return self.path

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None and self._gen is None:
            self._closed = True  # failed before the first frame: nothing to finish, keep the original error
            return
        self.close()


__all__ = ["DEPTH_RANGE_M", "INSET_SCALE", "VideoWriter", "compose_frame", "draw_force_bar", "draw_text", "force_color",
           "text_mask"]
