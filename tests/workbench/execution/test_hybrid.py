"""The hybrid's hand-over logic on a stub predictor and a stub planner (no simulator, no training)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from learners.confidence import Calibration, Confidence, Threshold
from workbench.execution.hybrid import HybridPolicy
from workbench.execution.learned import LearnedPolicy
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
    """Replays a scripted surprise ratio per tick (novelty stays at a quarter of its threshold)."""

    calibration = CALIBRATION

    def __init__(self, surprise_ratios: list[float]):
        self.ratios, self.calls = list(surprise_ratios), 0

    def reset(self) -> None:
        self.calls = 0

    def step(self, obs: dict) -> StubPrediction:
        assert obs["joint_pos"].shape == (6,)
        ratio = self.ratios[min(self.calls, len(self.ratios) - 1)]
        self.calls += 1
        return StubPrediction(LEARNED_Q, CALIBRATION.assess({"surprise": 0.5 * ratio, "novelty": 0.5}))


class StubPlanner(Policy):
    """Records when it was started; always answers PLANNER_Q."""

    name = "planner"
    camera = None
    bowl = "yellow"

    def __init__(self, failure: str | None = None):
        super().__init__()
        self.starts: list[float] = []
        self.failure, self._failure = None, failure

    def reset(self) -> None:
        self.failure = None

    def start(self, observation: Observation) -> None:
        self.starts.append(observation.t)
        self.failure = self._failure

    def act(self, observation: Observation) -> Action:
        return Action(PLANNER_Q, self.name, done=False, info={"phase": "transit"})


def _obs(k: int) -> Observation:
    return Observation(k / RATE_HZ, np.zeros((130, 130, 3), np.uint8), np.zeros((130, 130), np.float32),
                       np.zeros(6), np.zeros(6))


def _run(policy: HybridPolicy, ticks: int) -> list[Action]:
    policy.reset()
    return [policy.act(_obs(k)) for k in range(ticks)]


def _hybrid(ratios, **kw) -> tuple[HybridPolicy, StubPlanner, StubPredictor]:
    predictor, planner = StubPredictor(ratios), StubPlanner(kw.pop("failure", None))
    return HybridPolicy(LearnedPolicy(predictor), planner, **kw), planner, predictor


def test_defaults_are_two_times_for_three_ticks_and_no_hand_back():
    hybrid, _, _ = _hybrid([1.0])
    assert (hybrid.margin, hybrid.persistence, hybrid.gate.patience) == (2.0, 3, None)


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
    np.testing.assert_array_equal(actions[-1].joint_target, PLANNER_Q)
    assert actions[-1].info == {"phase": "transit"}
    assert predictor.calls == 5  # no hand-back: the learned policy is not run once the planner has it
    hybrid.reset()  # a new episode starts in the learned policy's hands again
    assert hybrid.mode == "learned" and hybrid.switches == [] and hybrid.act(_obs(0)).source == "learned"


def test_a_planner_that_cannot_plan_is_logged_as_a_second_switch():
    hybrid, _, _ = _hybrid([3.0], persistence=1, failure="no bowl found")
    _run(hybrid, 2)
    assert [(s.from_policy, s.to_policy, s.reason) for s in hybrid.switches][1] == ("planner", "none", "no bowl found")


def test_hand_back_after_calm_ticks_when_enabled():
    hybrid, planner, predictor = _hybrid([3.0, 3.0, 0.1, 0.1, 0.1], persistence=2, hand_back_patience=2)
    actions = _run(hybrid, 5)
    assert [a.source for a in actions] == ["learned", "planner", "planner", "learned", "learned"]
    assert [(s.from_policy, s.to_policy) for s in hybrid.switches] == [("learned", "planner"), ("planner", "learned")]
    assert hybrid.switches[1].reason.startswith("every signal below its low threshold for 2 ticks")
    assert predictor.calls == 5 and planner.starts == [pytest.approx(1 / RATE_HZ)]


@pytest.mark.parametrize(("perceived", "hands_over"), [((0.59, -0.09), True), ((0.51, 0.005), False), (None, False)])
def test_placement_check_hands_over_at_the_first_tick(perceived, hands_over):
    hybrid, planner, predictor = _hybrid([0.5], demonstrated_xy=[(0.5, 0.0), (0.56, 0.0)], hand_back_patience=1,
                                         locate=lambda observation: perceived)
    actions = _run(hybrid, 4)
    if not hands_over:  # near a demonstration, or the bowl not found (the planner would not find it either)
        assert hybrid.switches == [] and {a.source for a in actions} == {"learned"}
        return
    (switch,) = hybrid.switches  # a placement hand-over is final, even with hand-back on and calm signals
    assert switch.t == 0.0 and planner.starts == [0.0] and predictor.calls == 0
    assert switch.reason == ("bowl perceived at (0.590, -0.090) m, 9.5 cm from the nearest demonstrated position "
                             "(limit 2 cm)")
    assert {a.source for a in actions} == {"planner"}


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="persistence must be at least 1"):
        _hybrid([1.0], persistence=0)
    with pytest.raises(ValueError, match="max_offset must be positive"):
        _hybrid([1.0], max_offset=0.0)


def test_notes_name_the_learned_signals_an_old_checkpoint_lacks():
    hybrid, _, predictor = _hybrid([0.5])  # the stub's calibration has surprise and novelty only
    assert any("no feature_novelty or ensemble calibration" in n for n in hybrid.notes), hybrid.notes
    predictor.calibration = CALIBRATION.merged(Calibration(tuple(
        Threshold(s, 1.0, 0.5, 0.99, 0.9, 10) for s in ("feature_novelty", "ensemble", "force"))))
    assert HybridPolicy(LearnedPolicy(predictor), StubPlanner()).notes == []
