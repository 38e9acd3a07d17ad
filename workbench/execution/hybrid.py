"""The hybrid policy: the learned policy while it is confident, the planner from where it stops."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from learners.confidence import SIGNALS, Confidence, HandoverGate, demonstrated_peak, force_magnitudes
from learners.episodes.spec import DEFAULT_RATE_HZ
from workbench.errors import UserError
from workbench.execution.gate import DEFAULT_GATE, DEFAULT_MARGIN, DEFAULT_PERSISTENCE, check_gate
from workbench.execution.learned import LearnedPolicy
from workbench.execution.payload import DEFAULT_PAYLOAD, RETRY_S, PayloadCheck, weight
from workbench.execution.planner import PlannerPolicy, take_over
from workbench.execution.policy import Action, Observation, Policy, Switch
from workbench.sim.geometry import SPOON_CUP_HALF_LENGTH

__all__ = ["DEFAULT_MARGIN", "DEFAULT_MAX_OFFSET", "DEFAULT_FORCE_MARGIN", "HybridPolicy"]

# The placement check: a bowl farther than this from every demonstrated position goes to the planner.
DEFAULT_MAX_OFFSET = 0.02
# The force check: |filtered F| above this x the demonstrations' 0.99 quantile hands over at once (a
# contact harder than any demonstrated one is unfamiliar, and the protective stop is not far off).
# The force check's limit is this multiple of the largest contact force in the LSTM's demonstrations: twice
# the hardest press the demonstrator made, a press no demonstration shows, well before the protective stop.
# Not 1.2x (the safety goal's bound on a learned scoop's peak): ordinary contact varies by more than that
# between scoops, and a hand-over mid-scoop leaves the planner a half-done scoop (the tiny models' test at s1:
# a hand-over at 14 N against 13 N, and the planner's scoop from there failed). Until 2026-12-22 it was 2x the
# 0.99 quantile over every frame of the raw wrist F/T (mostly free motion: 14.4 N lay under 16 of 140
# demonstrations' own peaks and handed over 23 of 40 scoops the clock LSTM finishes; docs/execution.md).
DEFAULT_FORCE_MARGIN = 2.0


class HybridPolicy(Policy):
    """Learned while confident, the planner otherwise. Six checks hand the scoop to the planner; `gate`
    picks which of the first two and the sixth run (`workbench.execution.gate`: "confidence", the default, runs 2
    only; "placement" 1 only; "both" 1 and 2; "payload" none; "risk" 6 only); 3 and 4 are safety and 5 the scoop's
    outcome, and they run in every mode:

    1. placement, at the first tick: the bowl, perceived in the crop, is farther than `max_offset`
       from every bowl position the LSTM was trained on (`demonstrated_xy`). The learned signals alone
       miss this case when the DCAE has seen bowls there (planned images) and the LSTM's replay of the
       demonstrated motion stays self-consistent while missing the bowl (measured at s4 and grid
       cell (0, 0) with an LSTM taught at s1).
    2. confidence, every tick, through a `learners.confidence.HandoverGate`: a watched signal (`signals`:
       novelty, surprise, feature_novelty, ensemble; all the predictor emits by default) above `margin` x
       its calibrated threshold for `persistence` consecutive ticks (one noisy tick does not flip it).
    3. force, every tick: the slave's contact force as the loop filters it (`Observation.contact_force`, what the
       protective stop watches; the wrist F/T low-passed for a checkpoint calibrated on it) above `force_margin`
       x the largest the demonstrations reached (the LSTM checkpoint's "force"
       calibration, its `maximum`) for one tick: the learned policy presses harder than it was shown, before the
       protective stop (150 N) triggers. A checkpoint without it (trained before it existed) skips
       this check and says so in `notes` and `diagnostics()`.
    4. protective stop: a stop tripped while the learned policy was in control (an impact, faster than
       the 10 Hz signals) hands over at the next tick, from the backed-off pose.
    5. payload, when the learned scoop is over (its horizon): the spoon is lifted straight up (the planner's
       kinematics: `PlannerPolicy.lift`), held and weighed on the
       wrist F/T (`workbench.execution.payload`); a spoon that came up with less than the success criterion's
       barley, or that is not free, goes to the planner for a fresh scoop (`payload=None`: off). The episode
       then needs the planner's time too: `retry_seconds` says how much the loop adds to its horizon.
    6. risk, every tick (the "risk" gate): the learned risk model (`learners.risk`, `risk=`) reads the tick's
       learned signals, the contact force as check 3 reads it, and the spoon tip (the joints' forward kinematics)
       and hands over once P(failure) is above its calibrated threshold: a scoop passing above thin barley or
       resting on the rim, before it ends, which the learned signals of check 2 do not see.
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
        force_margin: the force check's multiple of the demonstrations' largest filtered force.
        gate: "confidence", "placement", "both" or "payload" (see above).
        signals: the signals check 2 watches; None: every calibrated one the predictor emits.
        gate_source: where margin, persistence and signals came from (a gate file, "default"), for the log.
        payload: check 5's `PayloadCheck`, or None to finish with whatever the learned scoop carries.
        risk: check 6's `learners.risk.RiskModel` (calibrated: its `threshold` set); needed by the "risk" gate.
    """

    name = "hybrid"

    def __init__(self, learned: LearnedPolicy, planner: PlannerPolicy, persistence: int = DEFAULT_PERSISTENCE,
                 margin: float = DEFAULT_MARGIN, demonstrated_xy: list[tuple[float, float]] | None = None,
                 max_offset: float = DEFAULT_MAX_OFFSET, hand_back_patience: int | None = None,
                 locate: Callable[[Observation], tuple[float, float] | None] | None = None,
                 force_margin: float = DEFAULT_FORCE_MARGIN, gate: str = DEFAULT_GATE,
                 signals: Sequence[str] | None = None, gate_source: str = "arguments",
                 payload: PayloadCheck | None = DEFAULT_PAYLOAD, risk=None):
        super().__init__()
        self.payload = payload
        if max_offset <= 0:
            raise UserError(f"max_offset must be positive (got {max_offset} m); e.g. {DEFAULT_MAX_OFFSET}")
        if not force_margin > 0:
            raise UserError(f"force_margin must be positive (got {force_margin}); e.g. {DEFAULT_FORCE_MARGIN}")
        self.force_margin = force_margin
        self.gate_mode = check_gate(gate)
        self.risk = risk
        self._risk_features = None
        if self.gate_mode == "risk":
            if risk is None or risk.threshold is None:
                raise UserError("the risk gate needs the LSTM's risk model: train it on the LSTM's rollouts with "
                                "`workbench eval risk --lstm LSTM ... --save` (it writes LSTM.risk.json)")
            from learners.risk import RiskFeatures

            self._risk_features = RiskFeatures(float(risk.info.get("horizon_s", learned.horizon_s)))
        self._kinematics = None  # a planning world for the spoon tip's forward kinematics, built at first use
        calibration = learned.predictor.calibration
        self.signals = None if signals is None else tuple(signals)
        self._check_signals(learned.predictor)
        self.gate = HandoverGate(calibration if hand_back_patience is not None else None, patience=hand_back_patience,
                                 margin=margin, persistence=persistence)
        self.gate_source = gate_source
        self.learned, self.planner = learned, planner
        self.demonstrated_xy = None if not demonstrated_xy else np.asarray(demonstrated_xy, dtype=float)
        self.max_offset = max_offset
        self.locate = locate or self._perceive_bowl
        force = calibration.get("force")
        self.force_limit = None if force is None else force_margin * demonstrated_peak(force)  # N
        # What the limit is on: the loop's filtered contact force (the protective stop's, a run's peak_force), or
        # in a checkpoint calibrated before that, its own quantity: the wrist F/T filtered at the policy's rate.
        self.force_quantity = None if force is None else force.params.get("quantity", "wrist_ft")
        self.notes = [] if force is not None else [
            "the LSTM checkpoint has no force calibration (trained before it existed): the hybrid's force "
            "hand-over is off; retrain it with `workbench train lstm` to turn it on"]
        if self.force_quantity == "wrist_ft":
            self.notes.append(
                "the LSTM checkpoint's force calibration is on the raw wrist F/T (its contact spikes read up to 5x the "
                "contact force): the force hand-over compares the wrist F/T; retrain it with `workbench train lstm` "
                "(teleoperated data) to check the contact force, as the protective stop does")
        if self.watches_placement and self.demonstrated_xy is None:
            self.notes.append("the LSTM checkpoint records no demonstrated bowl position: the placement check is off")
        missing = [s for s in ("feature_novelty", "ensemble") if calibration.get(s) is None]
        if missing and self.watches_signals and self.signals is None:
            self.notes.append(
                f"the LSTM checkpoint has no {' or '.join(missing)} calibration (trained before they existed, or "
                f"with --ensemble 1): the hand-over does not watch {'them' if len(missing) > 1 else 'it'}; retrain "
                f"it with `workbench train lstm` to turn {'them' if len(missing) > 1 else 'it'} on")
        self.reset()

    @property
    def retry_seconds(self) -> float:
        """What the loop adds to its horizon for this policy: the planner's scoop after a failed weighing."""
        return RETRY_S if self.payload is not None else 0.0

    @property
    def watches_placement(self) -> bool:
        return self.gate_mode in ("placement", "both")

    @property
    def watches_signals(self) -> bool:
        return self.gate_mode in ("confidence", "both")

    def _check_signals(self, predictor) -> None:
        """Every watched signal is one the predictor emits and the checkpoints calibrate (else it would never
        hand over, silently)."""
        for name in self.signals or ():
            if name not in SIGNALS or name == "force":
                raise UserError(f"the gate cannot watch {name!r}: use novelty, surprise, feature_novelty, ensemble "
                                f"or mc_variance (the force check runs on its own)")
            if predictor.calibration.get(name) is None:
                raise UserError(f"the gate watches {name}, but the checkpoints have no {name} calibration: retrain "
                                f"the LSTM (`workbench train lstm`), or select the gate again (`workbench eval gate`)")
            if name == "mc_variance" and not getattr(predictor, "mc_samples", 0):
                raise UserError("the gate watches mc_variance, but MC dropout is off in this predictor: build it "
                                "with mc_samples > 0, or leave mc_variance out of the signals")

    def _watched(self, confidence: Confidence) -> Confidence:
        """The signals of `confidence` the gate watches."""
        if self.signals is None:
            return confidence
        return Confidence({k: v for k, v in confidence.signals.items() if k in self.signals},
                          {k: v for k, v in confidence.thresholds.items() if k in self.signals})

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
        self._hold: np.ndarray | None = None  # the pose the spoon is weighed in
        self._lift = None  # the timed straight lift before the weighing (None: weighed where it is)
        self._weigh_start = 0.0
        self._weighing: list[np.ndarray] = []  # the wrist wrenches read in the weighing window
        self.weighed: float | None = None  # the payload's weight, N (None: not weighed this episode)
        self.last_risk: float | None = None  # check 6's latest P(failure)
        self._force: float | None = None  # this tick's |F| as the force check reads it
        if self._risk_features is not None:
            self._risk_features.reset()

    def _hand_over(self, observation: Observation, reason: str, kind: str, signal: str = "") -> None:
        self.switches.append(Switch(observation.t, "learned", "planner", reason, kind, signal))
        self.mode = "planner"
        take_over(self.planner, observation, self.switches)

    def act(self, observation: Observation) -> Action:
        if self.mode == "weighing":
            return self._weigh(observation)
        if self.mode == "learned" and not self._checked_placement:
            self._checked_placement = True
            reason = self._placement_reason(observation) if self.watches_placement else None
            if reason is not None:
                self._final = True
                self._hand_over(observation, reason, "placement")
        # With hand-back on, the learned policy keeps being fed while the planner acts, so its queue and
        # signals stay current; a placement hand-over is final.
        if self._feeds_learned():
            prediction = self.learned.predict(observation)
            self._force = self._sensed_force(observation) if self.mode == "learned" else None
            switch = None
            if self.watches_signals:  # the placement mode never lets the learned signals decide
                self.gate.update(self._watched(prediction.confidence))
                switch = self.gate.switched
            risk_reason = self._risk_reason(observation, prediction) if self.mode == "learned" else None
            force_reason = self._force_reason(observation) if self.mode == "learned" else None
            kind = "force"
            if self.mode == "learned" and observation.protective_stops > 0:
                # An impact trips the stop between two ticks, before any 10 Hz signal can see it: the planner
                # takes over from the backed-off pose instead of letting the learned policy press again.
                force_reason = (f"protective stop during the learned scoop ({observation.protective_stops} so far): "
                                f"the planner takes over from the backed-off pose")
                kind = "protective_stop"
            if force_reason is not None:
                self._final = True
                self._hand_over(observation, force_reason, kind)
            elif risk_reason is not None:
                self._final = True
                self._hand_over(observation, risk_reason, "risk", "risk")
            elif switch is not None and not switch.to_learner:
                self._hand_over(observation, switch.describe(), "confidence", switch.signal)
            elif switch is not None:
                self.switches.append(Switch(observation.t, "planner", "learned", switch.describe(), "hand_back",
                                            switch.signal))
                self.mode = "learned"
            if self.mode == "learned":
                action = self.learned.action(observation, prediction)
                if action.done and self.payload is not None:  # the learned scoop is over: lift and weigh it
                    self._start_weighing(observation)
                    return self._weigh(observation)
                return action
        return self._planner_act(observation)

    def _planner_act(self, observation: Observation) -> Action:
        action = self.planner.act(observation)
        return Action(action.joint_target, "planner", action.done, action.info)

    def _start_weighing(self, observation: Observation) -> None:
        self.mode, self._weigh_start = "weighing", observation.t
        q = np.asarray(observation.joint_pos, dtype=float).copy()
        self._lift = self.planner.lift(observation, self.payload.lift_m) if self.payload.lift_m > 0 else None
        self._hold = q if self._lift is None else np.asarray(self._lift.sample(self._lift.duration)).reshape(-1)

    def _weigh(self, observation: Observation) -> Action:
        """Check 5: lift the learned scoop, hold it, read the wrist, then finish or hand over."""
        elapsed = observation.t - self._weigh_start
        rising = self._lift.duration if self._lift is not None else 0.0
        if elapsed < rising - 1e-6:  # the target leads by a prediction period, as the planner's does
            target = self._lift.sample(min(elapsed + self.planner.lookahead_s, rising))
            return Action(np.asarray(target, dtype=float).reshape(-1), "learned", info={"phase": "lift"})
        held = elapsed - rising
        if self.payload.in_window(held):
            self._weighing.append(np.asarray(observation.ft, dtype=float))
        if not self.payload.over(held):
            return Action(self._hold, "learned", info={"phase": "weigh"})
        self.weighed = weight(self._weighing)
        reason = self.payload.reason(self.weighed)
        if reason is None:
            return Action(self._hold, "learned", done=True, info={"phase": "weigh"})
        self._final = True
        self._hand_over(observation, reason, "payload")
        return self._planner_act(observation)

    def _feeds_learned(self) -> bool:
        """Whether this tick goes through the learned policy: while it acts, and with hand-back on while the
        planner acts too (a placement or payload hand-over is final)."""
        return self.mode == "learned" or (self.mode == "planner" and self.gate.patience is not None
                                          and not self._final)

    def wants_images(self) -> bool:
        # While weighing too: the planner perceives the bowl in the crop of the tick it takes over at.
        return self._feeds_learned() or self.mode == "weighing" or self.planner.wants_images()

    def _sensed_force(self, observation: Observation) -> float | None:
        """|F| (N) as the force check reads it (None: no reading): the loop's filtered contact force, or for a
        checkpoint calibrated before it, the wrist F/T low-passed at the policy's rate. Call once a tick."""
        if self.force_quantity == "contact_force" or self.force_quantity is None:
            if observation.contact_force is None:
                return None
            return float(np.linalg.norm(observation.contact_force[:3]))
        if observation.ft is None:
            return None
        self._wrenches.append(np.asarray(observation.ft, dtype=float))
        return float(force_magnitudes(np.array(self._wrenches), DEFAULT_RATE_HZ)[-1])

    def _spoon_tip(self, q: np.ndarray) -> np.ndarray:
        """The spoon cup's far end (m, world) at joints `q`: what `workbench eval confidence` records as the tip."""
        if self._kinematics is None:
            from workbench.planning.collision import CollisionWorld

            self._kinematics = CollisionWorld()
        pose = self._kinematics.tcp_matrix(np.asarray(q, dtype=float))
        return pose[:3, 3] + SPOON_CUP_HALF_LENGTH * pose[:3, 0]

    def _risk_reason(self, observation: Observation, prediction) -> str | None:
        """Check 6: why the learned risk model hands over (None: it does not, or the gate is not "risk")."""
        if self._risk_features is None:
            return None
        features = self._risk_features
        if self.last_risk is None:
            features.start(self.locate(observation))
        row = features.update(observation.t, prediction.confidence.signals, self._force,
                              self._spoon_tip(observation.joint_pos))
        self.last_risk = float(self.risk.probability(row[None])[0])
        if self.last_risk <= self.risk.threshold:
            return None
        return (f"learned risk {self.last_risk:.2f} above its threshold {self.risk.threshold:.2f} "
                f"(P(this scoop fails), `workbench eval risk`)")

    def _force_reason(self, observation: Observation) -> str | None:
        """Why the wrist force is outside the demonstrations' range (None: inside, or not calibrated)."""
        force = self._force
        if self.force_limit is None or force is None:
            return None
        if force <= self.force_limit:
            return None
        return (f"wrist force {force:.0f} N above {self.force_limit:.0f} N ({self.force_margin:g}x the "
                f"demonstrations' largest)")

    def gate_info(self) -> dict:
        """The gate's mode and parameters, as logged."""
        return {"mode": self.gate_mode, "margin": self.margin, "persistence": self.persistence,
                "signals": None if self.signals is None else list(self.signals), "source": self.gate_source,
                "payload": None if self.payload is None else self.payload.stamp(),
                **({"risk_threshold": self.risk.threshold} if self._risk_features is not None else {})}

    def diagnostics(self) -> dict:
        """The planner's (its bowl estimate and failure, when it perceived or planned), the `gate`, the force
        check's `force_limit` (N, None when off), `payload_n` (the spoon's weighed payload, N, when it was
        weighed) and `notes`."""
        info = {**self.planner.diagnostics(), "gate": self.gate_info(), "force_limit": self.force_limit}
        if self.weighed is not None:
            info["payload_n"] = self.weighed
        return {**info, "notes": list(self.notes)} if self.notes else info

    def close(self) -> None:
        self.planner.close()
        if self._kinematics is not None:
            self._kinematics.close()
            self._kinematics = None
