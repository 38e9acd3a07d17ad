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

Cost: each member is one ``learners.train.fit_lstm`` training, so K - 1 members cost K - 1 trainings of
the main LSTM. With ``LSTMTrainConfig.workers`` > 1 on the CPU, ``fit_lstms`` trains the main LSTM and
the members side by side in that many forked processes, each on one torch thread (a small LSTM gains little
from a second intra-op thread, much from a second process); every model is the one its seed gives on
one thread, whichever process trains it. A batched pass (the K members' parameters stacked, one
recurrence over a member axis, a hand-written backward pass) was built and checked against
``nn.LSTM``, and was 1.5-1.7x slower on this project's CPU than the members one after another:
``nn.LSTM``'s CPU kernel runs near the matrix products' cost, which batching does not reduce.
``benchmarks/lstm_ensemble_cost.py`` measures these; docs/learners.md has the figures.
"""

from __future__ import annotations

import multiprocessing
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

import numpy as np
import torch

from learners.configs import LSTMConfig, LSTMTrainConfig
from learners.episodes.errors import UserError
from learners.lstm import SequenceLSTM, queue_predictions
from learners.train import fit_lstm, resolve_device, seed_everything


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
    _, _, members, info = _fit_ensemble(config, train_sequences, held_out_sequences, tcfg, extra, with_main=False)
    return members, info


def fit_main_and_members(config: LSTMConfig, train_sequences: Sequence[np.ndarray],
                         held_out_sequences: Sequence[np.ndarray], train_config: LSTMTrainConfig
                         ) -> tuple[SequenceLSTM, dict, list[SequenceLSTM], dict | None]:
    """The main LSTM (every training episode, the run's seed: as without an ensemble) and its
    ``train_config.ensemble - 1`` members, side by side with ``train_config.workers`` > 1.

    Returns:
        ``(main, its history, members, members' info or None without members)``.
    """
    main, history, members, info = _fit_ensemble(config, train_sequences, held_out_sequences, train_config,
                                                 train_config.ensemble - 1, with_main=True)
    return main, history, members, info if members else None


def _fit_ensemble(config, train_sequences, held_out_sequences, tcfg, extra: int, with_main: bool):
    start = time.perf_counter()
    plan = member_plan(len(train_sequences), tcfg.seed, extra)
    sets = [[train_sequences[i] for i in r] for _, r in plan]
    seeds = [seed for seed, _ in plan]
    if with_main:
        sets, seeds = [list(train_sequences), *sets], [tcfg.seed, *seeds]
    trained = fit_lstms(config, sets, held_out_sequences, seeds, tcfg)
    main, history = trained.pop(0) if with_main else (None, None)
    info = members_record(plan, [h for _, h in trained], time.perf_counter() - start)
    return main, history, [m for m, _ in trained], info


def member_plan(episodes: int, seed: int, extra: int) -> list[tuple[int, np.ndarray]]:
    """``(seed, bootstrap resample of the training episodes' indices)`` of each of the ``extra`` members."""
    seeds = member_seeds(seed, extra)
    return list(zip(seeds, bootstrap_resamples(episodes, seeds) if extra else [], strict=True))


def members_record(plan: Sequence[tuple[int, np.ndarray]], histories: Sequence[dict], wall_s: float) -> dict:
    """What the checkpoint records of the members: seeds, resamples, final losses, wall time."""
    return {"seeds": [s for s, _ in plan], "resamples": [r.tolist() for _, r in plan],
            "final_train_loss": [h["train_loss"][-1] for h in histories],
            "final_held_out_loss": [h["held_out_loss"][-1] if h["held_out_loss"] else None for h in histories],
            "wall_s": wall_s}


def fit_lstms(config: LSTMConfig, train_sets: Sequence[Sequence[np.ndarray]], held_out_sequences: Sequence[np.ndarray],
              seeds: Sequence[int], train_config: LSTMTrainConfig) -> list[tuple[SequenceLSTM, dict]]:
    """One LSTM per ``(training set, seed)``, each seeded as ``seed_everything(seed)`` then ``fit_lstm`` with that
    seed; ``(model in eval mode on the CPU, history)`` in order.

    With ``train_config.workers`` > 1 and a CPU device they train side by side in that many processes (one
    torch thread each, one progress bar over all of them); otherwise one after another here.
    """
    tcfg = train_config
    workers = min(tcfg.workers, len(seeds))
    if workers <= 1 or resolve_device(tcfg.device).type != "cpu":
        return [_fit_one(config, list(sequences), list(held_out_sequences), replace(tcfg, seed=seed))
                for sequences, seed in zip(train_sets, seeds, strict=True)]
    one_thread = replace(tcfg, threads=1, progress=False, workers=1)
    # fork: spawn would re-import the caller's __main__, which breaks scripts without a main guard; the
    # children run torch on one thread (no OpenMP pool inherited in use), as DataLoader's fork workers do.
    context = multiprocessing.get_context("fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn")
    done = context.Array("l", len(seeds), lock=False)  # iterations finished, per model, for the bar
    with ProcessPoolExecutor(workers, mp_context=context, initializer=_init_worker, initargs=(done,)) as pool:
        futures = [pool.submit(_fit_in_worker, k, config, list(sequences), list(held_out_sequences),
                               replace(one_thread, seed=seed))
                   for k, (sequences, seed) in enumerate(zip(train_sets, seeds, strict=True))]
        _show_progress(futures, done, tcfg.iterations * len(seeds), tcfg.progress, workers)
        results = [f.result() for f in futures]
    out = []
    for state, history in results:
        model = SequenceLSTM(config)
        model.load_state_dict({name: torch.from_numpy(value) for name, value in state.items()})
        out.append((model.eval(), history))
    return out


def _fit_one(config: LSTMConfig, sequences: list, held_out: list, tcfg: LSTMTrainConfig,
             on_progress=None) -> tuple[SequenceLSTM, dict]:
    seed_everything(tcfg.seed)  # the model's initialisation; fit_lstm seeds its batches and noise from tcfg.seed
    model = SequenceLSTM(config)
    history = fit_lstm(model, sequences, held_out, tcfg, on_progress=on_progress)
    return model.cpu().eval(), history


_DONE = None  # a worker's view of the shared per-model iteration counters


def _init_worker(done) -> None:
    global _DONE
    _DONE = done


def _fit_in_worker(k: int, config: LSTMConfig, sequences: list, held_out: list, tcfg: LSTMTrainConfig):
    def on_progress(iterations: int) -> None:
        _DONE[k] = iterations

    model, history = _fit_one(config, sequences, held_out, tcfg, on_progress)
    # numpy arrays, not tensors: a tensor result is pickled through torch's shared-memory storage sharing,
    # whose lock a forked worker can inherit held (seen: a worker hung in UntypedStorage._share_fd_cpu_
    # after 3000 iterations, in experiment paper); plain arrays are pickled by value, the same numbers.
    return {name: value.detach().cpu().numpy() for name, value in model.state_dict().items()}, history


def _show_progress(futures, done, total: int, enabled: bool, workers: int) -> None:
    """One bar over every model's iterations while the workers train (they report every ``eval_every``)."""
    from concurrent.futures import FIRST_EXCEPTION, wait

    from tqdm import tqdm

    with tqdm(total=total, desc=f"LSTMs ({len(futures)}, {workers} processes)", unit="it", disable=not enabled,
              dynamic_ncols=True) as bar:
        pending = set(futures)
        while pending:
            finished, pending = wait(pending, timeout=0.5, return_when=FIRST_EXCEPTION)
            if any(f.exception() is not None for f in finished):
                return  # result() raises it
            if sum(done) > bar.n:  # redraw only on news: a log file keeps one line per report, not per poll
                bar.set_postfix(models_done=len(futures) - len(pending), refresh=False)
                bar.update(sum(done) - bar.n)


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
