"""The command line's contract: bad input is one line and exit status 2, a bug shows its traceback, and
PyBullet's own prints (printed from C) stay off the terminal unless `--verbose`."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

import workbench.cli.scene
from workbench.cli import build_parser, main
from workbench.errors import MissingFileError, UserError
from workbench.sim.quiet import VERBOSE_ENV, connect, quiet_c_output

PYBULLET_LINES = ("pybullet build time", "argv[0]=", "EGL device choice", "Destroy EGL OpenGL window", "ven = ")


def _egl_available() -> bool:
    from workbench.sim.camera import load_egl

    client = connect()
    try:
        return load_egl(client)
    finally:
        with quiet_c_output():
            client.disconnect()


def _scene(tmp_path, *before: str, renderer: str = "tiny") -> subprocess.CompletedProcess:
    """`workbench [before] scene` in a fresh interpreter (the banner is printed on pybullet's first import)."""
    env = {k: v for k, v in os.environ.items() if k != VERBOSE_ENV}
    return subprocess.run([sys.executable, "-m", "workbench.cli", *before, "scene", "--volume", "low",
                           "--renderer", renderer, "--out", str(tmp_path)],
                          capture_output=True, text=True, env=env, timeout=120)


def test_scene_prints_none_of_pybullets_lines(tmp_path):
    # EGL where it loads (it adds the "EGL device choice" / "ven =" / "Destroy EGL" lines), else TinyRenderer.
    renderer = "egl" if _egl_available() else "tiny"
    done = _scene(tmp_path, renderer=renderer)
    assert done.returncode == 0, done.stderr
    output = done.stdout + done.stderr
    assert not [line for line in PYBULLET_LINES if line in output], output
    assert f"renderer {renderer}" in done.stdout and (tmp_path / "rgb.png").is_file()


def test_verbose_lets_pybullet_speak(tmp_path):
    done = _scene(tmp_path, "--verbose")
    assert done.returncode == 0, done.stderr
    assert "pybullet build time" in done.stdout + done.stderr


def test_quiet_c_output_silences_file_descriptors(capfd, monkeypatch):
    monkeypatch.delenv(VERBOSE_ENV, raising=False)
    with quiet_c_output():
        os.write(1, b"hidden out\n")
        os.write(2, b"hidden err\n")
    os.write(1, b"shown\n")
    out, err = capfd.readouterr()
    assert out == "shown\n" and err == ""
    monkeypatch.setenv(VERBOSE_ENV, "1")
    with quiet_c_output():
        os.write(1, b"verbose\n")
    assert capfd.readouterr().out == "verbose\n"


def test_user_error_is_one_line_and_exit_status_2(capsys):
    assert main(["scene"]) == 2  # neither --out nor --gui: refused before any cell is built
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("workbench scene: error: give --out DIR")


@pytest.mark.parametrize("error", [UserError("bad value: use 3"), MissingFileError("x.h5 does not exist")])
def test_user_errors_raised_by_a_command_are_one_line(monkeypatch, capsys, error):
    def run(args):
        raise error

    monkeypatch.setattr(workbench.cli.scene, "run", run)
    assert main(["scene", "--out", "unused"]) == 2
    assert capsys.readouterr().err == f"workbench scene: error: {error}\n"


def test_a_plain_value_error_is_a_bug_and_keeps_its_traceback(monkeypatch):
    def run(args):
        raise ValueError("operands could not be broadcast together with shapes (6,) (7,)")

    monkeypatch.setattr(workbench.cli.scene, "run", run)
    with pytest.raises(ValueError, match="broadcast"):
        main(["scene", "--out", "unused"])


def test_verbose_goes_before_or_after_the_command(monkeypatch):
    # setenv first: monkeypatch then restores the variable's original state, whatever main() wrote
    for argv in (["--verbose", "scene"], ["scene", "--verbose"]):
        monkeypatch.setenv(VERBOSE_ENV, "0")
        assert main(argv) == 2  # still refused (no --out), but the flag was read and exported
        assert os.environ[VERBOSE_ENV] == "1", argv
    monkeypatch.setenv(VERBOSE_ENV, "0")
    assert main(["scene"]) == 2 and os.environ[VERBOSE_ENV] == "0"
    nested = build_parser().parse_args(["train", "dcae", "--data", "a.h5", "--out", "d.pt", "--verbose"])
    assert nested.verbose
