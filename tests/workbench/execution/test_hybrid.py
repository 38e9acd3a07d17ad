"""The hybrid's hand-over logic and its gate modes on a stub predictor and a stub planner (no simulator, no
training), and the gate settings file make_policy reads."""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import pytest

from learners.confidence import Calibration, Confidence, Threshold
from workbench.errors import UserError
from workbench.execution.hybrid import HybridPolicy
from workbench.execution.learned import LearnedPolicy
from workbench.execution.payload import DEFAULT_PAYLOAD, GRAIN_WEIGHT_N, RETRY_S, PayloadCheck
from workbench.execution.policy import Action, Observation, Policy

RATE_HZ = 30.0
LEARNED_Q, PLANNER_Q = np.full(6, 0.1), np.full(6, -0.2)
CALIBRATION = Calibration((Threshold("surprise", 0.5, 0.2, 0.99, 0.9, 10),
                           Threshold("novelty", 2.0, 1.0, 0.99, 0.9, 10)))


@dataclass
class StubPrediction:
    next_joints: np.ndarray
    confidence: Confidence


class StubPredictor:
    """Replays a scripted surprise ratio per tick (novelty stays at a quarter of its threshold unless
    `novelty_ratios` scripts it too)."""

    calibration = CALIBRATION

    def __init__(self, surprise_ratios: list[float], novelty_ratios: list[float] | None = None):
        self.ratios, self.calls = list(surprise_ratios), 0
        self.novelty = list(novelty_ratios or [0.25])

    def reset(self) -> None:
        self.calls = 0

    def step(self, obs: dict) -> StubPrediction:
        assert obs["joint_pos"].shape == (6,)
        ratio = self.ratios[min(self.calls, len(self.ratios) - 1)]
        novelty = self.novelty[min(self.calls, len(self.novelty) - 1)]
        self.calls += 1
        return StubPrediction(LEARNED_Q, CALIBRATION.assess({"surprise": 0.5 * ratio, "novelty": 2.0 * novelty}))


class StubPlanner(Policy):
    """Records when it was started; always answers PLANNER_Q."""

    name = "planner"
    camera = None
    bowl = "yellow"
    lookahead_s = 0.1

    def __init__(self, failure: str | None = None, lift=None):
        super().__init__()
        self.starts: list[float] = []
        self.failure, self._failure = None, failure
        self.line, self.lifts = lift, []

    def lift(self, observation: Observation, rise: float):
        self.lifts.append((observation.t, rise))
        return self.line

    def reset(self) -> None:
        self.failure = None

    def start(self, observation: Observation) -> None:
        self.starts.append(observation.t)
        self.failure = self._failure

    def act(self, observation: Observation) -> Action:
        return Action(PLANNER_Q, self.name, done=False, info={"phase": "transit"})


def _obs(k: int, stops: int = 0) -> Observation:
    return Observation(k / RATE_HZ, np.zeros((130, 130, 3), np.uint8), np.zeros((130, 130), np.float32),
                       np.zeros(6), np.zeros(6), protective_stops=stops)


def _run(policy: HybridPolicy, ticks: int) -> list[Action]:
    policy.reset()
    return [policy.act(_obs(k)) for k in range(ticks)]


def _hybrid(ratios, **kw) -> tuple[HybridPolicy, StubPlanner, StubPredictor]:
    predictor = StubPredictor(ratios, kw.pop("novelty", None))
    planner = StubPlanner(kw.pop("failure", None))
    return HybridPolicy(LearnedPolicy(predictor), planner, **kw), planner, predictor


FAR = {"demonstrated_xy": [(0.5, 0.0)], "locate": lambda observation: (0.59, -0.09)}  # 9.5 cm from the demonstration


def test_defaults_are_the_confidence_gate_two_times_for_three_ticks_and_no_hand_back():
    hybrid, _, _ = _hybrid([1.0])
    assert (hybrid.margin, hybrid.persistence, hybrid.gate.patience) == (2.0, 3, None)
    assert hybrid.gate_mode == "confidence" and hybrid.signals is None
    assert hybrid.diagnostics()["gate"] == {"mode": "confidence", "margin": 2.0, "persistence": 3, "signals": None,
                                            "source": "arguments", "payload": PayloadCheck().stamp()}


def test_a_single_spike_or_a_signal_below_the_margin_never_hands_over():
    hybrid, planner, predictor = _hybrid([0.5, 9.0, 0.5, 3.0, 3.0, 0.5] + [1.99] * 30)
    actions = _run(hybrid, 36)
    assert hybrid.switches == [] and planner.starts == [] and predictor.calls == 36
    assert all(a.source == "learned" for a in actions)
    np.testing.assert_array_equal(actions[-1].joint_target, LEARNED_Q)
    assert actions[1].info["confidence_ratio"] == pytest.approx(9.0)


def test_persistent_low_confidence_hands_over_at_the_third_tick_and_the_planner_finishes():
    hybrid, planner, predictor = _hybrid([0.5, 0.5, 2.5, 3.0, 2.2, 0.1, 0.1, 0.1, 0.1, 0.1])
    actions = _run(hybrid, 10)
    assert [a.source for a in actions] == ["learned"] * 4 + ["planner"] * 6
    assert planner.starts == [pytest.approx(4 / RATE_HZ)]
    (switch,) = hybrid.switches
    assert (switch.t, switch.from_policy, switch.to_policy) == (pytest.approx(4 / RATE_HZ), "learned", "planner")
    assert switch.reason == "surprise above 2x its threshold for 3 ticks (now 2.20x: 1.1 vs threshold 0.5)"
    assert (switch.kind, switch.signal) == ("confidence", "surprise")
    np.testing.assert_array_equal(actions[-1].joint_target, PLANNER_Q)
    assert actions[-1].info == {"phase": "transit"}
    assert predictor.calls == 5  # no hand-back: the learned policy is not run once the planner has it
    hybrid.reset()  # a new episode starts in the learned policy's hands again
    assert hybrid.mode == "learned" and hybrid.switches == [] and hybrid.act(_obs(0)).source == "learned"


def test_a_planner_that_cannot_plan_is_logged_as_a_second_switch():
    hybrid, _, _ = _hybrid([3.0], persistence=1, failure="no bowl found")
    _run(hybrid, 2)
    assert [(s.from_policy, s.to_policy, s.reason) for s in hybrid.switches][1] == ("planner", "none", "no bowl found")
    assert [s.kind for s in hybrid.switches] == ["confidence", "planner_failure"]


def test_hand_back_after_calm_ticks_when_enabled():
    hybrid, planner, predictor = _hybrid([3.0, 3.0, 0.1, 0.1, 0.1], persistence=2, hand_back_patience=2)
    actions = _run(hybrid, 5)
    assert [a.source for a in actions] == ["learned", "planner", "planner", "learned", "learned"]
    assert [(s.from_policy, s.to_policy) for s in hybrid.switches] == [("learned", "planner"), ("planner", "learned")]
    assert hybrid.switches[1].reason.startswith("every signal below its low threshold for 2 ticks")
    assert [s.kind for s in hybrid.switches] == ["confidence", "hand_back"]
    assert predictor.calls == 5 and planner.starts == [pytest.approx(1 / RATE_HZ)]


@pytest.mark.parametrize(("perceived", "hands_over"), [((0.59, -0.09), True), ((0.51, 0.005), False), (None, False)])
@pytest.mark.parametrize("gate", ["placement", "both"])
def test_placement_check_hands_over_at_the_first_tick(perceived, hands_over, gate):
    hybrid, planner, predictor = _hybrid([0.5], demonstrated_xy=[(0.5, 0.0), (0.56, 0.0)], hand_back_patience=1,
                                         locate=lambda observation: perceived, gate=gate)
    actions = _run(hybrid, 4)
    if not hands_over:  # near a demonstration, or the bowl not found (the planner would not find it either)
        assert hybrid.switches == [] and {a.source for a in actions} == {"learned"}
        return
    (switch,) = hybrid.switches  # a placement hand-over is final, even with hand-back on and calm signals
    assert switch.t == 0.0 and planner.starts == [0.0] and predictor.calls == 0
    assert switch.reason == ("bowl perceived at (0.590, -0.090) m, 9.5 cm from the nearest demonstrated position "
                             "(limit 2 cm)")
    assert switch.kind == "placement"
    assert {a.source for a in actions} == {"planner"}


def test_the_confidence_gate_ignores_the_placement_rule():
    # The bowl is 9.5 cm from the demonstration, but the signals stay calm: the learned policy keeps the scoop.
    hybrid, planner, _ = _hybrid([0.5], gate="confidence", **FAR)
    assert {a.source for a in _run(hybrid, 6)} == {"learned"} and hybrid.switches == [] and planner.starts == []
    # ... and it is the signals that hand over, at the third tick above the margin.
    hybrid, _, _ = _hybrid([0.5, 3.0, 3.0, 3.0, 0.5], gate="confidence", **FAR)
    _run(hybrid, 6)
    assert [(s.t, s.kind) for s in hybrid.switches] == [(pytest.approx(3 / RATE_HZ), "confidence")]


def test_the_placement_gate_ignores_the_learned_signals():
    # Surprise 9x its threshold for every tick: the confidence gate would hand over at the third; here it never does.
    hybrid, planner, predictor = _hybrid([9.0], gate="placement", demonstrated_xy=[(0.5, 0.0)],
                                         locate=lambda observation: (0.505, 0.0))
    actions = _run(hybrid, 8)
    assert {a.source for a in actions} == {"learned"} and hybrid.switches == [] and predictor.calls == 8
    assert hybrid.gate.switches == []  # the gate was never fed


def test_both_runs_placement_then_the_signals():
    hybrid, _, _ = _hybrid([9.0], gate="both", demonstrated_xy=[(0.5, 0.0)], locate=lambda observation: (0.505, 0.0))
    _run(hybrid, 4)
    assert [s.kind for s in hybrid.switches] == ["confidence"]
    hybrid, _, _ = _hybrid([9.0], gate="both", **FAR)
    _run(hybrid, 4)
    assert [s.kind for s in hybrid.switches] == ["placement"]


@pytest.mark.parametrize("gate", ["confidence", "placement", "both"])
def test_a_protective_stop_hands_over_in_every_mode(gate):
    hybrid, _, _ = _hybrid([0.5], gate=gate, demonstrated_xy=[(0.5, 0.0)], locate=lambda observation: (0.5, 0.0))
    hybrid.reset()
    sources = [hybrid.act(_obs(k, stops=int(k >= 2))).source for k in range(4)]
    assert sources == ["learned", "learned", "planner", "planner"]
    assert [s.kind for s in hybrid.switches] == ["protective_stop"]


def test_the_gate_watches_only_the_selected_signals():
    # Novelty is 5x its threshold throughout, surprise calm: watching surprise alone, nothing hands over.
    hybrid, _, _ = _hybrid([0.5], novelty=[5.0], signals=["surprise"])
    assert {a.source for a in _run(hybrid, 6)} == {"learned"}
    hybrid, _, _ = _hybrid([0.5], novelty=[5.0], signals=["novelty", "surprise"])
    _run(hybrid, 6)
    assert [(s.kind, s.signal) for s in hybrid.switches] == [("confidence", "novelty")]
    assert hybrid.switches[0].reason.startswith("novelty above 2x its threshold for 3 ticks")
    with pytest.raises(ValueError, match="no ensemble calibration"):
        _hybrid([0.5], signals=["ensemble"])
    with pytest.raises(ValueError, match="cannot watch 'force'"):
        _hybrid([0.5], signals=["force"])
    with pytest.raises(ValueError, match="unknown gate"):
        _hybrid([0.5], gate="sometimes")


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="persistence must be at least 1"):
        _hybrid([1.0], persistence=0)
    with pytest.raises(ValueError, match="max_offset must be positive"):
        _hybrid([1.0], max_offset=0.0)


def test_gate_names_and_settings_files(tmp_path):
    from workbench.execution.build import default_policy_names, policy_names
    from workbench.execution.gate import GateSettings, gated_name, load_settings, settings_path, split_policy

    assert split_policy("hybrid") == ("hybrid", "confidence") and split_policy("hybrid-both") == ("hybrid", "both")
    assert split_policy("learned") == ("learned", None) and gated_name("hybrid", "placement") == "hybrid-placement"
    assert {"hybrid", "hybrid-placement", "hybrid-both", "learned", "planner"} <= set(policy_names())
    # hybrid-risk needs the LSTM's risk model: run when asked for, not by compare's default
    assert "hybrid-risk" in policy_names() and "hybrid-risk" not in default_policy_names()
    with pytest.raises(ValueError, match="unknown gate 'x'"):
        split_policy("hybrid-x")
    lstm = tmp_path / "lstm.pt"
    assert load_settings(lstm, "f" * 64) == GateSettings()  # no gate file: the defaults
    path = settings_path(lstm)
    assert path == tmp_path / "lstm.gate.json"
    path.write_text(json.dumps({"format": "scoop-workbench/gate", "lstm_fingerprint": "a" * 64, "margin": 2.5,
                                "persistence": 2, "signals": ["novelty"],
                                "validation": {"positions": ["grid4x4_0_0", "xy_0.51_0"]}}))
    settings = load_settings(lstm, "a" * 64)
    assert (settings.margin, settings.persistence, settings.signals) == (2.5, 2, ("novelty",))
    assert settings.selected_on == ("grid4x4_0_0", "xy_0.51_0") and settings.source == str(path)
    assert settings.stamp("placement") == {"mode": "placement"}
    assert settings.stamp("both") == {"mode": "both", "margin": 2.5, "persistence": 2, "signals": ["novelty"]}
    with pytest.raises(ValueError, match="selected for other LSTM weights"):
        load_settings(lstm, "b" * 64)
    path.write_text("{")
    with pytest.raises(ValueError, match="not a readable gate file"):
        load_settings(lstm)


def test_notes_name_the_learned_signals_an_old_checkpoint_lacks():
    hybrid, _, predictor = _hybrid([0.5])  # the stub's calibration has surprise and novelty only
    assert any("no feature_novelty or ensemble calibration" in n for n in hybrid.notes), hybrid.notes
    predictor.calibration = CALIBRATION.merged(Calibration(tuple(
        Threshold(s, 1.0, 0.5, 0.99, 0.9, 10, params={"quantity": "contact_force"} if s == "force" else {})
        for s in ("feature_novelty", "ensemble", "force"))))
    assert HybridPolicy(LearnedPolicy(predictor), StubPlanner()).notes == []


def test_run_refuses_a_gate_for_a_policy_without_one(capsys):
    from workbench.cli import main

    assert main(["run", "--policy", "learned", "--gate", "both", "--lstm", "x.pt"]) == 2
    assert "--gate applies to the hybrid policy, not to learned" in capsys.readouterr().err


def test_hand_back_is_refused_for_a_policy_without_a_hand_over():
    from workbench.execution.build import make_policy

    with pytest.raises(UserError, match="hand-back applies to the hybrid policy, not to planner"):
        make_policy("planner", camera=None, hand_back_patience=3)


def _pressing(k: int, newtons: float, quantity: str) -> Observation:
    """A tick whose slave feels a steady vertical ``newtons``: on its contact force as the loop filters it, or on
    the raw wrist F/T (sensor frame; the check takes |F|)."""
    force = np.array([0.0, 0.0, newtons])
    if quantity == "contact_force":
        return Observation(k / RATE_HZ, None, None, np.zeros(6), np.zeros(6), contact_force=force)
    return Observation(k / RATE_HZ, None, None, np.zeros(6), np.concatenate([force, np.zeros(3)]))


@pytest.mark.parametrize("quantity", ["contact_force", "wrist_ft"])
@pytest.mark.parametrize("newtons,hands_over", [(100.0, False), (130.0, True)])
def test_the_force_check_holds_the_learner_to_its_demonstrations_largest_press(newtons, hands_over, quantity):
    # Calibrated as train lstm does: the 0.99 quantile of every frame's |F| (7.2 N: most frames are free motion)
    # and the largest, 60 N. The limit is 2x the largest (120 N): 100 N, 14x the quantile, stays learned; 130 N
    # hands over at once, on force. The check reads the quantity the checkpoint
    # was calibrated on (a checkpoint from before the contact force's calibration says it reads the wrist F/T).
    hybrid, planner, predictor = _hybrid([0.5] * 80)
    params = {"quantity": quantity} if quantity == "contact_force" else {}
    predictor.calibration = CALIBRATION.merged(Calibration(
        (Threshold("force", 7.2, 3.0, 0.99, 0.9, 5000, "training", 4.0, 5.0, 60.0, params),)))
    hybrid = HybridPolicy(LearnedPolicy(predictor), planner)
    assert hybrid.force_limit == pytest.approx(120.0) and hybrid.diagnostics()["force_limit"] == pytest.approx(120.0)
    assert hybrid.force_quantity == quantity
    assert any("raw wrist F/T" in n for n in hybrid.notes) == (quantity == "wrist_ft")
    hybrid.reset()
    sources = [hybrid.act(_pressing(k, newtons, quantity)).source for k in range(60)]  # 2 s: the filter settles
    if not hands_over:
        assert hybrid.switches == [] and set(sources) == {"learned"}
        return
    (switch,) = hybrid.switches
    assert switch.kind == "force" and "above 120 N (2x the demonstrations' largest)" in switch.reason
    assert sources[-1] == "planner" and planner.starts


def test_a_force_margin_that_is_not_positive_is_refused():
    with pytest.raises(UserError, match="force_margin must be positive"):
        _hybrid([0.5], force_margin=0.0)


class StubLine:
    """A timed straight lift: from the learned scoop's last pose to LIFTED_Q over `duration` s."""

    def __init__(self, start: np.ndarray, duration: float = 0.5):
        self.start, self.duration = start, duration

    def sample(self, t: float) -> np.ndarray:
        return self.start + (LIFTED_Q - self.start) * min(t / self.duration, 1.0)


LIFTED_Q = np.full(6, 0.5)


def _weighed(newtons: float, gate: str = "confidence", ticks: int = 30, payload=DEFAULT_PAYLOAD, lift=None):
    """A hybrid whose learned scoop ends at 1 s, run at 10 Hz with the wrist reading a steady ``newtons`` (sensor
    frame, |F| the weight): its actions and the hybrid."""
    predictor, planner = StubPredictor([0.5]), StubPlanner(lift=lift)
    hybrid = HybridPolicy(LearnedPolicy(predictor, horizon_s=1.0), planner, gate=gate, payload=payload)
    hybrid.reset()
    actions = []
    for k in range(ticks):
        q = np.full(6, 0.01 * k)  # the arm still moving: the hold keeps the pose of the scoop's last tick
        wrench = np.array([0.0, newtons * 0.6, -newtons * 0.8, 0.0, 0.0, 0.0])
        actions.append(hybrid.act(Observation(k / 10, np.zeros((130, 130, 3), np.uint8),
                                              np.zeros((130, 130), np.float32), q, wrench)))
        if actions[-1].done:
            break
    return actions, hybrid, planner


def test_a_spoon_that_carries_barley_is_weighed_and_the_scoop_ends_learned():
    # 12 grains: the learned scoop ends at 1 s, the pose of that tick is held for the 1 s weighing, then done.
    actions, hybrid, planner = _weighed(12 * GRAIN_WEIGHT_N)
    assert [a.source for a in actions] == ["learned"] * 21
    assert actions[-1].done and not any(a.done for a in actions[:-1])
    assert [a.info.get("phase") for a in actions[10:]] == ["weigh"] * 11
    np.testing.assert_array_equal(actions[-1].joint_target, np.full(6, 0.1))
    assert hybrid.switches == [] and planner.starts == []
    assert hybrid.diagnostics()["payload_n"] == pytest.approx(12 * GRAIN_WEIGHT_N)
    assert hybrid.retry_seconds == RETRY_S and planner.lifts == [(1.0, 0.05)]  # no lift in reach: weighed in place


def test_the_spoon_is_lifted_straight_up_before_it_is_weighed():
    # The learned scoop may end in the barley, whose support the wrist reads as a payload: the planner's kinematics
    # give a straight 5 cm lift (0.5 s here), followed with the planner's lead of one period, then the 1 s hold.
    actions, hybrid, planner = _weighed(12 * GRAIN_WEIGHT_N, lift=StubLine(np.full(6, 0.1)))
    phases = [a.info.get("phase") for a in actions[10:]]
    assert phases == ["lift"] * 5 + ["weigh"] * 11 and actions[-1].done and hybrid.switches == []
    np.testing.assert_allclose(actions[10].joint_target, np.full(6, 0.1 + 0.4 * 0.2))  # 0.1 s into the 0.5 s line
    np.testing.assert_array_equal(actions[-1].joint_target, LIFTED_Q)


@pytest.mark.parametrize("newtons,says", [(0.0005, "came up with 0.5 mN"), (3 * GRAIN_WEIGHT_N, "~3.0 grains"),
                                          (4.0, "not free at the learned scoop's end")])
@pytest.mark.parametrize("gate", ["confidence", "payload"])
def test_an_empty_or_stuck_spoon_goes_to_the_planner_for_a_fresh_scoop(newtons, says, gate):
    actions, hybrid, planner = _weighed(newtons, gate=gate)
    assert [a.source for a in actions] == ["learned"] * 20 + ["planner"] * 10 and not any(a.done for a in actions)
    (switch,) = hybrid.switches
    assert (switch.kind, switch.from_policy, switch.to_policy) == ("payload", "learned", "planner")
    assert says in switch.reason and planner.starts == [pytest.approx(2.0)]
    assert hybrid.wants_images()  # the planner perceived the bowl in the crop of the tick it took over at


def test_the_payload_gate_leaves_the_learned_signals_alone_and_no_check_finishes_at_the_horizon():
    hybrid, _, _ = _hybrid([9.0], gate="payload")
    _run(hybrid, 10)
    assert hybrid.switches == [] and not hybrid.watches_signals and not hybrid.watches_placement
    actions, hybrid, planner = _weighed(0.0, payload=None)
    assert len(actions) == 11 and actions[-1].done and hybrid.switches == [] and hybrid.retry_seconds == 0.0
    assert "payload_n" not in hybrid.diagnostics()
    with pytest.raises(ValueError, match="0 < window_s"):
        PayloadCheck(window_s=2.0)


def _phase_risk(threshold: float = 0.5):
    """A risk model by hand: P(failure) = sigmoid(40 (t / 1 s) - 20), above 0.5 after half a second."""
    from learners.risk import FEATURES, RiskModel

    w = np.zeros((len(FEATURES), 1))
    w[FEATURES.index("phase"), 0] = 40.0
    return RiskModel(np.zeros(len(FEATURES)), np.ones(len(FEATURES)), [(w, np.array([-20.0]))], threshold,
                     {"horizon_s": 1.0})


def test_the_risk_gate_hands_over_once_the_learned_risk_passes_its_threshold():
    hybrid, planner, _ = _hybrid([0.5], gate="risk", risk=_phase_risk())
    actions = _run(hybrid, 20)
    first = next(k for k, a in enumerate(actions) if a.source == "planner")
    assert first == 16  # t = 0.533 s: the first tick with 40 t - 20 > 0
    assert [s.kind for s in hybrid.switches] == ["risk"] and "learned risk" in hybrid.switches[0].reason
    assert planner.starts == [pytest.approx(16 / RATE_HZ)]
    assert hybrid.last_risk > 0.5 and hybrid.gate_info()["risk_threshold"] == 0.5
    hybrid.close()


def test_the_risk_model_is_watched_only_by_the_risk_gate_and_the_risk_gate_needs_one():
    hybrid, _, _ = _hybrid([0.5], gate="confidence", risk=_phase_risk())
    assert all(a.source == "learned" for a in _run(hybrid, 20))
    with pytest.raises(UserError, match="workbench eval risk"):
        _hybrid([0.5], gate="risk")
    with pytest.raises(UserError, match="workbench eval risk"):
        _hybrid([0.5], gate="risk", risk=_phase_risk(threshold=None))
