"""The keyboard in PyBullet's real window, under a virtual display: keys sent by xdotool as a person
presses them. Marked `gui` (not in the default suite: `python -m pytest -m gui`); skipped without Xvfb
and xdotool (apt-get install -y xvfb xdotool). See docs/teleoperation.md."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = [pytest.mark.gui,
              pytest.mark.skipif(not (shutil.which("Xvfb") and shutil.which("xdotool")) or sys.platform != "linux",
                                 reason="needs Xvfb and xdotool: apt-get install -y xvfb xdotool")]


@pytest.fixture
def virtual_display():
    number = 90 + os.getpid() % 9
    server = subprocess.Popen(["Xvfb", f":{number}", "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(1.0)
    env = {**os.environ, "DISPLAY": f":{number}"}
    yield env
    server.terminate()
    server.wait(10)


def _xdotool(env, *args):
    subprocess.run(["xdotool", *args], env=env, check=True, timeout=10)


def test_keys_sent_to_the_window_move_the_arms_estop_and_finish(tmp_path: Path, virtual_display):
    env = virtual_display
    log_path, out = tmp_path / "log.json", tmp_path / "teleop.log"
    with out.open("w") as stdout:
        teleop = subprocess.Popen(["workbench", "teleop", "--device", "keyboard", "--volume", "low", "--max-seconds",
                                   "30", "--out", str(tmp_path / "demos.h5"), "--device-log", str(log_path)],
                                  env=env, stdout=stdout, stderr=subprocess.STDOUT)
        try:
            deadline = time.time() + 180
            while "recording" not in out.read_text():
                assert teleop.poll() is None and time.time() < deadline, out.read_text()
                time.sleep(0.2)
            window = subprocess.run(["xdotool", "search", "--name", "Bullet Physics"], env=env, capture_output=True,
                                    text=True).stdout.split()[0]
            _xdotool(env, "windowfocus", window)
            time.sleep(3)  # the window's first frames
            _xdotool(env, "key", "2")  # the view from above: W is +x
            time.sleep(0.5)
            for key, seconds in (("w", 0.8), ("i", 0.5), ("space", 0.6)):  # W, a PyBullet shortcut once; I paused
                _xdotool(env, "keydown", key)
                time.sleep(seconds)
                _xdotool(env, "keyup", key)
                time.sleep(0.3)
            _xdotool(env, "key", "Return")  # a quick tap, by PyBullet's key code 65309
            assert teleop.wait(60) == 0, out.read_text()
        finally:
            if teleop.poll() is None:
                teleop.kill()
    text = out.read_text()
    assert "paced to real time" in text and "wrote" in text
    log = json.loads(log_path.read_text())
    wrenches = np.array(log["wrenches"])
    assert (wrenches[:, 0] > 3.9).any()  # W pushed along +x in the view from above ...
    assert np.abs(wrenches[:, 1]).max() < 1e-9  # ... and not sideways
    assert (np.abs(wrenches[:, 3:]).max(axis=1) > 0.5).any()  # I (not PyBullet's pause) turned the spoon
    assert any("estop" in b for b in log["buttons"])  # SPACE held: e-stop
    assert "done" in log["buttons"][-1]  # ENTER finished (on a loaded machine SPACE's release may come with it)
