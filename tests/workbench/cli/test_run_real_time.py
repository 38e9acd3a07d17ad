"""`workbench run` reports the whole command's real-time factor: wall time since the process started."""

from __future__ import annotations

import time

from workbench.cli.run import seconds_since_start


def test_seconds_since_start_counts_from_the_process_start_and_grows():
    a = seconds_since_start()
    time.sleep(0.05)
    b = seconds_since_start()
    assert 0.0 < a < 3600.0
    assert b >= a + 0.03
