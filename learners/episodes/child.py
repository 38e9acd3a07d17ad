"""Run a function in a forked child with a time limit: for reading damaged HDF5 files, which can crash
libhdf5 or make it loop forever (with the GIL held, so no signal handler or thread can stop it in-process).
"""

from __future__ import annotations

import os
import pickle
import select
import signal
import time
from collections.abc import Callable
from typing import Any


def in_child(fn: Callable[[], Any], timeout_s: float) -> tuple[bool, Any]:
    """(True, fn()) computed in a forked child and pickled back; (False, reason) when the child ran past
    `timeout_s` seconds (then it is killed) or died. In-process where fork is unavailable (not POSIX). Fork
    from a single-threaded caller: the child inherits only the calling thread."""
    if not hasattr(os, "fork"):
        return True, fn()
    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns into the caller's code
        try:
            os.close(read_end)
            payload = pickle.dumps(fn())
            with os.fdopen(write_end, "wb") as out:
                out.write(payload)
        finally:
            os._exit(0)
    os.close(write_end)
    chunks, deadline, killed = [], time.monotonic() + timeout_s, False
    with os.fdopen(read_end, "rb") as pipe:
        while True:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([pipe], [], [], left)[0]:
                os.kill(pid, signal.SIGKILL)
                killed = True
                break
            chunk = os.read(pipe.fileno(), 1 << 16)
            if not chunk:
                break
            chunks.append(chunk)
    _, status = os.waitpid(pid, 0)
    if chunks and not killed and os.WIFEXITED(status):
        return True, pickle.loads(b"".join(chunks))
    return False, (f"HDF5 did not finish reading it in {timeout_s:g} s" if killed else "HDF5 crashed reading it")


__all__ = ["in_child"]
