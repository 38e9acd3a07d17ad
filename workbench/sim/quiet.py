"""Keep PyBullet's C-level chatter off the terminal: the one way the workbench imports and connects PyBullet.

PyBullet prints from C, straight to file descriptors 1 and 2, so `contextlib.redirect_stdout` cannot catch
it: "pybullet build time: ..." when the module is first imported, "argv[0]=" on connect, "EGL device
choice ..." / "ven = ..." when the EGL plugin loads and "Destroy EGL OpenGL window." when it unloads.
`quiet_c_output()` points fds 1 and 2 at /dev/null around such calls; `WORKBENCH_VERBOSE=1` (set by
`workbench --verbose`, inherited by worker processes) turns the silencing off.

    client = connect()                   # a DIRECT BulletClient, imported and connected quietly
    with quiet_c_output():
        client.loadPlugin(path, "_eglRendererPlugin")
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import os
import sys
from collections.abc import Iterator
from types import ModuleType
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pybullet_utils.bullet_client import BulletClient

VERBOSE_ENV = "WORKBENCH_VERBOSE"


def verbose() -> bool:
    """True when PyBullet's own prints should reach the terminal (`WORKBENCH_VERBOSE` set, not "0")."""
    return os.environ.get(VERBOSE_ENV, "") not in ("", "0")


@functools.cache
def _libc() -> ctypes.CDLL | None:
    try:
        return ctypes.CDLL(None)
    except OSError:  # no C library to load symbols from (not on Linux or macOS): nothing to flush
        return None


def _flush_c_stdio() -> None:
    # C's stdout is block-buffered when it is not a terminal: flush it while fd 1 still points where the
    # text belongs (before silencing) or at /dev/null (before restoring), or it leaks out at exit.
    libc = _libc()
    if libc is not None:
        libc.fflush(None)


@contextlib.contextmanager
def quiet_c_output() -> Iterator[None]:
    """Send whatever is written to fds 1 and 2 (Python's and C's) to /dev/null inside the block; no-op
    when `verbose()`. Python's own exceptions are unaffected: they propagate after fds are restored."""
    if verbose():
        yield
        return
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    _flush_c_stdio()
    saved = [os.dup(1), os.dup(2)]
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        _flush_c_stdio()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)


def import_pybullet() -> ModuleType:
    """The `pybullet` module, imported with its build-time banner silenced."""
    if "pybullet" not in sys.modules:
        with quiet_c_output():
            import pybullet  # noqa: F401 - imported for the side effect of loading it quietly
    return sys.modules["pybullet"]


def connect(gui: bool = False, options: str = "") -> BulletClient:
    """A new PyBullet world of its own: a DIRECT `BulletClient`, or the GUI when `gui`.

    `options` go to PyBullet's GUI (e.g. "--width=800 --height=600").
    """
    pybullet = import_pybullet()
    mode = pybullet.GUI if gui else pybullet.DIRECT
    from pybullet_utils import bullet_client

    with quiet_c_output():
        return bullet_client.BulletClient(connection_mode=mode, options=options)


__all__ = ["VERBOSE_ENV", "connect", "import_pybullet", "quiet_c_output", "verbose"]
