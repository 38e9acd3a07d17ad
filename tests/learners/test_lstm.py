"""The LSTM-RNN: normalisation, windows, the queue, and a closed-loop rollout of a periodic sequence."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from learners.lstm import LSTMConfig, MinMaxNormaliser, SequenceLSTM, make_windows, queue_predictions, window_batch
from learners.predictor import QueuedLSTM
from learners.synthetic import DISK_PERIOD as PERIOD
from learners.synthetic import sinusoid_joints
from learners.train import LSTMTrainConfig, fit_lstm, seed_everything


def periodic_sequence(frames: int, phase: float) -> np.ndarray:
    """10 'features' (harmonics of the phase) + 6 sinusoidal joint angles, ``(frames, 16)``."""
    a = 2 * np.pi * np.arange(frames)[:, None] / PERIOD + phase
    feats = np.concatenate([np.cos(a), np.cos(2 * a), np.sin(a), np.sin(2 * a)]
                           + [np.cos(a + 0.3 * k) for k in range(6)], axis=1)
    return np.concatenate([feats, sinusoid_joints(frames, phase)], axis=1)


def test_minmax_normaliser_round_trips_and_handles_constants():
    x = np.array([[0.0, 5.0, 1.0], [2.0, 5.0, 3.0]])
    norm = MinMaxNormaliser.fit([x], -0.9, 0.9)
    y = norm.normalise(x)
    assert np.allclose(y[:, 0], [-0.9, 0.9]) and np.allclose(y[:, 1], 0.0)
    assert np.allclose(norm.denormalise(y), x, atol=1e-6)
    scale, offset = norm.tensors()
    assert np.allclose(x * scale.numpy() + offset.numpy(), y, atol=1e-6)
    assert MinMaxNormaliser.from_dict(norm.to_dict()) == norm


def test_windows_cover_every_start_and_mask_short_sequences():
    seqs = [np.zeros((12, 2), np.float32), np.arange(8, dtype=np.float32).reshape(4, 2)]
    windows = make_windows(seqs, window=5)
    assert windows[:2] == [(0, 0, 5), (0, 1, 5)] and len([w for w in windows if w[0] == 0]) == 7
    assert (1, 0, 3) in windows
    x, y, mask = window_batch(seqs, [(1, 0, 3), (0, 0, 5)])
    assert x.shape == (2, 5, 2) and mask[0].tolist() == [1, 1, 1, 0, 0]
    assert np.array_equal(y[0, :3], seqs[1][1:4])
    with pytest.raises(ValueError, match="at least 2 frames"):
        make_windows([np.zeros((1, 2))], 5)


def test_config_errors_say_what_to_change():
    with pytest.raises(ValueError, match="high > low"):
        LSTMConfig(norm_range=(1.0, -1.0))
    with pytest.raises(ValueError, match="0 turns noise off"):
        LSTMConfig(input_noise_std=-1)
    assert LSTMConfig.from_dict(LSTMConfig(window=7).to_dict()) == LSTMConfig(window=7)


def test_offline_queue_predictions_equal_the_online_queue():
    torch.manual_seed(0)
    model = SequenceLSTM(LSTMConfig(hidden_size=16, num_layers=2, window=6)).eval()
    seq = np.random.default_rng(0).normal(size=(15, 16)).astype(np.float32)
    online = QueuedLSTM(model, 6)
    stepped = np.stack([online.push(x) for x in seq])
    np.testing.assert_allclose(queue_predictions(model, seq, 6), stepped, atol=1e-5)
    online.reset()
    assert len(online) == 0
    np.testing.assert_allclose(online.push(seq[0]), stepped[0], atol=1e-6)


def test_learns_a_periodic_sequence_and_rolls_it_out_closed_loop():
    raw = [periodic_sequence(60, phase) for phase in (0.0, 1.0, 2.0, 3.0, 4.0)]
    norm = MinMaxNormaliser.fit(raw)
    seed_everything(0)
    model = SequenceLSTM(LSTMConfig(hidden_size=32, num_layers=1, window=10))
    history = fit_lstm(model, [norm.normalise(r) for r in raw], [norm.normalise(periodic_sequence(40, 2.5))],
                       LSTMTrainConfig(iterations=300, lr=3e-3, progress=False, eval_every=100))
    assert history["held_out_loss"][-1] < 0.2 * history["held_out_loss"][0]

    test = periodic_sequence(100, 0.5)  # a phase not trained on
    rolled = QueuedLSTM(model, 10).rollout(norm.normalise(test[:10]), steps=80)  # 4 periods, own outputs fed back
    joints = norm.denormalise(rolled)[:, 10:]
    truth = test[10:90, 10:]
    assert np.abs(joints - truth).max() < 0.1  # radians; the joints swing by 0.2-0.6 rad
    assert np.all(joints.std(0) > 0.6 * truth.std(0))  # it keeps oscillating, not settling


def test_lstm_training_is_reproducible_by_seed():
    raw = [periodic_sequence(30, p) for p in (0.0, 1.0)]

    def run(seed):
        seed_everything(seed)
        model = SequenceLSTM(LSTMConfig(hidden_size=8, num_layers=1, window=5))
        fit_lstm(model, raw, [], LSTMTrainConfig(iterations=20, seed=seed, progress=False))
        return model.state_dict()

    a, b = run(1), run(1)
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_a_force_aware_config_places_the_force_after_the_joints_and_refuses_other_sizes():
    cfg = LSTMConfig(force_dim=3)
    assert cfg.input_dim == 19 and cfg.joints == slice(10, 16) and cfg.force == slice(16, 19)
    assert LSTMConfig().force == slice(16, 16)  # the paper's LSTM: no force
    assert LSTMConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="force_dim=2.*0 .*or 3"):
        LSTMConfig(force_dim=2)


def test_force_aware_training_on_episodes_without_the_force_names_the_fix(episode_file, trained, tmp_path):
    from learners.data import EpisodeFilter
    from learners.jobs import train_lstm_job

    with pytest.raises(ValueError, match="no obs/reflected_force.*teleoperated demonstrations.*drop --force"):
        train_lstm_job([episode_file], [EpisodeFilter(sources=("teleop",))], trained["dir"] / "DCAE.pt",
                       tmp_path / "f.pt", model_config=LSTMConfig(force_dim=3),
                       train_config=LSTMTrainConfig(iterations=2, progress=False, device="cpu", ensemble=1))
