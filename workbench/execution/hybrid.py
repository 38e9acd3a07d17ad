"""The hybrid policy: the learned policy while it is confident, the planner from where it stops."""

from __future__ import annotations

import numpy as np

from workbench.errors import UserError
from workbench.execution.learned import LearnedPolicy
from workbench.execution.planner import PlannerPolicy
from workbench.execution.policy import Action, Observation, Policy, Switch

# Thresholds are high quantiles of the signals on held-out demonstrations, fed the true inputs. In
# closed loop the signals run higher even where the policy works: measured 1.0-1.5x at a demonstrated
# position, 3-4x at a bowl far from every demonstration. The hand-over needs 2x for 3 ticks.
DEFAULT_MARGIN = 2.0
# The placement check: a bowl farther than this from every demonstrated position goes to the planner.
DEFAULT_MAX_OFFSET = 0.02


class HybridPolicy(Policy):
    """Learned while confident, the planner otherwise. Two checks hand the scoop to the planner:

    1. placement, at the first tick: the bowl, perceived in the crop, is farther than `max_offset`
       from every bowl position the LSTM was trained on (`demonstrated_xy`). The learned signals alone
       miss this case when the DCAE has seen bowls there (planned images) and the LSTM's replay of the
       demonstrated motion stays self-consistent while missing the bowl (measured at s4 and grid
       cell (0, 0) with an LSTM taught at s1).
    2. confidence, every tick: a signal (LSTM surprise, DCAE novelty) above `margin` x its calibrated
       threshold for `persistence` consecutive ticks (one noisy tick does not flip it).
    The planner then takes over from the current state and completes the scoop. Every switch is
    logged with its reason.

    Args:
        learned: a `LearnedPolicy`.
        planner: a `PlannerPolicy`.
        persistence: consecutive low-confidence ticks before the hand-over.
        margin: a signal counts as low confidence above `margin` x its threshold (see DEFAULT_MARGIN).
        demonstrated_xy: bowl positions (m) of the LSTM's training demonstrations; None skips check 1.
        max_offset: the placement check's limit, m.
    """

    name = "hybrid"

    def __init__(self, learned: LearnedPolicy, planner: PlannerPolicy, persistence: int = 3,
                 margin: float = DEFAULT_MARGIN, demonstrated_xy: list[tuple[float, float]] | None = None,
                 max_offset: float = DEFAULT_MAX_OFFSET):
        super().__init__()
        if persistence < 1:
            raise UserError(f"persistence must be at least 1 tick (got {persistence})")
        if margin <= 0 or max_offset <= 0:
            raise UserError(f"margin and max_offset must be positive (got {margin}, {max_offset})")
        self.learned, self.planner = learned, planner
        self.persistence, self.margin = persistence, margin
        self.demonstrated_xy = None if not demonstrated_xy else np.asarray(demonstrated_xy, dtype=float)
        self.max_offset = max_offset
        self.reset()

    def _placement_reason(self, observation: Observation) -> str | None:
        """Why the bowl's placement is outside what was demonstrated (None when it is inside)."""
        from workbench.perception.bowl import PerceptionError, locate_bowl

        if self.demonstrated_xy is None:
            return None
        try:
            estimate = locate_bowl(observation.rgb, observation.depth, self.planner.camera, bowl=self.planner.bowl)
        except PerceptionError:
            return None  # the planner would not find it either: leave it to the learned policy
        offsets = np.hypot(*(self.demonstrated_xy - np.asarray(estimate.xy)).T)
        if offsets.min() <= self.max_offset:
            return None
        return (f"bowl perceived at ({estimate.xy[0]:.3f}, {estimate.xy[1]:.3f}) m, {100 * offsets.min():.1f} cm "
                f"from the nearest demonstrated position (limit {100 * self.max_offset:.0f} cm)")

    def reset(self) -> None:
        self.learned.reset()
        self.planner.reset()
        self.switches = []
        self.mode = "learned"
        self._low_ticks = 0
        self._checked_placement = False

    def _hand_over(self, observation: Observation, reason: str) -> None:
        self.switches.append(Switch(observation.t, "learned", "planner", reason))
        self.mode = "planner"
        self.planner.reset()
        self.planner.start(observation)
        if self.planner.failure:
            self.switches.append(Switch(observation.t, "planner", "none", self.planner.failure))

    def act(self, observation: Observation) -> Action:
        if self.mode == "learned" and not self._checked_placement:
            self._checked_placement = True
            reason = self._placement_reason(observation)
            if reason is not None:
                self._hand_over(observation, reason)
        if self.mode == "learned":
            prediction = self.learned.predict(observation)
            ratios = prediction.confidence.ratios
            low = [k for k, r in ratios.items() if r > self.margin]
            self._low_ticks = self._low_ticks + 1 if low else 0
            info = {"confidence_ratio": prediction.confidence.ratio, "signals": dict(prediction.confidence.signals)}
            if self._low_ticks < self.persistence:
                return Action(np.asarray(prediction.next_joints, dtype=float), "learned",
                              done=observation.t >= self.learned.horizon_s, info=info)
            worst = max(low, key=ratios.get)
            self._hand_over(observation, f"{worst} above {self.margin:g}x its threshold for {self._low_ticks} "
                                         f"ticks (now {ratios[worst]:.2f}x)")
        action = self.planner.act(observation)
        return Action(action.joint_target, "planner", action.done, action.info)

    def close(self) -> None:
        self.planner.close()
