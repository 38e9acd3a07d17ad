"""How many CPU threads to train with: the cores this process may use that are free right now.

torch's default is one thread per core whether or not another job holds one. On a 2-core machine with one
core busy that was 5x slower (a DCAE epoch at 34 images/s against 181 with one thread: two threads take
turns on the one free core and wait for each other at every operator). So the default is the number of
cores in this process's affinity mask less the cores busy right now, rounded, at least 1.

"Right now" is the machine's CPU time over a quarter of a second (Linux: /proc/stat), not the 1-minute load
average: that lags by a minute, so a command that had just finished a stage on every core (`workbench demo`'s
planned images on 2 workers) saw its own finished workers as load and trained its DCAE on one of two idle
cores, at half the speed. Where /proc/stat cannot be read the load average is the fallback.

    cores, free = free_cores()   # e.g. (2, 1) with one other job running
"""

from __future__ import annotations

import os
import time

_SAMPLE_S = 0.25


def _cpu_times() -> tuple[float, float] | None:
    """(busy, total) jiffies of all CPUs since boot, from /proc/stat's first line; None where unreadable."""
    try:
        with open("/proc/stat") as f:
            fields = [float(v) for v in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    if len(fields) < 4:
        return None
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0.0)  # idle + iowait
    total = sum(fields[:8])  # user nice system idle iowait irq softirq steal (guest is inside user)
    return total - idle, total


def busy_cores(sample_s: float = _SAMPLE_S) -> float | None:
    """How many of the machine's CPUs were busy over the next `sample_s` seconds; None where unknown."""
    before = _cpu_times()
    if before is None:
        return None
    time.sleep(sample_s)
    after = _cpu_times()
    if after is None or after[1] <= before[1]:
        return None
    share = (after[0] - before[0]) / (after[1] - before[1])
    return share * (os.cpu_count() or 1)


def free_cores() -> tuple[int, int]:
    """(cores this process may run on, of which free now), free >= 1."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # macOS, Windows
        cores = os.cpu_count() or 1
    busy = busy_cores()
    if busy is None:
        try:
            busy = os.getloadavg()[0]
        except (AttributeError, OSError):  # Windows
            busy = 0.0
    return cores, max(1, min(cores, int(cores - busy + 0.5)))


def thread_line(device: str, threads: int, measured: tuple[int, int] | None = None) -> str:
    """The first line of training output: "training on cpu with 1 thread (1 of 2 cores free)".

    `measured`: the `free_cores()` the thread count was chosen from (None: --threads chose it). Passed in, not
    measured again: a second sample costs another quarter second and could disagree with the count chosen."""
    why = f"{measured[1]} of {measured[0]} cores free" if measured is not None else "--threads"
    return f"training on {device} with {threads} CPU thread{'' if threads == 1 else 's'} ({why})"
