"""Fixtures for the learners tests: a tiny episode file and a briefly trained DCAE + LSTM pair."""

from __future__ import annotations

from pathlib import Path

import pytest

from learners.synthetic import STANDARD, write_episodes


@pytest.fixture(scope="session", autouse=True)
def one_torch_thread():
    """One torch thread: reproducible timings-free tests that stay fast on a shared 2-core machine."""
    import torch

    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)


@pytest.fixture(scope="session")
def episode_file(tmp_path_factory) -> Path:
    """8 teleop episodes (s1/s4 x yellow/green x 2 phases) of 20 frames, plus 2 planner image episodes."""
    eps = STANDARD + [{"position": "grid_0_0", "bowl": "yellow", "source": "planner", "frames": 10, "phase": ph}
                      for ph in (0.5, 1.5)]
    return write_episodes(tmp_path_factory.mktemp("episodes") / "episodes.h5", eps)


@pytest.fixture(scope="session")
def trained(tmp_path_factory, episode_file):
    """A DCAE and an LSTM trained briefly on ``episode_file`` through the jobs API (shared by several tests)."""
    from learners.data import EpisodeFilter
    from learners.jobs import CalibrationConfig, train_dcae_job, train_lstm_job
    from learners.lstm import LSTMConfig
    from learners.train import DCAETrainConfig, LSTMTrainConfig

    out = tmp_path_factory.mktemp("models")
    calib = CalibrationConfig(holdout=0.25, mc_samples=4, figure_images=4)
    dcae = train_dcae_job([episode_file], [EpisodeFilter(sources=("teleop",))], "rgb", out / "DCAE.pt",
                          train_config=DCAETrainConfig(epochs=3, batch_size=16, lr=2e-3, progress=False),
                          calibration=calib)
    lstm = train_lstm_job([episode_file], [EpisodeFilter(sources=("teleop",))], out / "DCAE.pt", out / "LSTM.pt",
                          model_config=LSTMConfig(hidden_size=32, num_layers=1, window=8),
                          train_config=LSTMTrainConfig(iterations=150, batch_size=16, lr=3e-3, progress=False,
                                                       eval_every=50),
                          calibration=calib)
    return {"dir": out, "dcae": dcae, "lstm": lstm, "data": episode_file}
