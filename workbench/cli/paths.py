"""Checks every command makes before its work: output paths, inputs, devices, the display, numbers, lists.

One rule for outputs, the same in every command: a missing output folder (`--out DIR`) and the missing
parent folders of an output file (`--out FILE`, `--record`, `--log`, `--device-log`) are created; the
folder must then take a real write (a temporary file, removed at once: `os.access` says yes to root even
on a read-only mount); an output file may not be an existing folder, nor an output folder an existing file.
Each failure is a `UserError` naming the flag, so the CLI prints one line and exits 2 before anything runs.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import socket
import sys
import tempfile
from pathlib import Path

from workbench.errors import MissingFileError, UserError

NO_DISPLAY_FIX = "run it under a virtual display (xvfb-run -a workbench ...)"
X_CONNECT_TIMEOUT_S = 1.0  # a display that does not answer within this is treated as absent (no hang)


# Folders this process created for its outputs, deepest last: a command refused after creating them (a bad
# number checked later than the paths) removes those still empty (`remove_empty_created`), so bad input
# leaves nothing behind.
_CREATED: list[Path] = []


def _make_folder(folder: Path, flag: str, shown: Path) -> None:
    """Create `folder` with its parents; UserError when an ancestor is a file or the mkdir is refused."""
    missing = []
    for ancestor in (folder, *folder.parents):
        if ancestor.exists():
            if not ancestor.is_dir():
                raise UserError(f"{flag} {shown}: {ancestor} is a file, not a folder: choose another path")
            break
        missing.append(ancestor)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        _CREATED.extend(reversed(missing))
    except OSError as err:
        raise UserError(f"{flag} {shown}: cannot create the folder {folder} ({err.strerror or err}): "
                        f"choose a folder you can write to") from None


def _probe_write(folder: Path, flag: str, shown: Path) -> None:
    """An actual write in `folder` (root passes `os.access` everywhere, a read-only mount still refuses it)."""
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".workbench-write-test-"):
            pass
    except OSError as err:
        raise UserError(f"{flag} {shown}: cannot write in {folder} ({err.strerror or err}): "
                        f"choose a folder you can write to") from None


def output_dir(path: str | os.PathLike, flag: str = "--out") -> Path:
    """The output folder `path`, created if missing and proven writable (UserError otherwise)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UserError(f"{flag} {path} is a file, not a folder: give a folder (it is created if missing)")
    _make_folder(path, flag, path)
    _probe_write(path, flag, path)
    return path


def forget_created() -> None:
    """Start a command: folders made by an earlier command of this process are not its to remove."""
    _CREATED.clear()


def remove_empty_created() -> None:
    """Remove the output folders this process created that are still empty, deepest first."""
    while _CREATED:
        with contextlib.suppress(OSError):  # only an empty folder goes
            _CREATED.pop().rmdir()


def output_file(path: str | os.PathLike, flag: str = "--out", example: str = "out.h5") -> Path:
    """The output file `path`: not a folder, its folder created if missing and writable, and, when it
    exists already (appended to or replaced), openable for writing."""
    path = Path(path)
    if path.is_dir():
        raise UserError(f"{flag} {path} is a folder: give a file name, e.g. {path / example}")
    _make_folder(path.parent, flag, path)
    _probe_write(path.parent, flag, path)
    if path.exists():
        try:
            with open(path, "r+b"):
                pass
        except OSError as err:
            raise UserError(f"{flag} {path} cannot be written ({err.strerror or err}): "
                            f"choose another file") from None
    return path


def input_file(path: str | os.PathLike | None, flag: str, hint: str) -> Path | None:
    """An existing input file (None passes through); a folder or a missing path is one line with `hint`."""
    if path is None:
        return None
    path = Path(path)
    if path.is_dir():
        raise UserError(f"{flag} {path} is a folder, not a file: give the file inside it ({hint})")
    if not path.is_file():
        raise MissingFileError(f"{flag} {path} does not exist: {hint}")
    return path


def number(value: float | None, flag: str, *, above: float | None = None, at_least: float | None = None,
           at_most: float | None = None) -> float | None:
    """`value` if finite and in range (None passes through); UserError naming `flag` otherwise."""
    if value is None:
        return None
    if not math.isfinite(value):
        raise UserError(f"{flag} must be a finite number (got {value})")
    if above is not None and not value > above:
        raise UserError(f"{flag} must be greater than {above:g} (got {value:g})")
    if at_least is not None and value < at_least:
        raise UserError(f"{flag} must be at least {at_least:g} (got {value:g})")
    if at_most is not None and value > at_most:
        raise UserError(f"{flag} must be at most {at_most:g} (got {value:g})")
    return value


def csv_list(text: str, flag: str, example: str) -> list[str]:
    """The non-empty items of a comma-separated flag value; UserError when it names nothing (`--positions ,`)."""
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        raise UserError(f"{flag} {text!r} names nothing: give a comma-separated list, e.g. {example}")
    return items


def torch_device(name: str, flag: str = "--device") -> str:
    """A training device torch can use here: auto, cpu, cuda or cuda:N (checked before any work)."""
    from learners.configs import TRAINING_DEVICES  # torch-free: the pattern the training configs check

    if not TRAINING_DEVICES.match(name):
        raise UserError(f"{flag} {name!r} is not a training device: use auto, cpu, cuda or cuda:N")
    if name.startswith("cuda"):
        import torch

        if not torch.cuda.is_available():
            raise UserError(f"{flag} {name}: torch sees no CUDA device on this machine: use --device cpu (or auto)")
        index = int(name.partition(":")[2] or 0)
        if index >= torch.cuda.device_count():
            raise UserError(f"{flag} {name}: this machine has {torch.cuda.device_count()} CUDA device(s) "
                            f"(cuda:0..cuda:{torch.cuda.device_count() - 1})")
    return name


def _x_server_answers(display: str) -> bool:
    """True when the X server of `display` ("[host]:N[.S]") accepts a connection within the timeout.
    An unparsable value counts as an answer: PyBullet then has its own say."""
    m = re.match(r"^(?P<host>[^:]*):(?P<n>\d+)(\.\d+)?$", display)
    if not m:
        return True
    host, n = m["host"], int(m["n"])
    if host in ("", "unix"):
        # Local servers listen on /tmp/.X11-unix/XN and, on Linux, on the abstract socket of that name.
        for address in (f"/tmp/.X11-unix/X{n}", f"\0/tmp/.X11-unix/X{n}"):
            with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
                s.settimeout(X_CONNECT_TIMEOUT_S)
                try:
                    s.connect(address)
                    return True
                except OSError:
                    continue
        return False
    try:
        with socket.create_connection((host, 6000 + n), timeout=X_CONNECT_TIMEOUT_S):
            return True
    except OSError:
        return False


def require_display(what: str, instead: str) -> None:
    """UserError (within about a second) when `what` needs a window and no X display answers.

    Without this, PyBullet's GUI prints "cannot connect to X server" and exits, or, under the keyboard
    device, hangs. macOS and Windows open their windows without X: nothing to check there.
    """
    if not sys.platform.startswith("linux"):
        return
    display = os.environ.get("DISPLAY", "")
    if not display:
        raise UserError(f"{what} needs a display and DISPLAY is not set: {instead}, or {NO_DISPLAY_FIX}")
    if not _x_server_answers(display):
        raise UserError(f"{what} needs a display and the X server at DISPLAY={display} does not answer: "
                        f"{instead}, or {NO_DISPLAY_FIX}")


__all__ = ["csv_list", "input_file", "number", "output_dir", "output_file", "require_display", "torch_device"]
