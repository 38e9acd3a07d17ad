"""The payload check: weigh what the spoon carries on the wrist F/T once the learned scoop is over.

No learned signal foresees the learned policy's failures at held-out positions well (the best AUROC 0.67,
docs/results/grid_lstm/), but an empty spoon is plain to the wrist F/T once the arm holds still. The wrench
the robot senses is gravity-compensated for the spoon (`UR5Arm.read_ft`), so at rest its force is the
payload's weight: measured after the learned scoop, 20 grains read 0.088 N, 3 grains 0.0135 N and an empty
spoon under 1 mN (a grain weighs 4.4 mN). The hybrid therefore lifts the spoon `lift_m` straight up from where
the learned scoop left it (as the scoring lifts it: a scoop may end with the spoon still in the barley, whose
support the F/T would read as a payload: measured at grid_0_0 green/low, 61 mN weighed in the barley and 3
grains counted after the lift), holds it `hold_s`, averages |F| over the hold's last `window_s`, and hands the
scoop to the planner for a fresh one when the weight is below the success criterion's barley
(`SUCCESS_MIN_GRAINS` grains, 22 mN) or above what any spoonful weighs (`contact_n`: the spoon rests on
something, so the reading is not a weight).

The simulated sensor has no noise: a real wrist F/T resolves 10-60 mN, so on hardware the hold must be longer
(averaging n samples divides the noise by sqrt(n)) or the criterion a fuller spoon.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from workbench.sim.barley import GRAIN_MASS
from workbench.sim.outcome import SUCCESS_MIN_GRAINS

GRAVITY = 9.81  # m/s^2
GRAIN_WEIGHT_N = GRAIN_MASS * GRAVITY
# The planner's scoop after a failed learned one: 5.1-5.3 s from the ready pose (the full-grid comparison of
# record), longer from wherever the learned scoop ended; a retrying policy's episode gets this on top.
RETRY_S = 10.0


@dataclass(frozen=True)
class PayloadCheck:
    """When and how the spoon is weighed, and what counts as carrying barley.

    Attributes:
        lift_m: the spoon is first lifted this far straight up (0: weighed where the learned scoop ended).
        hold_s: the lifted pose is held this long (the servo settles, loose grains fall off) before the verdict.
        window_s: |F| is averaged over this last part of the hold.
        min_n: the lightest payload that passes, N (default: the success criterion's grains).
        contact_n: a reading above this is contact, not a payload, N (a heaped spoon is ~60 grains, 0.26 N).
    """

    lift_m: float = 0.05
    hold_s: float = 1.0
    window_s: float = 0.5
    min_n: float = SUCCESS_MIN_GRAINS * GRAIN_WEIGHT_N
    contact_n: float = 1.0

    def __post_init__(self):
        if self.lift_m < 0:
            raise ValueError(f"the payload check's lift_m must be >= 0 m (got {self.lift_m})")
        if not 0 < self.window_s <= self.hold_s:
            raise ValueError(f"the payload check needs 0 < window_s ({self.window_s}) <= hold_s ({self.hold_s})")
        if not 0 <= self.min_n < self.contact_n:
            raise ValueError(f"the payload check needs 0 <= min_n ({self.min_n}) < contact_n ({self.contact_n})")

    def in_window(self, held: float) -> bool:
        """Whether a reading `held` seconds into the hold counts towards the weight."""
        return held >= self.hold_s - self.window_s - 1e-6

    def over(self, held: float) -> bool:
        """Whether the hold is over `held` seconds after it began."""
        return held >= self.hold_s - 1e-6

    def reason(self, weight_n: float) -> str | None:
        """Why a spoon weighing `weight_n` (N) goes to the planner; None: it carries barley."""
        grains = weight_n / GRAIN_WEIGHT_N
        if weight_n > self.contact_n:
            return (f"the spoon is not free at the learned scoop's end: the wrist reads {weight_n:.2f} N, more than "
                    f"any spoonful ({self.contact_n:g} N): the planner scoops again")
        if weight_n < self.min_n:
            return (f"the spoon came up with {1000 * weight_n:.1f} mN (~{grains:.1f} grains), under the "
                    f"{1000 * self.min_n:.1f} mN of {SUCCESS_MIN_GRAINS} grains: the planner scoops again")
        return None

    def failure_score(self, weight_n: float) -> float:
        """How strongly a spoon weighing `weight_n` (N) says the scoop failed, as `reason` ranks it: lighter is
        worse, and a spoon that is not free (`contact_n`) the worst of all (for an AUROC)."""
        return 1.0 if weight_n > self.contact_n else -weight_n

    def stamp(self) -> dict:
        """What of the check determines a run (for a compare case's stamp)."""
        return {k: round(v, 6) for k, v in asdict(self).items()}


DEFAULT_PAYLOAD = PayloadCheck()


def weight(wrenches: list[np.ndarray]) -> float:
    """The payload's weight (N) from the wrist wrenches read during the window: the mean |F|."""
    return float(np.mean([np.linalg.norm(np.asarray(w, dtype=float)[:3]) for w in wrenches]))
