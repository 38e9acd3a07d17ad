"""mp4 writer and the composed frame (overview, Kinect crops, force bar), on synthetic images."""

from __future__ import annotations

import imageio.v2 as imageio
import numpy as np
import pytest

from workbench.viz.video import VideoWriter, compose_frame, draw_text, force_color, text_mask


def _overview(H: int = 480, W: int = 640) -> np.ndarray:
    y, x = np.mgrid[:H, :W]
    return np.stack([x * 255 // W, y * 255 // H, np.full_like(x, 128)], axis=-1).astype(np.uint8)


def _crops(seed: int = 0):
    rng = np.random.default_rng(seed)
    depth = rng.uniform(1.4, 1.65, size=(130, 130)).astype(np.float32)
    depth[:10] = 0.0
    return rng.integers(0, 256, size=(130, 130, 3), dtype=np.uint8), depth


def _read_video(path):
    reader = imageio.get_reader(path, "ffmpeg")
    try:
        frames = [np.asarray(f) for f in reader]
        meta = reader.get_meta_data()
    finally:
        reader.close()
    return frames, meta


def test_the_writer_produces_a_readable_mp4_with_every_frame(tmp_path):
    path = tmp_path / "run.mp4"
    frames = [np.full((120, 160, 3), 10 * i, dtype=np.uint8) for i in range(17)]
    with VideoWriter(path, fps=10) as video:
        for frame in frames:
            video.append(frame)
    assert video.frames_written == 17
    got, meta = _read_video(path)
    assert len(got) == 17 and got[0].shape == (120, 160, 3)
    assert meta["codec"] == "h264" and meta["fps"] == 10.0 and meta["pix_fmt"].startswith("yuv420p")
    means = [f.mean() for f in got]
    assert np.all(np.diff(means) > 0)  # the frames in order
    assert abs(means[5] - 50) < 3


def test_odd_frame_sizes_are_padded_to_even(tmp_path):
    path = tmp_path / "odd.mp4"
    with VideoWriter(path, fps=5) as video:
        for _ in range(3):
            video.append(np.zeros((75, 101, 3), dtype=np.uint8))
    got, _ = _read_video(path)
    assert len(got) == 3 and got[0].shape == (76, 102, 3)


def test_bad_paths_and_frames_get_clear_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist: create it first"):
        VideoWriter(tmp_path / "missing" / "a.mp4", fps=10)
    with pytest.raises(ValueError, match="must end in .mp4"):
        VideoWriter(tmp_path / "a.avi", fps=10)
    with pytest.raises(ValueError, match="fps must be > 0"):
        VideoWriter(tmp_path / "a.mp4", fps=0)
    with pytest.raises(ValueError, match="keyframe_interval must be a whole number >= 1"):
        VideoWriter(tmp_path / "a.mp4", fps=10, keyframe_interval=0)
    video = VideoWriter(tmp_path / "a.mp4", fps=10)
    with pytest.raises(ValueError, match=r"expected \(H,W,3\) uint8"):
        video.append(np.zeros((20, 20, 3), dtype=np.float32))
    video.append(np.zeros((20, 20, 3), dtype=np.uint8))
    with pytest.raises(ValueError, match="is 30x20 but the video is 20x20"):
        video.append(np.zeros((20, 30, 3), dtype=np.uint8))
    video.close()
    with pytest.raises(ValueError, match="closed"):
        video.append(np.zeros((20, 20, 3), dtype=np.uint8))
    with pytest.raises(ValueError, match="no frames were appended"), VideoWriter(tmp_path / "empty.mp4", fps=10):
        pass
    assert not (tmp_path / "empty.mp4").exists()


def _bar_fill(frame: np.ndarray) -> int:
    """Rows of the force bar (right edge of the strip) that are coloured, not dark."""
    column = frame[480:, frame.shape[1] - 8 - 9]
    return int((column.max(axis=1) > 150).sum())


def test_compose_frame_keeps_the_overview_and_draws_crops_and_force(tmp_path):
    overview = _overview()
    rgb, depth = _crops()
    frame = compose_frame(overview, rgb, depth, force_n=5.0, force_max=20.0, caption="scripted s3 yellow/high")
    assert frame.dtype == np.uint8 and frame.shape == (480 + 316, 640, 3)
    np.testing.assert_array_equal(frame[:480], overview)  # nothing drawn over the scene
    np.testing.assert_array_equal(frame[480 + 26:480 + 26 + 260:2, 8:8 + 260:2], rgb)  # rgb crop at 2x
    assert overview.base is None and overview[0, 0].tolist() == [0, 0, 128]  # input untouched

    fills = [_bar_fill(compose_frame(overview, rgb, depth, f, 20.0)) for f in (0.0, 5.0, 10.0, 20.0, 40.0)]
    assert fills[0] < fills[1] < fills[2] < fills[3] == fills[4]  # full scale clips
    assert abs((fills[2] - fills[0]) / (fills[3] - fills[0]) - 0.5) < 0.05
    low = compose_frame(overview, rgb, depth, 1.0, 20.0)
    high = compose_frame(overview, rgb, depth, 19.0, 20.0)
    assert not np.array_equal(low[480:500, -90:], high[480:500, -90:])  # the value label changes
    assert force_color(0.0)[1] > force_color(0.0)[0] and force_color(1.0)[0] > force_color(1.0)[1]

    small = compose_frame(_overview(240, 320), rgb, depth, 3.0, 20.0)  # narrower than the strip
    assert small.shape == (240 + 316, 626, 3)
    nan = compose_frame(overview, rgb, np.full((130, 130), np.nan, np.float32), float("nan"), 20.0)
    assert nan.shape == frame.shape


def test_compose_frame_rejects_bad_inputs():
    rgb, depth = _crops()
    with pytest.raises(ValueError, match="force_max"):
        compose_frame(_overview(), rgb, depth, 1.0, 0.0)
    with pytest.raises(ValueError, match=r"overview has shape \(480, 640\)"):
        compose_frame(_overview()[..., 0], rgb, depth, 1.0, 10.0)
    with pytest.raises(ValueError, match="depth_crop"):
        compose_frame(_overview(), rgb, rgb, 1.0, 10.0)


def test_text_is_drawn_and_clipped_at_the_edges():
    mask = text_mask("12.5 N")
    assert mask.shape[1] == 6 * text_mask("x").shape[1] and mask.max() > 0.9
    frame = np.zeros((30, 40, 3), dtype=np.uint8)
    draw_text(frame, "a long caption that runs off the frame", 30, 20)
    assert frame.any()
    draw_text(frame, "off", 100, 100)  # entirely outside: nothing happens


def test_composed_frames_make_a_video(tmp_path):
    path = tmp_path / "demo.mp4"
    with VideoWriter(path, fps=10) as video:
        for t in range(12):
            rgb, depth = _crops(t)
            video.append(compose_frame(_overview(), rgb, depth, t * 1.5, 20.0, caption=f"t = {t / 10:.1f} s"))
    frames, meta = _read_video(path)
    assert len(frames) == 12 and frames[0].shape == (796, 640, 3) and meta["size"] == (640, 796)


def test_an_error_mid_run_still_leaves_a_playable_video_and_the_error_propagates(tmp_path):
    path = tmp_path / "crash.mp4"
    with pytest.raises(RuntimeError, match="simulated crash"), VideoWriter(path, fps=10) as video:
        for _ in range(3):
            video.append(np.zeros((40, 40, 3), dtype=np.uint8))
        raise RuntimeError("simulated crash")
    frames, _ = _read_video(path)
    assert len(frames) == 3
    with pytest.raises(KeyError), VideoWriter(tmp_path / "never.mp4", fps=10):
        raise KeyError("before the first frame")  # the original error, not "no frames were appended"
