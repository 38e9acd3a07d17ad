"""An interrupted DCAE training resumes from its last finished epoch to the weights of an uninterrupted run."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from learners.dcae import DCAE, DCAEConfig
from learners.train import DCAETrainConfig, fit_dcae, seed_everything

CONFIG = DCAETrainConfig(epochs=3, batch_size=8, progress=False, threads=1, device="cpu", shift_px=2,
                         position_weight=0.5)


def _data():
    rng = np.random.default_rng(0)
    images = rng.integers(0, 255, size=(24, 3, 33, 33), dtype=np.uint8)
    positions = rng.uniform(-0.1, 0.1, size=(24, 2)).astype(np.float32)
    return images, positions


def _train(config, state, stop_after: int | None = None):
    images, positions = _data()
    seed_everything(0)
    model = DCAE(DCAEConfig(image_size=33))  # dropout 0.4 on: its draws must resume too

    def on_epoch(epoch, *_):
        if stop_after is not None and epoch + 1 == stop_after:
            raise KeyboardInterrupt

    history = fit_dcae(model, images, images[:4], config, on_epoch=on_epoch, positions=positions, resume_path=state)
    return model, history


def test_an_interrupted_run_resumes_to_the_same_weights(tmp_path):
    whole, whole_history = _train(CONFIG, tmp_path / "whole.state.pt")
    assert not (tmp_path / "whole.state.pt").exists(), "a finished run leaves no state behind"
    state = tmp_path / "cut.state.pt"
    with pytest.raises(KeyboardInterrupt):
        _train(CONFIG, state, stop_after=2)
    assert state.exists()
    resumed, history = _train(CONFIG, state)
    assert history["resumed_from_epoch"] == 2 and not state.exists()
    assert history["train_loss"] == whole_history["train_loss"]  # the first two epochs come from the state
    for (name, a), b in zip(whole.state_dict().items(), resumed.state_dict().values(), strict=True):
        assert torch.equal(a, b), name


def test_a_state_of_other_settings_is_not_used(tmp_path):
    state = tmp_path / "cut.state.pt"
    with pytest.raises(KeyboardInterrupt):
        _train(CONFIG, state, stop_after=1)
    other = DCAETrainConfig(**{**CONFIG.__dict__, "lr": 5e-4})
    _, history = _train(other, state)
    assert history["resumed_from_epoch"] == 0 and len(history["train_loss"]) == 3
