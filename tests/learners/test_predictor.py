"""The online predictor's contract: reset(), step(obs) -> (next joints, next features, confidence)."""

from __future__ import annotations

import numpy as np
import pytest

from learners.checkpoint import CheckpointError, load_dcae, load_lstm
from learners.lstm import queue_predictions
from learners.predictor import OnlinePredictor, Prediction, load_predictor
from learners.synthetic import disk_frames, sinusoid_joints
from learners.train import evaluate_dcae


@pytest.fixture(scope="module")
def episode():
    rgb, depth = disk_frames(12, "s1", "yellow", phase=0.0)
    return rgb, sinusoid_joints(12, 0.0)


def test_step_contract(trained, episode):
    rgb, q = episode
    predictor = load_predictor(trained["lstm"].checkpoint)  # finds the DCAE it was trained with
    predictor.reset()
    first = predictor.step({"rgb": rgb[0], "joint_pos": q[0]})
    assert isinstance(first, Prediction)
    next_joints, next_features, confidence = first
    assert next_joints.shape == (6,) and next_features.shape == (10,)
    assert np.all(np.isfinite(next_joints)) and np.all(np.isfinite(next_features))
    # No surprise before a prediction exists; the LSTM's feature_novelty and ensemble from the first step.
    assert set(confidence.signals) == {"novelty", "mc_variance", "feature_novelty", "ensemble"}
    # "force" is calibrated in the LSTM's checkpoint but measured by the hybrid (the predictor sees no wrench).
    assert set(confidence.thresholds) == {"novelty", "mc_variance", "surprise", "feature_novelty", "ensemble",
                                          "force"}
    second = predictor.step({"rgb": rgb[1], "joint_pos": q[1]})
    assert set(second.confidence.signals) == {"novelty", "mc_variance", "surprise", "feature_novelty", "ensemble"}
    # Each signal is read against its high threshold from the checkpoints, the ratio is the largest of them and
    # confident means no ratio above 1 (the hand-over gate reads these).
    highs = {t.signal: t.high for t in predictor.calibration.thresholds}
    confidence = second.confidence
    assert confidence.thresholds == highs and all(highs[k] > 0 for k in confidence.signals)
    assert confidence.ratio == pytest.approx(max(v / highs[k] for k, v in confidence.signals.items()), rel=1e-9)
    assert confidence.is_confident == (confidence.ratio <= 1.0)
    # The crops of a training episode look familiar, noise does not (measured on this tiny pair: ratio ~0.95 on
    # the episode, ~10 on noise, novelty the largest in both): a signal or threshold that broke would blur the two.
    assert confidence.ratio < 1.5, confidence.ratios
    noise = np.random.default_rng(0).integers(0, 256, rgb.shape, dtype=np.uint8)
    predictor.reset()
    predictor.step({"rgb": noise[0], "joint_pos": q[0]})
    unfamiliar = predictor.step({"rgb": noise[1], "joint_pos": q[1]}).confidence
    assert unfamiliar.ratio > 4.0 and not unfamiliar.is_confident and "novelty" in unfamiliar.exceeded, \
        unfamiliar.ratios
    predictor.reset()
    again = predictor.step({"rgb": rgb[0], "joint_pos": q[0]})
    np.testing.assert_allclose(again.next_joints, first.next_joints, atol=1e-9)  # reset forgets the past
    assert "surprise" not in again.confidence.signals


def test_online_steps_match_the_offline_computation(trained, episode):
    rgb, q = episode
    dcae, lstm = load_dcae(trained["dcae"].checkpoint), load_lstm(trained["lstm"].checkpoint)
    predictor = OnlinePredictor(dcae, lstm, mc_samples=0)
    steps = [predictor.step({"rgb": rgb[t], "joint_pos": q[t]}) for t in range(len(q))]
    signals = evaluate_dcae(dcae.model, dcae.normaliser.to_uint8(rgb))
    raw = np.concatenate([signals["features"], q.astype(np.float64)], axis=1)
    offline = lstm.normaliser.denormalise(queue_predictions(lstm.model, lstm.normaliser.normalise(raw),
                                                           lstm.config.window))
    online = np.stack([np.concatenate([s.next_features, s.next_joints]) for s in steps])
    np.testing.assert_allclose(online, offline, atol=1e-4)
    np.testing.assert_allclose([s.confidence.signals["novelty"] for s in steps], signals["novelty"], rtol=1e-4)
    assert all("mc_variance" not in s.confidence.signals for s in steps)


def test_closed_loop_mixing_and_bad_inputs(trained, episode):
    rgb, q = episode
    predictor = load_predictor(trained["lstm"].checkpoint, trained["dcae"].checkpoint, input_ratio=0.8)
    predictor.step({"rgb": rgb[0], "joint_pos": q[0]})
    predictor.step({"rgb": rgb[1], "joint_pos": q[1]})
    with pytest.raises(ValueError, match="no 'rgb' crop"):
        predictor.step({"depth": np.zeros((130, 130), np.float32), "joint_pos": q[0]})
    with pytest.raises(ValueError, match="expects 6"):
        predictor.step({"rgb": rgb[0], "joint_pos": q[0][:5]})
    # each of these gave a traceback from inside torch or a silently wrong prediction
    with pytest.raises(ValueError, match="must be uint8"):  # a float image in [0, 1] read as black
        predictor.step({"rgb": rgb[0] / 255.0, "joint_pos": q[0]})
    with pytest.raises(ValueError, match="reads 130x130 crops, got 64x64"):
        predictor.step({"rgb": rgb[0][:64, :64], "joint_pos": q[0]})
    with pytest.raises(ValueError, match="must be finite"):  # NaN joints gave a NaN prediction
        predictor.step({"rgb": rgb[0], "joint_pos": np.full(6, np.nan)})
    with pytest.raises(ValueError, match="input_ratio"):
        load_predictor(trained["lstm"].checkpoint, input_ratio=1.5)


def test_load_predictor_rejects_a_dcae_that_does_not_belong(trained, tmp_path):
    from learners.checkpoint import save_dcae
    from learners.dcae import DCAE

    dcae = load_dcae(trained["dcae"].checkpoint)
    save_dcae(tmp_path / "other.pt", DCAE(), dcae.normaliser, dcae.calibration, {}, {})
    with pytest.raises(CheckpointError, match="was trained on DCAE"):
        load_predictor(trained["lstm"].checkpoint, tmp_path / "other.pt")


def test_checkpoints_moved_together_still_find_each_other(tmp_path):
    from learners.predictor import recorded_dcae

    trained_at, moved = tmp_path / "runs" / "models", tmp_path / "docs" / "models"
    for folder in (trained_at, moved):
        folder.mkdir(parents=True)
        for name in ("dcae.pt", "lstm.pt"):
            (folder / name).write_bytes(b"")
    recorded = str(trained_at / "dcae.pt")
    assert recorded_dcae(moved / "lstm.pt", recorded) == trained_at / "dcae.pt"  # the recorded path first
    (trained_at / "dcae.pt").unlink()  # a new checkout: only the committed copies
    assert recorded_dcae(moved / "lstm.pt", recorded) == moved / "dcae.pt"
    (moved / "dcae.pt").unlink()
    with pytest.raises(FileNotFoundError, match="nor beside the LSTM.*--dcae DCAE.pt"):
        recorded_dcae(moved / "lstm.pt", recorded)
