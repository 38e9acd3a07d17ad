"""How many CPU threads to train with: the cores this process may use that are free right now.

torch's default is one thread per core whether or not another job holds one. On a 2-core machine with one
core busy that was 5x slower (a DCAE epoch at 34 images/s against 181 with one thread: two threads take
turns on the one free core and wait for each other at every operator). So the default is the number of
cores in this process's affinity mask less the 1-minute load average, rounded, at least 1.

    cores, free = free_cores()   # e.g. (2, 1) with one other job running
"""

from __future__ import annotations

import os


def free_cores() -> tuple[int, int]:
    """(cores this process may run on, of which free now), free >= 1."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # macOS, Windows
        cores = os.cpu_count() or 1
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):  # Windows
        load = 0.0
    return cores, max(1, min(cores, int(cores - load + 0.5)))


def thread_line(device: str, threads: int, chosen: bool) -> str:
    """The first line of training output: "training on cpu with 1 thread (1 of 2 cores free)"."""
    cores, free = free_cores()
    why = f"{free} of {cores} cores free" if chosen else "--threads"
    return f"training on {device} with {threads} CPU thread{'' if threads == 1 else 's'} ({why})"
