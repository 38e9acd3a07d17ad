"""The LSTM's own confidence signals: ``feature_novelty`` (a phase-aware bank of training inputs) and ``ensemble``
(the disagreement of K LSTMs), their calibration in the checkpoint, and old checkpoints without them."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from learners.checkpoint import CheckpointError, load_dcae, load_lstm, read_checkpoint
from learners.configs import CalibrationConfig, LSTMConfig, LSTMTrainConfig
from learners.data import list_episodes, load_sequences
from learners.ensemble import bootstrap_resamples, disagreement, ensemble_predictions, fit_ensemble_members, fit_lstms
from learners.episodes.errors import UserError
from learners.feature_bank import FeatureBank
from learners.lstm import MinMaxNormaliser, SequenceLSTM, queue_predictions
from learners.predictor import OnlinePredictor, load_predictor
from learners.synthetic import disk_frames, sinusoid_joints
from learners.train import evaluate_dcae, fit_lstm, seed_everything

PERIOD = 12


def sine(frames: int, phase: float, amplitude: float = 1.0) -> np.ndarray:
    """The 1-D sine family: a 'feature' and a 'joint' of one phase, ``(frames, 2)``."""
    a = 2 * np.pi * np.arange(frames)[:, None] / PERIOD + phase
    return amplitude * np.concatenate([np.sin(a), 0.5 * np.cos(a)], axis=1)


# --- ensemble ---------------------------------------------------------------------------------------------------

def test_the_ensemble_disagrees_outside_its_training_range():
    raw = [sine(48, ph) for ph in np.linspace(0, 2 * np.pi, 6, endpoint=False)]
    norm = MinMaxNormaliser.fit(raw)
    train = [norm.normalise(r) for r in raw]
    config = LSTMConfig(feature_dim=1, joint_dim=1, hidden_size=16, num_layers=1, window=8, input_noise_std=0.02)
    tcfg = LSTMTrainConfig(iterations=250, batch_size=16, lr=5e-3, progress=False, eval_every=250, seed=3)
    seed_everything(3)
    main = SequenceLSTM(config)
    fit_lstm(main, train, [], tcfg)
    members, info = fit_ensemble_members(config, train, [], tcfg, extra=3)
    assert info["seeds"] == [4, 5, 6] and len(info["resamples"]) == 3 and len(members) == 3
    models = [main, *members]

    def signal(raw_sequence):
        return disagreement(ensemble_predictions(models, norm.normalise(raw_sequence), config.window), slice(1, 2))

    inside = signal(sine(36, 0.7))  # a phase not trained on, inside the range
    outside = signal(sine(36, 0.7, amplitude=4.0))  # four times the training amplitude
    assert inside.shape == (36,) and np.all(inside >= 0) and inside.mean() > 0  # the members are not clones
    assert outside.mean() > 30 * inside.mean(), (outside.mean(), inside.mean())  # ~150-250x measured


def test_lstms_trained_in_processes_are_the_ones_trained_here():
    """workers > 1 trains in forked processes, one thread each: the same weights and histories as one after another."""
    train = [MinMaxNormaliser.fit([sine(30, 0)]).normalise(sine(30, ph)) for ph in (0.0, 1.0, 2.0)]
    config = LSTMConfig(feature_dim=1, joint_dim=1, hidden_size=8, num_layers=1, window=6)
    tcfg = LSTMTrainConfig(iterations=40, batch_size=8, progress=False, eval_every=20, threads=1, device="cpu")
    sets, seeds = [train, train[:2], train[1:]], [0, 1, 2]
    here = fit_lstms(config, sets, train[:1], seeds, tcfg)
    there = fit_lstms(config, sets, train[:1], seeds, replace(tcfg, workers=2))
    for (a, ha), (b, hb) in zip(here, there, strict=True):
        assert ha["train_loss"] == hb["train_loss"] and ha["held_out_loss"] == hb["held_out_loss"]
        assert all(torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values(), strict=True))
    assert not torch.equal(here[0][0].head.weight, here[1][0].head.weight)  # other seeds, other models
    with pytest.raises(UserError, match="workers"):
        LSTMTrainConfig(workers=0)


def test_bootstrap_resamples_are_deterministic_and_draw_with_replacement():
    a, b = bootstrap_resamples(10, [1, 2]), bootstrap_resamples(10, [1, 2])
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert all(len(x) == 10 and x.min() >= 0 and x.max() < 10 for x in a)
    assert not np.array_equal(a[0], a[1]) and any(len(np.unique(x)) < 10 for x in a)  # repeats: with replacement
    with pytest.raises(UserError, match="at least 2 members"):
        disagreement(np.zeros((1, 5, 3)), slice(1, 3))


def test_ensemble_size_is_checked():
    with pytest.raises(UserError, match="ensemble=0"):
        LSTMTrainConfig(ensemble=0)
    with pytest.raises(UserError, match="feature_bank_size"):
        CalibrationConfig(feature_bank_size=3)


# --- feature_novelty ----------------------------------------------------------------------------------------------

def ramp(frames: int, offset: float = 0.0, wobble: float = 0.0) -> np.ndarray:
    """A non-periodic family: both coordinates rise from -0.8 to 0.8, so the step index fixes the phase."""
    t = np.linspace(-0.8, 0.8, frames)[:, None]
    return np.concatenate([t, 0.5 * t + wobble * np.sin(np.arange(frames))[:, None]], axis=1) + offset


def test_feature_novelty_is_low_on_training_inputs_and_high_on_shifted_ones():
    train = [ramp(40, wobble=w) for w in (0.0, 0.02, 0.04, 0.06, 0.08, 0.1)]
    bank = FeatureBank.build(train, k=3, window=3)
    assert len(bank.inputs) == 240 and bank.rows == 240
    assert bank.distances(train[2]).max() < 0.015  # itself and its two nearest siblings
    nearest = FeatureBank.build(train, k=1, window=3)
    assert nearest.distances(train[2]).max() < 1e-6  # a training sequence finds itself
    familiar = bank.distances(ramp(40, wobble=0.05))  # between two training sequences
    shifted = bank.distances(ramp(40, offset=0.4, wobble=0.05))  # the same motion, 0.4 off in every coordinate
    assert familiar.max() < 0.03 and shifted.min() > 0.2  # the window lets it slide 3 steps along the ramp
    # Per phase: the same states visited backwards are unfamiliar, though every one of them is in the bank.
    backwards = bank.distances(ramp(40, wobble=0.05)[::-1])
    assert backwards.mean() > 10 * familiar.mean()
    assert FeatureBank.build(train, k=3, window=100).distances(ramp(40, wobble=0.05)[::-1]).mean() < 0.03
    # Leaving an episode out (calibrating on training data) stops it finding itself.
    assert nearest.distances(train[2], exclude=2).mean() > 0.005  # its siblings are 0.01 away (0 where they cross)
    assert np.all(np.isnan(FeatureBank.build(train[:1], k=3).distances(train[0], exclude=0)))
    # Past the longest training episode it compares with the latest phase there is, not with nothing.
    late = bank.distance(train[0][-1], step=500)
    assert np.isfinite(late) and late < 0.03


def test_feature_bank_subsamples_deterministically_to_its_bound():
    train = [ramp(40, wobble=w) for w in np.linspace(0, 0.1, 10)]
    a, b = FeatureBank.build(train, size=50), FeatureBank.build(train, size=50)
    assert len(a.inputs) == 50 and a.rows == 400
    assert np.array_equal(a.inputs, b.inputs) and np.array_equal(a.steps, b.steps)
    assert set(a.episodes.tolist()) == set(range(10)) and a.steps.min() == 0 and a.steps.max() == 39
    with pytest.raises(UserError, match="dimensional"):
        a.distances(np.zeros((5, 3)))


# --- checkpoint and predictor -----------------------------------------------------------------------------------

def test_calibration_lands_in_the_checkpoint_and_round_trips(trained):
    lstm = load_lstm(trained["lstm"].checkpoint)
    assert set(lstm.calibration.signals) == {"surprise", "feature_novelty", "ensemble", "force", "novelty",
                                             "mc_variance"}
    held_frames = lstm.meta["provenance"]["held_out_frames"]
    for name in ("feature_novelty", "ensemble", "novelty", "mc_variance"):
        t = lstm.calibration.get(name)
        assert t.source == "held-out" and t.samples == held_frames and 0 < t.low <= t.high
    assert lstm.calibration.get("ensemble").params == {"members": 5}
    assert lstm.calibration.get("feature_novelty").params == {"k": 5, "window": 10, "bank": len(lstm.bank.inputs),
                                                              "rows": lstm.meta["provenance"]["train_frames"]}
    assert len(lstm.members) == 4 and all(m.config == lstm.config for m in lstm.members)
    assert lstm.bank.dim == 16 and len(lstm.bank.inputs) == lstm.meta["provenance"]["train_frames"]  # below 4000
    raw = read_checkpoint(trained["lstm"].checkpoint, "lstm")
    assert raw["ensemble"]["seeds"] == [1, 2, 3, 4] and len(raw["ensemble"]["resamples"]) == 4
    again = load_lstm(trained["lstm"].checkpoint)
    np.testing.assert_array_equal(again.bank.inputs, lstm.bank.inputs)
    x = torch.rand(1, 8, 16)
    for a, b in zip(lstm.members, again.members, strict=True):
        torch.testing.assert_close(a(x)[0], b(x)[0])
    assert not torch.allclose(lstm.members[0](x)[0], lstm.model(x)[0])  # a member is not the main LSTM


def test_online_signals_match_the_offline_calibration(trained):
    dcae, lstm = load_dcae(trained["dcae"].checkpoint), load_lstm(trained["lstm"].checkpoint)
    rgb, q = disk_frames(12, "s1", "yellow", phase=0.0)[0], sinusoid_joints(12, 0.0)
    predictor = OnlinePredictor(dcae, lstm, mc_samples=0)
    steps = [predictor.step({"rgb": rgb[t], "joint_pos": q[t]}).confidence for t in range(12)]
    assert all({"feature_novelty", "ensemble"} <= set(c.signals) for c in steps)
    assert all({"feature_novelty", "ensemble"} <= set(c.thresholds) for c in steps)
    raw = np.concatenate([evaluate_dcae(dcae.model, dcae.normaliser.to_uint8(rgb))["features"], q], axis=1)
    seq = lstm.normaliser.normalise(raw)
    every = np.concatenate([queue_predictions(lstm.model, seq, lstm.config.window)[None],
                            ensemble_predictions(lstm.members, seq, lstm.config.window)])
    np.testing.assert_allclose([c.signals["ensemble"] for c in steps], disagreement(every, slice(10, None)),
                               rtol=1e-3, atol=1e-9)
    np.testing.assert_allclose([c.signals["feature_novelty"] for c in steps], lstm.bank.distances(seq),
                               rtol=1e-4, atol=1e-6)
    predictor.reset()  # the phase restarts with the scoop
    first = predictor.step({"rgb": rgb[0], "joint_pos": q[0]}).confidence
    assert first.signals["feature_novelty"] == pytest.approx(steps[0].signals["feature_novelty"], rel=1e-6)


def test_an_unseen_bowl_position_is_unfamiliar_to_the_lstm(trained):
    predictor = load_predictor(trained["lstm"].checkpoint, mc_samples=0)

    def mean_signals(position):
        rgb, q = disk_frames(20, position, "yellow", phase=0.0)[0], sinusoid_joints(20, 0.0)
        predictor.reset()
        steps = [predictor.step({"rgb": rgb[t], "joint_pos": q[t]}).confidence.signals for t in range(20)]
        return {k: np.mean([s[k] for s in steps]) for k in ("novelty", "feature_novelty")}

    seen, unseen = mean_signals("s1"), mean_signals("s7")  # s1 was demonstrated, s7 never (nor shown to the DCAE)
    # The DCAE reconstructs both nearly as well (the unseen one up to ~1.5x worse); the LSTM's inputs tell
    # them apart by far more.
    novelty_ratio = unseen["novelty"] / seen["novelty"]
    assert novelty_ratio < 2.0
    assert unseen["feature_novelty"] > max(2.0, 1.5 * novelty_ratio) * seen["feature_novelty"]


def test_without_held_out_episodes_feature_novelty_leaves_each_episode_out(trained, tmp_path):
    from learners.data import EpisodeFilter
    from learners.jobs import train_lstm_job

    result = train_lstm_job([trained["data"]], [EpisodeFilter(sources=("teleop",))], trained["dcae"].checkpoint,
                            tmp_path / "LSTM.pt", model_config=LSTMConfig(hidden_size=8, num_layers=1, window=4),
                            train_config=LSTMTrainConfig(iterations=10, batch_size=8, progress=False, ensemble=2),
                            calibration=CalibrationConfig(holdout=0.0, figure_images=2))
    lstm = load_lstm(result.checkpoint)
    t = lstm.calibration.get("feature_novelty")
    assert t.source == "training" and t.samples == lstm.meta["provenance"]["train_frames"] == 160
    bank = lstm.bank  # every training row (160 < 4000), so each episode can be read back from it
    episodes = [bank.inputs[bank.episodes == e][np.argsort(bank.steps[bank.episodes == e])] for e in range(8)]
    left_out = np.concatenate([bank.distances(x, exclude=e) for e, x in enumerate(episodes)])
    itself = np.concatenate([bank.distances(x) for x in episodes])
    assert t.mean == pytest.approx(left_out.mean(), rel=1e-6)  # the threshold is the left-out values'
    assert t.mean > 1.5 * itself.mean()  # an episode finding itself would make every input look familiar
    assert lstm.calibration.get("ensemble").params == {"members": 2} and len(lstm.members) == 1


def test_tampered_bank_or_members_are_refused(trained, tmp_path):
    raw = read_checkpoint(trained["lstm"].checkpoint, "lstm")
    raw["feature_bank"]["inputs"][0, 0] += 1.0
    torch.save(raw, tmp_path / "bank.pt")
    with pytest.raises(CheckpointError, match="feature bank does not match"):
        load_lstm(tmp_path / "bank.pt")
    raw = read_checkpoint(trained["lstm"].checkpoint, "lstm")
    next(iter(raw["ensemble"]["state_dict"].values()))[1].add_(0.5)
    torch.save(raw, tmp_path / "members.pt")
    with pytest.raises(CheckpointError, match="ensemble members' weights"):
        load_lstm(tmp_path / "members.pt")


def test_an_old_checkpoint_without_bank_or_members_still_loads_and_runs(trained, tmp_path):
    raw = read_checkpoint(trained["lstm"].checkpoint, "lstm")
    for key in ("ensemble", "feature_bank"):
        del raw[key]
    raw["calibration"]["thresholds"] = [t for t in raw["calibration"]["thresholds"] if t["signal"] == "surprise"]
    raw["training"]["config"].pop("ensemble")  # as the format was before: nothing else changes
    torch.save(raw, tmp_path / "old.pt")
    old = load_lstm(tmp_path / "old.pt")
    assert old.members == () and old.bank is None and old.calibration.signals == ("surprise",)
    predictor = load_predictor(tmp_path / "old.pt", trained["dcae"].checkpoint)
    rgb, q = disk_frames(3, "s1", "yellow")[0], sinusoid_joints(3)
    signals = [predictor.step({"rgb": rgb[t], "joint_pos": q[t]}).confidence.signals for t in range(3)]
    assert set(signals[-1]) == {"novelty", "mc_variance", "surprise"}
    new = load_predictor(trained["lstm"].checkpoint)  # same main LSTM: the same joints, whatever the extras
    new_joints = [new.step({"rgb": rgb[t], "joint_pos": q[t]}).next_joints for t in range(3)]
    predictor.reset()
    old_joints = [predictor.step({"rgb": rgb[t], "joint_pos": q[t]}).next_joints for t in range(3)]
    np.testing.assert_allclose(new_joints, old_joints, atol=1e-12)


def test_the_predictor_judges_crops_by_the_lstm_episodes_not_the_dcae_held_out_ones(trained):
    # The DCAE's held-out crops include the planner's views of another bowl position; the LSTM's are its scoops.
    dcae, lstm = load_dcae(trained["dcae"].checkpoint), load_lstm(trained["lstm"].checkpoint)
    predictor = OnlinePredictor(dcae, lstm)
    for name in ("novelty", "mc_variance"):
        assert lstm.calibration.get(name) is not None and predictor.calibration.get(name) == lstm.calibration.get(name)
    assert predictor.mc_samples == lstm.calibration.get("mc_variance").params["samples"] == 4
    # Computed as online: the held-out episodes' crops through the predictor's own encoder give the same values.
    held = lstm.meta["provenance"]["held_out_episodes"]
    sequences = load_sequences([i for i in list_episodes([trained["data"]]) if i.uid in held], "rgb", dcae.normaliser)
    online = [predictor.encode(np.moveaxis(frame, 0, -1))[1] for seq in sequences for frame in seq.images]
    assert max(online) == pytest.approx(lstm.calibration.get("novelty").maximum, rel=1e-4)
