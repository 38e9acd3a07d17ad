"""`workbench run` reports the whole command's real-time factor: wall time since the process started."""

from __future__ import annotations

import subprocess
import sys
import time

from workbench.cli.run import seconds_since_start


def test_seconds_since_start_counts_from_the_process_start_and_grows():
    # A fresh process's count lies within the wall time its parent saw it run (plus /proc's 10 ms clock ticks):
    # an import-time or boot-time origin would fall outside.
    before = time.monotonic()
    out = subprocess.run([sys.executable, "-c", "from workbench.cli.run import seconds_since_start as s; print(s())"],
                         capture_output=True, text=True, check=True, timeout=120).stdout
    took = time.monotonic() - before
    assert 0.0 < float(out) <= took + 0.05
    a = seconds_since_start()
    time.sleep(0.05)
    assert seconds_since_start() >= a + 0.03
