"""The ``ensemble`` confidence signal: K LSTM-RNNs whose disagreement on the next joints says "not seen this".

K counts every LSTM, the main one included (``LSTMTrainConfig.ensemble``, ``workbench train lstm
--ensemble K``; 1 = off). The main LSTM, the one the policy acts on, is trained exactly as without an
ensemble (every training episode, the run's seed). The K - 1 extra members share its config and
optimiser settings; each trains on a bootstrap resample of the training episodes (as many draws with
replacement as there are episodes) under its own seed (``seed + 1`` ... ``seed + K - 1``: its own
initialisation, batches and input noise). Online they run over the predictor's one queue, and

    ensemble = mean over joints j of var_k(prediction_k[j])      (normalised units; unbiased, over all K)

Where the demonstrations went, every member has seen most of them and they agree; away from them each
extrapolates in its own way and the variance grows (a bootstrap ensemble's uncertainty: Lakshminarayanan
et al. 2017; ThriftyDAgger's novelty is an ensemble's variance too). Only the joints count: they are
what the policy acts on, and the features already have ``surprise``.

Cost: the members train one after another with ``learners.train.fit_lstm``, so K - 1 members cost
K - 1 trainings of the main LSTM. A batched pass (the K members' parameters stacked, one recurrence
over a member axis, a hand-written backward pass) was built and checked against ``nn.LSTM``, and was
1.5-1.7x slower on this project's CPU than the members one after another: ``nn.LSTM``'s CPU kernel runs
near the matrix products' cost, which batching does not reduce. ``benchmarks/lstm_ensemble_cost.py``
measures both; docs/learners.md has the figures.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import torch

from learners.configs import LSTMConfig, LSTMTrainConfig
from learners.episodes.errors import UserError
from learners.lstm import SequenceLSTM, queue_predictions
from learners.train import fit_lstm, seed_everything


def member_seeds(seed: int, extra: int) -> list[int]:
    """Seeds of the ``extra`` members (the main LSTM keeps ``seed``)."""
    return [seed + 1 + k for k in range(extra)]


def bootstrap_resamples(episodes: int, seeds: Sequence[int]) -> list[np.ndarray]:
    """Per seed, a bootstrap resample of the episode indices: ``episodes`` draws with replacement, sorted."""
    if episodes < 1:
        raise UserError("an LSTM ensemble needs at least one training episode")
    return [np.sort(np.random.default_rng([int(s), 7]).integers(episodes, size=episodes)) for s in seeds]


def fit_ensemble_members(config: LSTMConfig, train_sequences: Sequence[np.ndarray],
                         held_out_sequences: Sequence[np.ndarray] = (), train_config: LSTMTrainConfig | None = None,
                         extra: int = 4) -> tuple[list[SequenceLSTM], dict]:
    """Train the ``extra`` members beside a main LSTM (see the module docstring).

    Args:
        config: the main LSTM's config (every member uses it).
        train_sequences: the normalised ``(T_i, D)`` training episodes the main LSTM trains on.
        train_config: the main LSTM's settings; each member replaces only its ``seed``.

    Returns:
        ``(members, info)``: the members in eval mode on the CPU, and ``{"seeds", "resamples" (episode indices
        per member), "final_train_loss", "final_held_out_loss" (per member), "wall_s"}``.
    """
    tcfg = train_config or LSTMTrainConfig()
    if extra < 0:
        raise UserError(f"an LSTM ensemble cannot have {extra} extra members; use 0 (off) or more")
    seeds = member_seeds(tcfg.seed, extra)
    resamples = bootstrap_resamples(len(train_sequences), seeds) if extra else []
    members, info = [], {"seeds": seeds, "resamples": [r.tolist() for r in resamples], "final_train_loss": [],
                         "final_held_out_loss": []}
    start = time.perf_counter()
    for seed, resample in zip(seeds, resamples, strict=True):
        seed_everything(seed)  # the member's initialisation; fit_lstm seeds its batches and noise from cfg.seed
        model = SequenceLSTM(config)
        history = fit_lstm(model, [train_sequences[i] for i in resample], held_out_sequences, replace(tcfg, seed=seed))
        members.append(model.cpu().eval())
        info["final_train_loss"].append(history["train_loss"][-1])
        info["final_held_out_loss"].append(history["held_out_loss"][-1] if history["held_out_loss"] else None)
    info["wall_s"] = time.perf_counter() - start
    return members, info


def stack_states(models: Sequence[SequenceLSTM]) -> dict[str, torch.Tensor]:
    """The members' weights as one state dict: each ``SequenceLSTM`` tensor with a leading member axis."""
    states = [m.state_dict() for m in models]
    return {name: torch.stack([s[name].detach().cpu() for s in states]) for name in states[0]}


def ensemble_predictions(models: Sequence[SequenceLSTM], sequence: np.ndarray, window: int) -> np.ndarray:
    """``queue_predictions`` of each model over one normalised sequence ``(T, D)``: ``(K, T, D)``."""
    return np.stack([queue_predictions(m, sequence, window) for m in models])


def disagreement(predictions: np.ndarray, joints: slice) -> np.ndarray:
    """The ``ensemble`` signal of ``(K, ..., D)`` normalised predictions: the mean over the ``joints`` dimensions
    of the (unbiased) variance across the K members, ``(...)``."""
    p = np.asarray(predictions, dtype=np.float64)[..., joints]
    if p.shape[0] < 2:
        raise UserError(f"the ensemble signal needs at least 2 members' predictions, got {p.shape[0]}")
    return p.var(axis=0, ddof=1).mean(-1)
