"""`workbench dataset video`, the force bars' filters and labels, and planner files described as poses
(issue 16, items 5-7), on tiny synthetic episode files."""

from __future__ import annotations

import imageio.v2 as imageio
import numpy as np
import pytest

from learners.episodes.inspect import format_summary, summarize
from learners.episodes.spec import make_env_args
from learners.episodes.store import EpisodeStore, actions_from_joint_pos
from workbench.cli import main

PLANNER_ENV = {"source": "planner", "frames": "planner poses", "poses": 6, "rotations": [0.0], "grid": 2}


def _file(path, env_extra=None, T=6, keep_parts=False):
    store = EpisodeStore(path, make_env_args(rate_hz=10.0, **(env_extra or {})))
    rng = np.random.default_rng(0)
    joints = np.cumsum(rng.normal(scale=0.05, size=(T, 6)), axis=0).astype(np.float32)
    obs = {"rgb": rng.integers(0, 256, size=(T, 130, 130, 3), dtype=np.uint8),
           "depth": rng.uniform(1.4, 1.7, size=(T, 130, 130)).astype(np.float32),
           "joint_pos": joints, "master_joint_pos": joints.copy(),
           "ft": np.tile([0.0, 0.0, 20.0, 0, 0, 0], (T, 1)).astype(np.float32)}
    source = "planner" if env_extra else "scripted"
    store.put("k/0", obs, actions_from_joint_pos(joints), dict(bowl="yellow", volume="high", position="s1",
              bowl_xy=(0.5, 0.0), seed=0, source=source, success=True, grains_scooped=10))
    store.consolidate(remove_parts=not keep_parts)
    return path


def test_dataset_video_writes_every_frame_in_a_new_folder(tmp_path, capsys):
    data = _file(tmp_path / "demos.h5")
    out = tmp_path / "new" / "ep0.mp4"
    assert main(["dataset", "video", str(data), "--episode", "0", "--out", str(out)]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {out} (6 frames at 10 frames/s, 0.6 s)"
    reader = imageio.get_reader(out, "ffmpeg")
    try:
        assert sum(1 for _ in reader) == 6
    finally:
        reader.close()


def test_dataset_video_refusals_are_one_line(tmp_path, capsys):
    data = _file(tmp_path / "demos.h5")
    assert main(["dataset", "video", str(data), "--out", str(tmp_path / "ep.gif")]) == 2
    assert "write the video as .mp4" in capsys.readouterr().err
    assert main(["dataset", "video", str(data), "--episode", "3", "--out", str(tmp_path / "ep.mp4")]) == 2
    assert "it has 1 episode (0..0)" in capsys.readouterr().err


def test_planner_files_are_poses_not_a_10_hz_recording(tmp_path, capsys):
    data = _file(tmp_path / "planned.h5", PLANNER_ENV)
    env_line = format_summary(summarize(data)).splitlines()[2]
    assert "Hz" not in env_line and "6 poses x 1 wrist rotation sampled along each planned scoop" in env_line
    assert "recorded at 10 Hz" in format_summary(summarize(_file(tmp_path / "demos.h5"))).splitlines()[2]
    assert main(["dataset", "video", str(data), "--out", str(tmp_path / "p.mp4")]) == 0
    assert "(6 frames at 2 frames/s, 3.0 s)" in capsys.readouterr().out


def test_consolidating_says_where_the_shards_are_and_removes_them_on_request(tmp_path, capsys):
    from workbench.data.shards import parts_note

    data = _file(tmp_path / "demos.h5", keep_parts=True)
    note = parts_note(data)
    assert note.startswith(f"note: {data}.parts/ keeps 1 of its episodes as shards too")
    assert f"`workbench dataset consolidate {data} --remove-parts`" in note
    assert main(["dataset", "consolidate", str(data), "--remove-parts"]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {data}: 1 episode (removed {data}.parts)"
    assert parts_note(data) is None


def test_the_run_video_bar_is_the_filtered_contact_force():
    from workbench.viz.cell_video import ContactForceFilter

    force = ContactForceFilter(cutoff_hz=5.0)
    dt = 1 / 30
    spike = force.update([0.0, 0.0, 650.0], dt)  # one tick of inertia in the raw wrist reading
    assert spike < 0.6 * 650  # halved at 30 Hz; the servo's guard, filtering every physics step, sees less
    for k in range(2, 60):
        steady = force.update([0.0, 0.0, 20.0], k * dt)
    assert steady == pytest.approx(20.0, rel=0.01)


def test_a_video_frame_leaves_what_the_kinect_sees_next_as_it_was(cell_factory, tmp_path):
    # The video draws its crop's depth noise from its own generator: from the camera's, every later capture (the
    # policy's, the recording's) had other noise once filmed, and a case filmed was another run (issue 32).
    from workbench.viz.cell_video import RunVideo

    filmed, unfilmed = (cell_factory(settle=False, bowl="green", seed=3) for _ in range(2))
    video = RunVideo(tmp_path / "frame.mp4")
    try:
        video.on_tick(filmed, 0.0, None)
    finally:
        video.close()
    assert video.writer.frames_written == 1
    rgb, depth = filmed.camera.capture()
    rgb_unfilmed, depth_unfilmed = unfilmed.camera.capture()
    np.testing.assert_array_equal(rgb, rgb_unfilmed)
    np.testing.assert_array_equal(depth, depth_unfilmed)


def test_the_force_bar_says_what_it_shows():
    from workbench.viz.video import compose_frame

    rgb = np.zeros((130, 130, 3), np.uint8)
    depth = np.full((130, 130), 1.5, np.float32)
    plain = compose_frame(None, rgb, depth, 5.0, 30.0, force_label="")
    labelled = compose_frame(None, rgb, depth, 5.0, 30.0, force_label="contact force, 5 Hz filter")
    assert plain.shape == labelled.shape == (316, 626, 3)  # the strip alone: an episode has no overview
    assert not np.array_equal(plain[:26, 300:560], labelled[:26, 300:560])  # the label, left of the value
