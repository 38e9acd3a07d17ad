"""The hybrid policy: the learned policy while it is confident, the planner from where it stops."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from learners.confidence import HandoverGate, force_magnitudes
from learners.episodes.spec import DEFAULT_RATE_HZ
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
# The force check: |filtered F| above this x the demonstrations' 0.99 quantile hands over at once (a
# contact harder than any demonstrated one is unfamiliar, and the protective stop is not far off).
DEFAULT_FORCE_MARGIN = 2.0


class HybridPolicy(Policy):
    """Learned while confident, the planner otherwise. Two checks hand the scoop to the planner:

    1. placement, at the first tick: the bowl, perceived in the crop, is farther than `max_offset`
       from every bowl position the LSTM was trained on (`demonstrated_xy`). The learned signals alone
       miss this case when the DCAE has seen bowls there (planned images) and the LSTM's replay of the
       demonstrated motion stays self-consistent while missing the bowl (measured at s4 and grid
       cell (0, 0) with an LSTM taught at s1).
    2. confidence, every tick, through a `learners.confidence.HandoverGate`: a signal (LSTM surprise,
       DCAE novelty) above `margin` x its calibrated threshold for `persistence` consecutive ticks (one
       noisy tick does not flip it).
    3. force, every tick: the observation's wrist force, low-passed (`learners.confidence.force_magnitudes`),
       above `force_margin` x the demonstrations' force threshold (the LSTM checkpoint's "force"
       calibration) for one tick: the learned policy presses harder than it was shown, before the
       protective stop (150 N) triggers. A checkpoint without it (trained before it existed) skips
       this check and says so in `notes` and `diagnostics()`.
    4. protective stop: a stop tripped while the learned policy was in control (an impact, faster than
       the 10 Hz signals) hands over at the next tick, from the backed-off pose.
    The planner then takes over from the current state and completes the scoop; with `hand_back_patience`
    set, a confidence hand-over (never a placement one) is undone after that many calm ticks below the
    low thresholds (the learned policy keeps being fed while the planner acts). Every switch is logged
    with its reason.

    Args:
        learned: a `LearnedPolicy`.
        planner: a `PlannerPolicy` (or any policy with its `camera`, `bowl`, `start(observation)` and
            `failure`).
        persistence: consecutive low-confidence ticks before the hand-over.
        margin: a signal counts as low confidence above `margin` x its threshold (see DEFAULT_MARGIN).
        demonstrated_xy: bowl positions (m) of the LSTM's training demonstrations; None skips check 1.
        max_offset: the placement check's limit, m.
        hand_back_patience: calm ticks before handing back to the learned policy; None (the default):
            once handed over, the planner finishes.
        locate: the placement check's bowl estimate, `locate(observation) -> (x, y) m or None` (not
            found); None: perception (`workbench.perception.bowl.locate_bowl`) through the planner's camera.
        force_margin: the force check's multiple of the calibrated force threshold.
    """

    name = "hybrid"

    def __init__(self, learned: LearnedPolicy, planner: PlannerPolicy, persistence: int = 3,
                 margin: float = DEFAULT_MARGIN, demonstrated_xy: list[tuple[float, float]] | None = None,
                 max_offset: float = DEFAULT_MAX_OFFSET, hand_back_patience: int | None = None,
                 locate: Callable[[Observation], tuple[float, float] | None] | None = None,
                 force_margin: float = DEFAULT_FORCE_MARGIN):
        super().__init__()
        if max_offset <= 0:
            raise UserError(f"max_offset must be positive (got {max_offset} m); e.g. {DEFAULT_MAX_OFFSET}")
        calibration = learned.predictor.calibration if hand_back_patience is not None else None
        self.gate = HandoverGate(calibration, patience=hand_back_patience, margin=margin, persistence=persistence)
        self.learned, self.planner = learned, planner
        self.demonstrated_xy = None if not demonstrated_xy else np.asarray(demonstrated_xy, dtype=float)
        self.max_offset = max_offset
        self.locate = locate or self._perceive_bowl
        force = learned.predictor.calibration.get("force")
        self.force_limit = None if force is None else force_margin * force.high  # N
        self.notes = [] if force is not None else [
            "the LSTM checkpoint has no force calibration (trained before it existed): the hybrid's force "
            "hand-over is off; retrain it with `workbench train lstm` to turn it on"]
        missing = [s for s in ("feature_novelty", "ensemble") if learned.predictor.calibration.get(s) is None]
        if missing:
            self.notes.append(
                f"the LSTM checkpoint has no {' or '.join(missing)} calibration (trained before they existed, or "
                f"with --ensemble 1): the hand-over does not watch {'them' if len(missing) > 1 else 'it'}; retrain "
                f"it with `workbench train lstm` to turn {'them' if len(missing) > 1 else 'it'} on")
        self.reset()

    @property
    def persistence(self) -> int:
        return self.gate.persistence

    @property
    def margin(self) -> float:
        return self.gate.margin

    def _perceive_bowl(self, observation: Observation) -> tuple[float, float] | None:
        from workbench.perception.bowl import PerceptionError, locate_bowl

        try:
            return locate_bowl(observation.rgb, observation.depth, self.planner.camera, bowl=self.planner.bowl).xy
        except PerceptionError:
            return None

    def _placement_reason(self, observation: Observation) -> str | None:
        """Why the bowl's placement is outside what was demonstrated (None when it is inside)."""
        if self.demonstrated_xy is None:
            return None
        xy = self.locate(observation)
        if xy is None:
            return None  # the planner would not find it either: leave it to the learned policy
        offsets = np.hypot(*(self.demonstrated_xy - np.asarray(xy, dtype=float)).T)
        if offsets.min() <= self.max_offset:
            return None
        return (f"bowl perceived at ({xy[0]:.3f}, {xy[1]:.3f}) m, {100 * offsets.min():.1f} cm "
                f"from the nearest demonstrated position (limit {100 * self.max_offset:.0f} cm)")

    def reset(self) -> None:
        self.learned.reset()
        self.planner.reset()
        self.gate.reset()
        self.switches = []
        self.mode = "learned"
        self._final = False  # a placement hand-over is never undone
        self._checked_placement = False
        self._wrenches: list[np.ndarray] = []

    def _hand_over(self, observation: Observation, reason: str) -> None:
        self.switches.append(Switch(observation.t, "learned", "planner", reason))
        self.mode = "planner"
        self.planner.reset()
        self.planner.start(observation)
        if self.planner.failure:
            self.switches.append(Switch(observation.t, "planner", "none", self.planner.failure))

    def _learned_action(self, observation: Observation, prediction) -> Action:
        info = {"confidence_ratio": prediction.confidence.ratio, "signals": dict(prediction.confidence.signals)}
        return Action(np.asarray(prediction.next_joints, dtype=float), "learned",
                      done=observation.t >= self.learned.horizon_s, info=info)

    def act(self, observation: Observation) -> Action:
        if self.mode == "learned" and not self._checked_placement:
            self._checked_placement = True
            reason = self._placement_reason(observation)
            if reason is not None:
                self._final = True
                self._hand_over(observation, reason)
        # With hand-back on, the learned policy keeps being fed while the planner acts, so its queue and
        # signals stay current; a placement hand-over is final.
        if self.mode == "learned" or (self.gate.patience is not None and not self._final):
            prediction = self.learned.predict(observation)
            self.gate.update(prediction.confidence)
            switch = self.gate.switched
            force_reason = self._force_reason(observation) if self.mode == "learned" else None
            if self.mode == "learned" and observation.protective_stops > 0:
                # An impact trips the stop between two ticks, before any 10 Hz signal can see it: the planner
                # takes over from the backed-off pose instead of letting the learned policy press again.
                force_reason = (f"protective stop during the learned scoop ({observation.protective_stops} so far): "
                                f"the planner takes over from the backed-off pose")
            if force_reason is not None:
                self._final = True
                self._hand_over(observation, force_reason)
            elif switch is not None and not switch.to_learner:
                self._hand_over(observation, switch.describe())
            elif switch is not None:
                self.switches.append(Switch(observation.t, "planner", "learned", switch.describe()))
                self.mode = "learned"
            if self.mode == "learned":
                return self._learned_action(observation, prediction)
        action = self.planner.act(observation)
        return Action(action.joint_target, "planner", action.done, action.info)

    def _force_reason(self, observation: Observation) -> str | None:
        """Why the wrist force is outside the demonstrations' range (None: inside, or not calibrated)."""
        if self.force_limit is None or observation.ft is None:
            return None
        self._wrenches.append(np.asarray(observation.ft, dtype=float))
        force = float(force_magnitudes(np.array(self._wrenches), DEFAULT_RATE_HZ)[-1])
        if force <= self.force_limit:
            return None
        return f"wrist force {force:.0f} N above {self.force_limit:.0f} N, the demonstrations' range"

    def diagnostics(self) -> dict:
        """The planner's (its bowl estimate and failure, when it perceived or planned), and `notes`."""
        info = self.planner.diagnostics()
        return {**info, "notes": list(self.notes)} if self.notes else info

    def close(self) -> None:
        self.planner.close()
