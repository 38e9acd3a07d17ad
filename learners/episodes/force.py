"""The contact force's low-pass: the one first-order filter every reader of the slave's wrist force uses.

The protective stop (`workbench.sim.safety.ForceGuard`, every physics step), the force reflected to the
master and recorded as `obs/reflected_force` (`workbench.teleop.bilateral`), the `force` confidence signal
of recorded wrenches (`learners.confidence.force_magnitudes`) and the run video's force bar
(`workbench.viz.cell_video`) all filter through `LowPass` at `FORCE_CUTOFF_HZ`, so a force of N newtons
means the same in a stop, a recording, a calibration and a video. It lives in the episode contract
because it defines what `obs/reflected_force` holds and both `learners` and `workbench` need it
(`learners` never imports `workbench`), as `errors` does.

    contact = LowPass()                      # 5 Hz, 3 components (Fx, Fy, Fz)
    f = contact.update(wrench[:3], dt)       # after every sample, dt seconds after the last
"""

from __future__ import annotations

import math

import numpy as np

# 5 Hz: at 15 Hz the stiff spoon-bowl contact chattered through teleoperation's force reflection; the
# protective stop took the same filter, as the raw reading also carries the payload's inertia.
FORCE_CUTOFF_HZ = 5.0


class LowPass:
    """A first-order (RC) low-pass at `cutoff_hz` of a `size`-component signal, discretised per sample:

        value += dt / (RC + dt) * (sample - value),  RC = 1 / (2 pi cutoff_hz)

    `dt` (s) may change from one sample to the next (a video's frames). `value` starts at zero.
    """

    def __init__(self, cutoff_hz: float = FORCE_CUTOFF_HZ, size: int = 3):
        self.rc = 1.0 / (2 * math.pi * cutoff_hz)
        self.value = np.zeros(size)

    def gain(self, dt: float) -> float:
        """The share of a new sample taken after `dt` seconds."""
        return dt / (self.rc + dt)

    def update(self, sample, dt: float) -> np.ndarray:
        """Take one sample (`size`,) `dt` seconds after the last; the filtered value (the state itself)."""
        self.value += self.gain(dt) * (np.asarray(sample, dtype=float) - self.value)
        return self.value

    def reset(self) -> None:
        """Back to zero."""
        self.value = np.zeros(len(self.value))


__all__ = ["FORCE_CUTOFF_HZ", "LowPass"]
