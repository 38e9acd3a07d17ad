"""CUDA paths (run with `pytest -m gpu` on a machine with a GPU; skipped elsewhere)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from learners.dcae import DCAE
from learners.train import DCAETrainConfig, evaluate_dcae, fit_dcae, resolve_device, seed_everything

pytestmark = [pytest.mark.gpu, pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")]


def test_dcae_trains_on_cuda_with_auto_device_and_returns_to_cpu():
    assert resolve_device("auto").type == "cuda"
    images = np.random.default_rng(0).integers(0, 256, (64, 3, 130, 130), dtype=np.uint8)
    seed_everything(0)
    model = DCAE()
    before = evaluate_dcae(model, images)["novelty"].mean()
    history = fit_dcae(model, images, images[:16], DCAETrainConfig(epochs=3, progress=False))
    assert history["device"].startswith("cuda") and history["precision"] in ("bf16", "fp32")
    assert next(model.parameters()).device.type == "cpu"
    assert evaluate_dcae(model, images)["novelty"].mean() < before
