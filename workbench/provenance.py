"""Where a result came from: the command line and the git commit of the code that produced it.

The demo writes `DIR/provenance.json` with it, and `python tools/readme.py --from DIR` copies that into
`docs/results/`, from which the README's result sections are regenerated (never typed by hand).
"""

from __future__ import annotations

import os
import platform
import shlex
import subprocess
import sys
import time
from pathlib import Path

CHECKOUT = Path(__file__).resolve().parents[1]  # the repository root when installed editable


def git_state(root: Path = CHECKOUT) -> dict:
    """{"commit": full SHA or None, "dirty": whether tracked files differ from it, or None outside git}."""
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                                timeout=10, check=True).stdout.strip()
        status = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True, timeout=10, check=True).stdout
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}
    return {"commit": commit, "dirty": bool(status.strip())}


def command_line(argv: list[str] | None = None) -> str:
    """The command as a user would type it again: `workbench demo --out runs/demo`."""
    argv = list(sys.argv if argv is None else argv)
    if argv and Path(argv[0]).name in ("workbench", "__main__.py"):
        argv[0] = "workbench"
    return shlex.join(argv)


def cpu_model() -> str:
    """The CPU's model name ("Intel(R) Xeon(R) Processor"; Linux: /proc/cpuinfo), else the platform's guess."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        lines = []
    return next((line.split(":", 1)[1].strip() for line in lines if line.startswith("model name")),
                platform.processor() or "unknown")


def session(seconds: float, code: dict | None = None) -> dict:
    """One run of a command: when, how long, on what, with which code. ``code``: the `git_state` taken when
    the command started (the code it imported); where HEAD has moved since, ``commit_at_end`` says to what."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count()
    now = git_state()
    started = code if code is not None else now
    moved = {"commit_at_end": now["commit"]} if now["commit"] != started["commit"] else {}
    return {"command": command_line(), "seconds": round(float(seconds), 1),
            "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "cpu": cpu_model(), "cpu_cores": cores,
            "machine": platform.machine(),
            "python": platform.python_version(), **started, **moved}


PROVENANCE = "provenance.json"  # every session of a run folder: command, seconds, commit (tools/readme.py reads it)


def sidecar(target: Path) -> Path:
    """Where a command whose output is one file keeps its sessions: beside it, `NAME.provenance.json`
    (`lstm.pt` -> `lstm.provenance.json`, as its gate file is `lstm.gate.json`)."""
    return Path(target).with_suffix(".provenance.json")


def append_session(out: Path, seconds: float, code: dict | None = None, file: Path | None = None,
                   **extra) -> list[dict]:
    """Add this session to `out/provenance.json` (`file`: that file instead, e.g. a `sidecar`), kept with the
    earlier sessions there, so a resumed run keeps the first one's time; ``code``: `git_state()` at the
    command's start (a long run outlives commits); `extra` keys are written beside "sessions". Returns the
    sessions."""
    import json

    path = Path(file) if file is not None else Path(out) / PROVENANCE
    try:
        stored = json.loads(path.read_text())
        sessions = [s for s in stored["sessions"] if isinstance(s.get("seconds"), (int, float))]
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        sessions = []
    sessions.append(session(seconds, code))
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_text(json.dumps({"sessions": sessions, **extra}, indent=1))
    os.replace(tmp, path)
    return sessions
