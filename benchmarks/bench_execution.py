"""Execution figures: the real-time loop's rate with physics and its sense-predict-act time per tick.

The learned policy runs in the cell (low volume) with paper-size models trained briefly on synthetic
episodes (timing does not depend on what the weights learned). Baseline, in the same run: the same
loop with MC-dropout on (8 decoder passes a tick) and two torch threads, the settings a naive
deployment would keep.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")


def _models(root: Path) -> Path:
    from learners.data import EpisodeFilter
    from learners.jobs import train_dcae_job, train_lstm_job
    from learners.synthetic import write_synthetic_episodes
    from learners.train import DCAETrainConfig, LSTMTrainConfig

    data = write_synthetic_episodes(root / "synthetic.h5", [{"position": "s1", "frames": 40}] * 3)
    keep = [EpisodeFilter()]
    train_dcae_job([data], keep, "rgb", root / "dcae.pt", train_config=DCAETrainConfig(epochs=1, progress=False))
    train_lstm_job([data], keep, root / "dcae.pt", root / "lstm.pt",
                   train_config=LSTMTrainConfig(iterations=20, progress=False))
    return root / "lstm.pt"


def _loop(lstm: Path, seconds: float, mc_samples: int, threads: int) -> tuple[float, float, float]:
    """(mean sense-predict-act ms, p95 ms, achieved tick rate Hz) of the learned policy at 30 Hz ticks."""
    from learners.predictor import load_predictor
    from workbench.execution.learned import LearnedPolicy
    from workbench.execution.loop import LoopConfig, run_episode
    from workbench.sim.cell import CellConfig, ScoopCell

    with ScoopCell(CellConfig(volume="low")) as cell:
        predictor = load_predictor(lstm, threads=threads, mc_samples=mc_samples)
        config = LoopConfig(tick_hz=30.0, policy_hz=10.0, max_seconds=seconds)
        result = run_episode(cell, LearnedPolicy(predictor, horizon_s=seconds), config)
    return result.latency_ms["mean"], result.latency_ms["p95"], 30.0 * result.real_time_factor


def run(quick: bool) -> list[dict]:
    import torch

    seconds = 3.0 if quick else 8.0
    with tempfile.TemporaryDirectory() as tmp:
        lstm = _models(Path(tmp))
        fast_ms, fast_p95, fast_hz = _loop(lstm, seconds, mc_samples=0, threads=1)
        slow_ms, _, slow_hz = _loop(lstm, seconds, mc_samples=8, threads=2)
    torch.set_num_threads(1)
    return [
        {"figure": "sense-predict-act per prediction tick (crop render + DCAE + LSTM)", "value": fast_ms,
         "unit": "ms", "baseline": slow_ms, "ratio": slow_ms / fast_ms, "goal": "<= 10 ms", "met": fast_ms <= 10.0,
         "notes": f"p95 {fast_p95:.1f} ms; one torch thread, MC-dropout off"},
        {"figure": "loop rate with physics (30 Hz ticks, 10 Hz predictions, low volume)", "value": fast_hz,
         "unit": "ticks/s", "baseline": slow_hz, "ratio": fast_hz / slow_hz, "goal": ">= 30 Hz in real time",
         "met": fast_hz >= 30.0, "notes": "ticks per wall second, physics (8 steps a tick) included"},
    ]
