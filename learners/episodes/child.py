"""Run a function in a forked child: with a time limit, for reading damaged HDF5 files, which can crash
libhdf5 or make it loop forever (with the GIL held, so no signal handler or thread can stop it in-process);
or to start several runs from one prepared in-memory state (`fork_call`: each child gets it as it is).
"""

from __future__ import annotations

import os
import pickle
import select
import signal
import sys
import time
import traceback
from collections.abc import Callable
from typing import Any


def in_child(fn: Callable[[], Any], timeout_s: float) -> tuple[bool, Any]:
    """(True, fn()) computed in a forked child and pickled back; (False, reason) when the child ran past
    `timeout_s` seconds (then it is killed) or died. In-process where fork is unavailable (not POSIX). Fork
    from a single-threaded caller: the child inherits only the calling thread."""
    if not hasattr(os, "fork"):
        return True, fn()
    pid, read_end = _fork(fn)
    payload, killed, status = _collect(pid, read_end, timeout_s)
    if payload and not killed and os.WIFEXITED(status):
        return True, pickle.loads(payload)
    return False, (f"HDF5 did not finish reading it in {timeout_s:g} s" if killed else "HDF5 crashed reading it")


def fork_call(fn: Callable[[], Any]) -> Any:
    """fn() computed in a forked child, which starts from this process's memory as it is now and whose changes
    to it are lost with it; returns fn()'s result (pickled back) and raises the exception fn raised (or a
    RuntimeError naming how the child died). POSIX only (`hasattr(os, "fork")`)."""
    def outcome():
        try:
            return "value", fn()
        except BaseException as exc:  # noqa: BLE001 - every failure goes back to the parent, which raises it
            return "raised", (exc, traceback.format_exc())

    pid, read_end = _fork(outcome)
    payload, _, status = _collect(pid, read_end, None)
    if not payload:
        raise RuntimeError(f"a forked child died without a result (wait status {status}); run with fewer "
                           f"workers or report it")
    kind, value = pickle.loads(payload)
    if kind == "value":
        return value
    exc, text = value
    if isinstance(exc, Exception):
        raise exc
    raise RuntimeError(f"a forked child stopped: {text}")


def _fork(make_result: Callable[[], Any]) -> tuple[int, int]:
    """Fork; the child writes pickle(make_result()) to a pipe and exits. Returns (child pid, the pipe's read end)."""
    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns into the caller's code
        try:
            os.close(read_end)
            payload = _pickled(make_result())
            with os.fdopen(write_end, "wb") as out:
                out.write(payload)
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(0)
    os.close(write_end)
    return pid, read_end


def _pickled(result: Any) -> bytes:
    try:
        return pickle.dumps(result)
    except Exception:  # noqa: BLE001 - an exception that does not pickle goes back as its text
        kind, value = result
        if kind != "raised":
            raise
        return pickle.dumps(("raised", (RuntimeError(value[1]), value[1])))


def _collect(pid: int, read_end: int, timeout_s: float | None) -> tuple[bytes, bool, int]:
    """Read the child's payload (killing it past `timeout_s`, if given) and reap it: (payload, killed, status)."""
    chunks, killed = [], False
    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    try:
        with os.fdopen(read_end, "rb") as pipe:
            while True:
                if deadline is not None:
                    left = deadline - time.monotonic()
                    if left <= 0 or not select.select([pipe], [], [], left)[0]:
                        os.kill(pid, signal.SIGKILL)
                        killed = True
                        break
                chunk = os.read(pipe.fileno(), 1 << 16)
                if not chunk:
                    break
                chunks.append(chunk)
    except BaseException:  # interrupted (Ctrl-C): the child must not outlive the parent
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        raise
    _, status = os.waitpid(pid, 0)
    return b"".join(chunks), killed, status


__all__ = ["fork_call", "in_child"]
