"""`workbench view`: an episode, a LeRobot dataset's episode and a run log as .rrd files that rerun opens."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from workbench.cli import main


def _rrd(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rerun", "rrd", *args], capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def rerun():
    # LeRobot 0.4.4's environment pins rerun-sdk < 0.27: the view runs there too, without the cell in 3D
    return pytest.importorskip("rerun", minversion="0.23")


def _entities(out) -> str:
    """What `rerun rrd print` lists of a recording (every chunk decoded: each chunk's entity path)."""
    done = _rrd("print", str(out))
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_an_episode_becomes_an_rrd_that_rerun_opens(rerun, tiny_h5, tmp_path, capsys):
    out = tmp_path / "ep.rrd"
    assert main(["view", str(tiny_h5), "--episode", "1", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert f"wrote {out} (12 frames of tiny.h5 demo_1 [tiny/s1/00]" in printed
    assert _rrd("verify", str(out)).returncode == 0
    from workbench.interop.rerun_view import has_urdf_loader

    entities = _entities(out)
    cell = ("/cell/slave/joints/elbow_joint", "/cell/master/joints/wrist_3_joint", "/cell/bowl/mount")
    for entity in ("/kinect/rgb", "/kinect/depth", "/joints/slave", "/joints/master", "/force/slave",
                   "/force/reflected", "/episode", *(cell if has_urdf_loader() else ())):
        assert entity in entities, entity
    if not has_urdf_loader():
        assert "/cell/" not in entities and "everything but the cell in 3D" in printed


def test_a_lerobot_dataset_and_a_run_log_are_viewed_too(rerun, tiny_lerobot, tmp_path, capsys):
    assert main(["view", str(tiny_lerobot), "--episode", "2", "--out", str(tmp_path / "lr.rrd")]) == 0
    assert _rrd("verify", str(tmp_path / "lr.rrd")).returncode == 0
    run = {"outcome": {"success": True}, "ticks_by_policy": {"learned": 3, "planner": 3},
           "log": [{"t": 0.1 * i, "source": "learned" if i < 3 else "planner", "target": [0.1 * i] * 6,
                    "confidence_ratio": 1.0 - 0.2 * i} for i in range(6)],
           "switches": [{"t": 0.3, "from_policy": "learned", "to_policy": "planner", "reason": "low confidence"}]}
    (tmp_path / "run.json").write_text(json.dumps(run))
    assert main(["view", str(tmp_path / "run.json"), "--out", str(tmp_path / "run.rrd")]) == 0
    assert "6 frames of run.json" in capsys.readouterr().out
    entities = _entities(tmp_path / "run.rrd")
    assert "/policy/in_control" in entities and "/policy/switches" in entities


def test_bad_input_is_one_line_and_writes_no_file(rerun, tiny_h5, tmp_path, capsys):
    assert main(["view", str(tiny_h5), "--episode", "7", "--out", str(tmp_path / "ep.rrd")]) == 2
    assert "episode 7 is not in" in capsys.readouterr().err
    assert not (tmp_path / "ep.rrd").exists()
    assert main(["view", str(tiny_h5), "--out", str(tmp_path / "ep.mp4")]) == 2
    assert "as .rrd" in capsys.readouterr().err


def test_a_missing_viewer_extra_is_a_one_line_hint(tiny_h5, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "rerun", None)  # `import rerun` raises ImportError
    assert main(["view", str(tiny_h5), "--out", str(tmp_path / "ep.rrd")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "[viewer]" in err and "pip install" in err


def test_without_out_and_without_a_display_it_says_so_at_once(rerun, tiny_h5, capsys, monkeypatch):
    if not sys.platform.startswith("linux"):
        pytest.skip("the display check is for X (Linux)")
    monkeypatch.delenv("DISPLAY", raising=False)
    assert main(["view", str(tiny_h5)]) == 2
    err = capsys.readouterr().err
    assert "needs a display" in err and "--out EP.rrd" in err
