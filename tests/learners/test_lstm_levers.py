"""The closed-loop learner levers (issue 29): joint increments, a phase input, the force kept out of the input."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from learners.checkpoint import load_dcae, load_lstm
from learners.lstm import (
    LSTMConfig,
    SequenceLSTM,
    fit_increment_scale,
    mask_inputs,
    predicted_inputs,
    queue_predictions,
    step_targets,
    window_batch,
)
from learners.predictor import OnlinePredictor, QueuedLSTM
from learners.synthetic import disk_frames, sinusoid_joints
from learners.train import LSTMTrainConfig, evaluate_dcae, fit_lstm, seed_everything


def ramp_sequences(n: int = 4, frames: int = 40) -> list[np.ndarray]:
    """2 'features' + 6 joints moving at different constant speeds each, normalised-looking values."""
    rng = np.random.default_rng(0)
    out = []
    for _ in range(n):
        t = np.arange(frames)[:, None]
        speeds = rng.uniform(0.005, 0.02, 6) * np.array([1, -1, 1, -1, 1, -1])
        joints = -0.4 + speeds * t * (1 + 0.1 * rng.normal())
        feats = np.concatenate([np.cos(0.1 * t), np.sin(0.1 * t)], axis=1)
        out.append(np.concatenate([feats, joints], axis=1).astype(np.float32))
    return out


def test_increment_targets_scale_each_joint_and_invert_exactly():
    seqs = ramp_sequences()
    cfg = fit_increment_scale(LSTMConfig(feature_dim=2, joint_target="increment"), seqs)
    steps = np.concatenate([step_targets(cfg, s[:-1], s[1:])[:, cfg.joints] for s in seqs])
    np.testing.assert_allclose(steps.std(0), 1 / 3, rtol=1e-4)  # three standard deviations of a step map to 1
    s = seqs[0]
    y = step_targets(cfg, s[:-1], s[1:])
    np.testing.assert_array_equal(y[:, :2], s[1:, :2])  # the features stay the next features
    np.testing.assert_allclose(predicted_inputs(cfg, s[:-1], y), s[1:], atol=1e-6)
    yt = step_targets(cfg, torch.from_numpy(s[:-1]), torch.from_numpy(s[1:]))
    np.testing.assert_allclose(yt.numpy(), y, atol=1e-6)
    x, target, mask = window_batch(seqs, [(0, 0, 5)], cfg)
    np.testing.assert_allclose(target[0, :5], y[:5], atol=1e-6)
    assert fit_increment_scale(LSTMConfig(feature_dim=2), seqs) == LSTMConfig(feature_dim=2)  # absolute: unchanged


def test_an_increment_lstm_keeps_moving_in_closed_loop():
    """A ramp is the case the absolute target struggles with: each step is a tiny change of a large value."""
    seqs = ramp_sequences(6, 50)
    cfg = fit_increment_scale(LSTMConfig(feature_dim=2, hidden_size=32, num_layers=1, window=10,
                                         joint_target="increment"), seqs)
    seed_everything(0)
    model = SequenceLSTM(cfg)
    fit_lstm(model, seqs, [], LSTMTrainConfig(iterations=300, lr=3e-3, progress=False, eval_every=100))
    test = seqs[1]
    rolled = QueuedLSTM(model, 10).rollout(test[:10], steps=30)
    truth = test[10:40, cfg.joints]
    moved, wanted = rolled[-1, cfg.joints] - rolled[0, cfg.joints], truth[-1] - truth[0]
    assert np.all(np.sign(moved) == np.sign(wanted)) and np.all(np.abs(moved) > 0.5 * np.abs(wanted))


def test_a_force_kept_out_of_the_input_never_changes_the_prediction():
    torch.manual_seed(0)
    cfg = LSTMConfig(hidden_size=8, num_layers=1, window=4, force_dim=3, force_input=False)
    model = SequenceLSTM(cfg).eval()
    x = np.random.default_rng(1).normal(size=(6, cfg.input_dim)).astype(np.float32)
    other = x.copy()
    other[:, cfg.force] += 5.0
    np.testing.assert_array_equal(queue_predictions(model, x, 4), queue_predictions(model, other, 4))
    a, b = QueuedLSTM(model, 4), QueuedLSTM(model, 4)
    np.testing.assert_array_equal(a.push(x[0]), b.push(other[0]))
    assert np.all(mask_inputs(cfg, x.copy())[:, cfg.force] == 0.0)  # the middle of (-0.9, 0.9)


def test_lever_configs_refuse_what_does_not_fit_together():
    with pytest.raises(ValueError, match="force_input=False needs force_dim=3"):
        LSTMConfig(force_input=False)
    with pytest.raises(ValueError, match="joint_target='increment'"):
        LSTMConfig(increment_scale=(1.0,) * 6)
    with pytest.raises(ValueError, match="one of"):
        LSTMConfig(joint_target="velocity")
    with pytest.raises(ValueError, match="increment_scale for 6 joints"):
        predicted_inputs(LSTMConfig(joint_target="increment"), np.zeros(16), np.zeros(16))
    cfg = LSTMConfig(phase_input=True, force_dim=3, force_input=False)
    assert cfg.input_dim == 20 and cfg.force == slice(16, 19) and cfg.phase == slice(19, 20)
    assert LSTMConfig.from_dict(cfg.to_dict()) == cfg


def test_an_increment_lstm_with_a_clock_runs_online_as_trained(trained, tmp_path):
    """Through the jobs API and the online predictor: the phase counts steps since reset, the joints come back
    as the sensed ones plus the predicted increment, exactly as the offline computation."""
    from learners.data import EpisodeFilter
    from learners.jobs import CalibrationConfig, train_lstm_job

    out = tmp_path / "LSTM.pt"
    train_lstm_job([trained["data"]], [EpisodeFilter(sources=("teleop",))], trained["dir"] / "DCAE.pt", out,
                   model_config=LSTMConfig(hidden_size=16, num_layers=1, window=8, joint_target="increment",
                                           phase_input=True),
                   train_config=LSTMTrainConfig(iterations=30, batch_size=8, progress=False, ensemble=2),
                   calibration=CalibrationConfig(holdout=0.25, mc_samples=0, figure_images=2))
    lstm, dcae = load_lstm(out), load_dcae(trained["dir"] / "DCAE.pt")
    assert lstm.config.joint_target == "increment" and len(lstm.config.increment_scale) == 6
    rgb, _ = disk_frames(12, "s1", "yellow", phase=0.0)
    q = sinusoid_joints(12, 0.0)
    predictor = OnlinePredictor(dcae, lstm, mc_samples=0)
    steps = [predictor.step({"rgb": rgb[t], "joint_pos": q[t]}) for t in range(len(q))]
    feats = evaluate_dcae(dcae.model, dcae.normaliser.to_uint8(rgb))["features"]
    raw = np.concatenate([feats, q.astype(np.float64), np.arange(len(q), dtype=np.float64)[:, None]], axis=1)
    offline = lstm.normaliser.denormalise(queue_predictions(lstm.model, lstm.normaliser.normalise(raw), 8))
    np.testing.assert_allclose(np.stack([s.next_joints for s in steps]), offline[:, lstm.config.joints], atol=1e-4)
    assert all(np.isfinite(s.confidence.signals["ensemble"]) for s in steps)


def test_a_chunk_is_trained_on_the_next_k_inputs_each_holding_the_last_past_the_end():
    seqs = ramp_sequences(1, 6)
    cfg = LSTMConfig(feature_dim=2, chunk=3)
    x, y, mask = window_batch(seqs, [(0, 2, 3)], cfg)
    y = y.reshape(1, 3, 3, cfg.input_dim)
    s = seqs[0]
    for t in range(3):  # inputs 2, 3, 4; their chunks 3..5, 4..6, 5..7 with the sequence's 5 held past its end
        for k in range(3):
            np.testing.assert_array_equal(y[0, t, k], s[min(2 + t + 1 + k, 5)])
    assert mask.tolist() == [[1, 1, 1]]
    with pytest.raises(ValueError, match="chunk"):
        LSTMConfig(chunk=0)


def test_a_chunked_lstm_predicts_k_steps_ahead_and_acts_on_the_temporal_ensemble():
    """On ramps, each chunk row must predict its own step ahead (row k further along than row 0), the offline
    next-step prediction is the chunk's first row, and the online predictor's next step is ACT's weighted mean of
    every kept chunk's row for it."""
    seqs = ramp_sequences(6, 50)
    cfg = LSTMConfig(feature_dim=2, hidden_size=32, num_layers=1, window=10, chunk=4)
    seed_everything(0)
    model = SequenceLSTM(cfg)
    history = fit_lstm(model, seqs, [], LSTMTrainConfig(iterations=300, lr=3e-3, progress=False, eval_every=100))
    assert history["train_loss"][-1] < 0.3 * history["train_loss"][0]
    test = seqs[1]
    assert queue_predictions(model, test, cfg.window).shape == test.shape
    queue = QueuedLSTM(model, cfg.window)
    chunks = []
    for x in test[:12]:
        first = queue.push(x)
        chunks.append(queue.last_chunk)
        np.testing.assert_array_equal(first, queue.last_chunk[0])
    js = cfg.joints
    ahead = chunks[-1][:, js]  # after input 11: inputs 12..15 of a ramp
    np.testing.assert_allclose(ahead, test[12:16, js], atol=0.1)
    assert np.all(np.sign(ahead[-1] - ahead[0]) == np.sign(test[15, js] - test[12, js]))
    # The online ensemble, by hand: the last 4 chunks' rows for input 12, the oldest weighted most.
    from learners.predictor import TEMPORAL_ENSEMBLE_M

    rows = np.stack([chunks[-1 - age][age] for age in (3, 2, 1, 0)])
    weights = np.exp(-TEMPORAL_ENSEMBLE_M * np.arange(4))
    expected = (weights[:, None] * rows).sum(0) / weights.sum()
    predictor = OnlinePredictor.__new__(OnlinePredictor)
    predictor._chunks = []
    for c in chunks[-4:]:
        got = predictor._temporal_ensemble(c)
    np.testing.assert_allclose(got, expected, atol=1e-6)


def test_scheduled_sampling_feeds_the_models_own_predictions_of_features_and_joints_only():
    from learners.train import own_predictions_mixed_in

    seqs = ramp_sequences(2, 12)
    cfg = LSTMConfig(feature_dim=2, hidden_size=16, num_layers=1, window=8, phase_input=True)
    seqs = [np.concatenate([s, np.linspace(-0.9, 0.9, len(s))[:, None].astype(np.float32)], axis=1) for s in seqs]
    torch.manual_seed(0)
    model = SequenceLSTM(cfg)
    x = torch.from_numpy(window_batch(seqs, [(0, 0, 8), (1, 2, 8)], cfg)[0])
    gen = torch.Generator().manual_seed(0)
    assert torch.equal(own_predictions_mixed_in(model, x, 0.0, gen), x)
    every = own_predictions_mixed_in(model, x, 1.0, gen)
    out, _ = model(x)
    own = slice(0, 8)  # 2 features + 6 joints
    torch.testing.assert_close(every[:, 1:, own], out[:, :-1, own])  # absolute targets: the head's output itself
    assert torch.equal(every[:, 0], x[:, 0]) and torch.equal(every[..., cfg.phase], x[..., cfg.phase])
    half = own_predictions_mixed_in(model, x, 0.5, gen)
    replaced = (half[:, 1:, 0] != x[:, 1:, 0]).float().mean().item()
    assert 0.2 < replaced < 0.8
    history = fit_lstm(SequenceLSTM(cfg), seqs, [], LSTMTrainConfig(iterations=60, progress=False, eval_every=30,
                                                                     scheduled_sampling=0.5))
    assert np.isfinite(history["train_loss"]).all()
    with pytest.raises(ValueError, match="scheduled_sampling"):
        LSTMTrainConfig(scheduled_sampling=1.5)
