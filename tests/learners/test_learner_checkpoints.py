"""Checkpoints round-trip, describe themselves, and are rejected clearly when corrupt or mismatched."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import torch

from learners.checkpoint import (
    FORMAT,
    CheckpointError,
    check_pair,
    load_dcae,
    load_lstm,
    read_checkpoint,
    save_dcae,
)
from learners.confidence import Calibration, calibrate, force_magnitudes
from learners.data import list_episodes, read_wrench
from learners.dcae import DCAE, DCAEConfig
from learners.episodes.spec import DEFAULT_RATE_HZ
from learners.image_normaliser import ImageNormaliser
from learners.synthetic import BOWL_XY, ENV_ARGS


def test_dcae_round_trip_is_self_describing(trained):
    path = trained["dcae"].checkpoint
    loaded = load_dcae(path)
    raw = read_checkpoint(path, "dcae")
    assert raw["format"] == FORMAT and raw["kind"] == "dcae"
    assert loaded.config == DCAEConfig()  # image size from the data = the paper's 130
    assert loaded.normaliser == ImageNormaliser("rgb")
    assert set(loaded.calibration.signals) == {"novelty", "mc_variance"}
    assert loaded.calibration.get("novelty").source == "held-out"
    assert loaded.calibration.get("mc_variance").params == {"samples": 4}
    meta = loaded.meta
    assert set(meta["versions"]) >= {"torch", "numpy", "h5py", "python", "learners"}
    assert meta["provenance"]["train_episodes"] and meta["provenance"]["held_out_episodes"]
    assert meta["provenance"]["sources"] == ["teleop"]
    # The layout and the cell it was trained under: env_args per file, the episode format, bowl centres (m).
    prov = meta["provenance"]
    assert prov["format_version"] == 1
    assert list(prov["env_args"]) == list(prov["files"]) and len(prov["env_args"]) == 1
    assert next(iter(prov["env_args"].values())) == {**ENV_ARGS}
    infos = {i.uid: i for i in list_episodes([trained["data"]])}
    assert prov["bowl_xy"] == [list(xy) for xy in sorted({infos[u].bowl_xy for u in prov["train_episodes"]})]
    assert sorted(map(tuple, prov["bowl_xy"])) == sorted(BOWL_XY[p] for p in prov["positions"])
    assert meta["training"]["config"]["epochs"] == 3 and len(meta["training"]["history"]["train_loss"]) == 3
    # The same weights give the same outputs.
    x = torch.rand(2, 3, 130, 130)
    again = load_dcae(path)
    torch.testing.assert_close(loaded.model(x)[0], again.model(x)[0])
    assert not loaded.model.training


def test_lstm_round_trip_records_its_dcae(trained):
    lstm = load_lstm(trained["lstm"].checkpoint)
    dcae = load_dcae(trained["dcae"].checkpoint)
    assert lstm.dcae["fingerprint"] == dcae.fingerprint
    assert lstm.config.window == 8 and lstm.normaliser.dim == 16
    # force: the demonstrations' contact force; feature_novelty and ensemble: tests/learners/test_learned_signals.py
    assert lstm.calibration.signals == ("surprise", "feature_novelty", "ensemble", "force", "novelty", "mc_variance")
    check_pair(dcae, lstm)
    # These synthetic episodes hold no recorded contact force (obs/reflected_force): the calibration says it is on
    # the wrist F/T, its largest the training demonstrations' largest filtered |F|. (Teleoperated data:
    # tests/workbench/execution/test_execution.py, on the contact force.)
    force = lstm.calibration.get("force")
    infos = {i.uid: i for i in list_episodes([trained["data"]])}
    used = [infos[u] for u in lstm.meta["provenance"]["train_episodes"] + lstm.meta["provenance"]["held_out_episodes"]]
    largest = max(float(force_magnitudes(read_wrench(i), DEFAULT_RATE_HZ).max()) for i in used)
    assert force.params == {"quantity": "wrist_ft"} and force.maximum == pytest.approx(largest, rel=1e-6)


def test_corrupt_file_is_rejected(trained, tmp_path):
    bad = tmp_path / "truncated.pt"
    data = trained["dcae"].checkpoint.read_bytes()
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="not a readable checkpoint.*retrain it or copy it again"):
        load_dcae(bad)
    (tmp_path / "junk.pt").write_bytes(b"\x00garbage")
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        load_dcae(tmp_path / "junk.pt")


def test_missing_file_says_how_to_make_one(tmp_path):
    with pytest.raises(FileNotFoundError, match="workbench train dcae"):
        load_dcae(tmp_path / "none.pt")


def test_foreign_and_wrong_kind_checkpoints_are_rejected(trained, tmp_path):
    torch.save({"state_dict": {}}, tmp_path / "foreign.pt")
    with pytest.raises(CheckpointError, match="not a learners checkpoint"):
        load_dcae(tmp_path / "foreign.pt")
    with pytest.raises(CheckpointError, match="is a DCAE checkpoint, but a LSTM checkpoint is needed"):
        load_lstm(trained["dcae"].checkpoint)
    with pytest.raises(CheckpointError, match="is a LSTM checkpoint"):
        load_dcae(trained["lstm"].checkpoint)
    with pytest.raises(CheckpointError, match="is a rgb DCAE but depth crops"):
        load_dcae(trained["dcae"].checkpoint, modality="depth")


def test_tampered_or_reshaped_weights_are_rejected(trained, tmp_path):
    raw = torch.load(trained["dcae"].checkpoint, weights_only=True)
    raw["state_dict"]["encoder_fc.0.bias"] += 1.0
    torch.save(raw, tmp_path / "tampered.pt")
    with pytest.raises(CheckpointError, match="do not match the recorded fingerprint"):
        load_dcae(tmp_path / "tampered.pt")

    raw = torch.load(trained["dcae"].checkpoint, weights_only=True)
    raw["config"]["fc_sizes"] = [100, 8]  # the weights are for 10 features
    torch.save(raw, tmp_path / "reshaped.pt")
    with pytest.raises(CheckpointError, match=r"do not fit the recorded config.*encoder_fc.3.weight"):
        load_dcae(tmp_path / "reshaped.pt")

    raw["format_version"] = 99
    torch.save(raw, tmp_path / "future.pt")
    with pytest.raises(CheckpointError, match="format version 99"):
        load_dcae(tmp_path / "future.pt")


def test_lstm_with_another_dcae_is_rejected(trained, tmp_path):
    other = tmp_path / "OTHER.pt"
    calib = Calibration((calibrate("novelty", np.linspace(0, 1, 10)),))
    save_dcae(other, DCAE(), ImageNormaliser("rgb"), calib, {}, {})
    with pytest.raises(CheckpointError, match=r"was trained on DCAE [0-9a-f]{12}.*retrain the LSTM"):
        check_pair(load_dcae(other), load_lstm(trained["lstm"].checkpoint))
    small = tmp_path / "SMALL.pt"
    save_dcae(small, DCAE(DCAEConfig(fc_sizes=(100, 8))), ImageNormaliser("rgb"), calib, {}, {})
    with pytest.raises(CheckpointError, match="takes 10 features but DCAE .* gives 8"):
        check_pair(load_dcae(small), load_lstm(trained["lstm"].checkpoint))


def test_copied_checkpoint_loads_anywhere(trained, tmp_path):
    copy = tmp_path / "moved.pt"
    shutil.copy(trained["dcae"].checkpoint, copy)
    assert load_dcae(copy).fingerprint == load_dcae(trained["dcae"].checkpoint).fingerprint


def test_the_dcae_job_trains_with_the_scene_weight_it_is_given(tmp_path, episode_file):
    """The loss options that need each crop's episode (scene_weight) work through the job, not only fit_dcae."""
    from learners.data import EpisodeFilter
    from learners.jobs import train_dcae_job
    from learners.train import DCAETrainConfig

    result = train_dcae_job([episode_file], [EpisodeFilter(sources=("teleop",))], "rgb", tmp_path / "D.pt",
                            train_config=DCAETrainConfig(epochs=1, batch_size=16, progress=False, scene_weight=10.0))
    assert (tmp_path / "D.pt").is_file() and result.summary["train_images"] > 0
