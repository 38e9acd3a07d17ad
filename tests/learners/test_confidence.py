"""Confidence signals: calibration, the hand-over gate, and novelty on images unlike the training set."""

from __future__ import annotations

import numpy as np
import pytest

from learners.confidence import Calibration, Confidence, GateSwitch, HandoverGate, Threshold, calibrate
from learners.dcae import DCAE, DCAEConfig
from learners.image_normaliser import ImageNormaliser
from learners.synthetic import disk_frames
from learners.train import DCAETrainConfig, evaluate_dcae, fit_dcae, seed_everything


def test_calibrate_takes_quantiles_of_finite_values():
    values = np.concatenate([np.arange(100.0), [np.nan, np.inf]])
    t = calibrate("novelty", values, quantile=0.99, low_quantile=0.9)
    assert t.high == pytest.approx(np.quantile(np.arange(100.0), 0.99))
    assert t.low == pytest.approx(np.quantile(np.arange(100.0), 0.9)) and t.samples == 100
    assert Threshold(**t.to_dict()) == t
    with pytest.raises(ValueError, match="hold out at least one episode"):
        calibrate("novelty", [np.nan])
    with pytest.raises(ValueError, match="unknown confidence signal"):
        calibrate("entropy", [1.0])
    with pytest.raises(ValueError, match="low_quantile <= quantile"):
        calibrate("novelty", [1.0], quantile=0.5, low_quantile=0.9)


def test_confidence_ratios_and_merging():
    a = Calibration((Threshold("novelty", 2.0, 1.0, 0.99, 0.9, 10),))
    b = Calibration((Threshold("surprise", 4.0, 2.0, 0.99, 0.9, 10),))
    both = a.merged(b)
    assert both.signals == ("novelty", "surprise")
    c = both.assess({"novelty": 1.0, "surprise": 6.0})
    assert c.ratios == {"novelty": 0.5, "surprise": 1.5} and c.ratio == 1.5
    assert c.exceeded == ("surprise",) and not c.is_confident
    assert Confidence({}, {}).is_confident
    assert Calibration.from_dict(both.to_dict()) == both


def test_handover_gate_has_hysteresis():
    calib = Calibration((Threshold("novelty", 1.0, 0.5, 0.99, 0.9, 10),))
    gate = HandoverGate(calib, patience=2)
    seq = [0.2, 1.2, 0.8, 0.4, 0.9, 0.3, 0.3, 0.2]
    states = [gate.update(calib.assess({"novelty": v})) for v in seq]
    # hands over at 1.2; 0.8 is below high but above low -> stays handed over; needs 2 calm steps.
    assert states == [True, False, False, False, False, False, True, True]
    gate.reset()
    assert gate.learner_in_control


def _feed(gate: HandoverGate, calib: Calibration, values) -> list[bool]:
    return [gate.update(calib.assess({"novelty": v, "surprise": 0.1})) for v in values]


def test_gate_persistence_and_margin_and_its_reason():
    calib = Calibration((Threshold("novelty", 1.0, 0.5, 0.99, 0.9, 10), Threshold("surprise", 4.0, 2.0, 0.99, 0.9, 10)))
    gate = HandoverGate(calib, patience=None, margin=2.0, persistence=3)
    # a spike, then a broken streak of two: no hand-over; 1.9x (below the margin) never counts
    assert all(_feed(gate, calib, [0.2, 5.0, 0.2, 2.5, 2.5, 1.9, 1.9, 1.9, 1.9]))
    assert gate.switches == [] and gate.switched is None
    states = _feed(gate, calib, [2.1, 3.0, 2.6, 0.1, 0.1, 0.1, 0.1])
    assert states == [True, True, False, False, False, False, False]  # the third tick above 2x; no hand-back
    (switch,) = gate.switches
    assert switch == GateSwitch(False, "novelty", 2.6, 1.0, 3, 2.0) and switch.ratio == pytest.approx(2.6)
    assert switch.describe() == "novelty above 2x its threshold for 3 ticks (now 2.60x: 2.6 vs threshold 1)"
    gate.reset()
    assert gate.learner_in_control and gate.switches == []
    assert _feed(gate, calib, [2.1, 2.1]) == [True, True]  # reset cleared the streak too


def test_gate_hands_back_after_patience_calm_ticks_and_says_why():
    calib = Calibration((Threshold("novelty", 1.0, 0.5, 0.99, 0.9, 10), Threshold("surprise", 4.0, 2.0, 0.99, 0.9, 10)))
    gate = HandoverGate(calib, patience=2, margin=1.5, persistence=2)
    assert _feed(gate, calib, [1.6, 1.6, 0.4, 0.6, 0.4, 0.3]) == [True, False, False, False, False, True]
    over, back = gate.switches
    assert not over.to_learner and over.ticks == 2 and over.margin == 1.5
    assert back.to_learner and back.ticks == 2 and back.signal == "novelty"  # 0.3/0.5 is closer than 0.1/2.0
    assert back.value == 0.3 and back.threshold == 0.5
    assert back.describe() == "every signal below its low threshold for 2 ticks (novelty 0.3 < 0.5)"


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"persistence": 0}, "persistence must be at least 1"), ({"margin": 0.0}, "margin must be positive"),
    ({"patience": 0}, "patience must be >= 1"),
])
def test_gate_rejects_bad_settings(kwargs, message):
    with pytest.raises(ValueError, match=message):
        HandoverGate(Calibration(), **kwargs)
    with pytest.raises(ValueError, match="pass calibration= or patience=None"):
        HandoverGate(None, patience=3)


def _crops(specs, frames: int) -> np.ndarray:
    """uint8 (N, 3, 33, 33): the 130 px synthetic crops subsampled 4x, so the DCAE trains in seconds."""
    norm = ImageNormaliser("rgb")
    return norm.to_uint8(np.concatenate([disk_frames(frames, pos, bowl, phase=ph, background=bg)[0][:, ::4, ::4]
                                         for pos, bowl, ph, bg in specs]))


def test_novelty_is_higher_for_unlike_images_than_for_held_out_ones():
    # The paper's DCAE layers on 33 px crops (the 130 px version needs minutes to get this far).
    train = _crops([(p, b, ph, 128) for p in ("s1", "s4") for b in ("yellow", "green") for ph in (0.0, 2.0)], 20)
    held = _crops([(p, b, 1.1, 128) for p in ("s1", "s4") for b in ("yellow", "green")], 10)  # unseen phase
    unseen_position = _crops([("s7", "yellow", 1.1, 128), ("s7", "green", 1.1, 128)], 10)  # the paper's exp. 2
    unseen_bowl = _crops([("s1", "red", 1.1, 128), ("s4", "red", 1.1, 128)], 10)
    unseen_table = _crops([("s1", "yellow", 1.1, 60)], 10)
    seed_everything(0)
    model = DCAE(DCAEConfig(image_size=33))
    fit_dcae(model, train, None, DCAETrainConfig(epochs=40, batch_size=16, lr=2e-3, progress=False))
    held_novelty = evaluate_dcae(model, held)["novelty"]
    threshold = calibrate("novelty", held_novelty).high
    for unlike in (unseen_position, unseen_bowl, unseen_table):
        novelty = evaluate_dcae(model, unlike)["novelty"]
        assert np.median(novelty) > 1.5 * np.median(held_novelty)
        assert np.mean(novelty > threshold) > 0.9
