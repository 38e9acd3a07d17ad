"""Real-time pacing for people at the controls: simulated time follows the wall clock.

The physics runs as fast as it can; a person needs a held key to mean the same distance every second.
`RealTimePacer.pace(sim_t)` sleeps while the simulation is ahead of the wall clock. When the physics
cannot keep up it does not sleep, and it never lets the simulation catch up in a burst later (the lag
is dropped once it exceeds `max_lag_s`); it measures the real-time factor it achieves (simulated
seconds per wall second over the last `window_s`) and says so. Scripted and replayed demonstrations
are not paced: they run as fast as the physics allows.

    pacer = RealTimePacer(log=print)
    for step in range(n):
        ...physics step...
        pacer.pace((step + 1) * dt)
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable


class RealTimePacer:
    """Keeps simulated time on the wall clock.

    Args:
        clock: seconds, monotonic (tests inject a fake one); sleep: blocks for that many seconds.
        window_s: wall seconds over which the achieved real-time factor is measured.
        slow_below: a factor under this counts as "cannot keep up".
        max_lag_s: lag (simulation behind the wall clock) dropped rather than caught up.
        log: receives one line when the physics falls behind, then at most every `log_every_s`.
    """

    def __init__(self, clock: Callable[[], float] = time.perf_counter, sleep: Callable[[float], None] = time.sleep,
                 window_s: float = 2.0, slow_below: float = 0.9, max_lag_s: float = 0.25,
                 log: Callable[[str], None] | None = None, log_every_s: float = 10.0):
        self.clock, self.sleep = clock, sleep
        self.window_s, self.slow_below, self.max_lag_s = window_s, slow_below, max_lag_s
        self.log, self.log_every_s = log, log_every_s
        self._origin: float | None = None  # wall time at which sim time 0 is due
        self._start_wall = self._start_sim = 0.0
        self._samples: deque[tuple[float, float]] = deque()
        self._last_log = -float("inf")
        self.slept = 0.0
        self.sim_t = 0.0
        self.slow_seconds = 0.0  # wall seconds spent below `slow_below`
        self.lines: list[str] = []

    def start(self, sim_t: float = 0.0) -> None:
        now = self.clock()
        self._origin = now - sim_t
        self._start_wall, self._start_sim = now, sim_t
        self._samples.clear()
        self._samples.append((now, sim_t))
        self.sim_t = sim_t

    def pace(self, sim_t: float) -> None:
        """Call after each physics step with the simulated time reached; sleeps while ahead."""
        if self._origin is None:
            self.start(sim_t)
            return
        ahead = sim_t - (self.clock() - self._origin)
        if ahead > 0:
            self.sleep(ahead)
            self.slept += ahead
        elif -ahead > self.max_lag_s:  # behind: start again from here, no catch-up burst
            self._origin = self.clock() - sim_t
        now = self.clock()
        previous_wall = self._samples[-1][0]
        self._samples.append((now, sim_t))
        while len(self._samples) > 2 and now - self._samples[0][0] > self.window_s:
            self._samples.popleft()
        self.sim_t = sim_t
        if self.behind:
            self.slow_seconds += now - previous_wall
            if self.log is not None and now - self._last_log >= self.log_every_s:
                self._last_log = now
                self._say(f"the physics cannot keep up with real time: {self.factor:.2f}x real time "
                          f"(t = {sim_t:.1f} s simulated)")

    def _say(self, line: str) -> None:
        self.lines.append(line)
        if self.log is not None:
            self.log(line)

    @property
    def factor(self) -> float:
        """Achieved real-time factor over the last `window_s` (simulated / wall seconds; 1 = real time)."""
        if not self._samples:
            return 1.0
        (w0, s0), (w1, s1) = self._samples[0], self._samples[-1]
        return (s1 - s0) / (w1 - w0) if w1 > w0 else 1.0

    @property
    def overall_factor(self) -> float:
        """Achieved real-time factor since `start`."""
        wall = self._samples[-1][0] - self._start_wall if self._samples else 0.0
        return (self.sim_t - self._start_sim) / wall if wall > 0 else 1.0

    @property
    def behind(self) -> bool:
        """True when the recent factor is under `slow_below` (after the first full window)."""
        if not self._samples or self._samples[-1][0] - self._samples[0][0] < 0.5 * self.window_s:
            return False
        return self.factor < self.slow_below

    def status(self) -> str:
        """One short line for the window."""
        if self.behind:
            return f"SLOWER THAN REAL TIME: {self.factor:.2f}x (the physics cannot keep up)"
        return f"real time ({self.factor:.2f}x)"

    def summary(self) -> str:
        return (f"paced to real time: achieved {self.overall_factor:.2f}x overall, "
                f"{self.slow_seconds:.1f} s below {self.slow_below:g}x")


__all__ = ["RealTimePacer"]
