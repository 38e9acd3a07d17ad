"""What the ``ensemble`` and ``feature_novelty`` signals cost: training K LSTMs two ways, and the online step.

    python benchmarks/lstm_ensemble_cost.py [--iterations 200] [--members 5] [--rounds 3] [--steps 300] [--threads 1]

1. Training the K - 1 extra members (the main LSTM trains as before either way), the paper's LSTM
   (2 x 100 units, window 30, batch 32) on synthetic 16-dimensional episodes:
   * sequential: ``learners.ensemble.fit_ensemble_members``, ``fit_lstm`` once per member, one after another;
   * processes: the same with ``LSTMTrainConfig.workers=2`` (two forked processes, one torch thread each;
     what the demo and the paper experiment run), its process start-up included;
   * batched: the members' parameters stacked on a member axis and trained in one pass (``BatchedLSTMs``
     below: one recurrence over all members, a hand-written backward pass through time, per-member
     gradient clipping, one Adam). It is checked against ``nn.LSTM`` (outputs and gradients) first.
   Both run ``--iterations`` iterations per member; the per-iteration cost is extrapolated to 3000.
2. ``OnlinePredictor.step`` on one thread with the default DCAE and LSTM (untrained weights: the cost does
   not depend on them), with and without 4 members and a 4000-row feature bank.

Not a ``bench_*.py`` (``benchmarks/run.py`` does not collect it): a measurement with its own arguments, whose
figures docs/learners.md quotes. The batched module lives here, not in ``learners``, because it lost.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from torch import nn

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from learners.configs import LSTMConfig, LSTMTrainConfig  # noqa: E402
from learners.ensemble import bootstrap_resamples, fit_ensemble_members, member_seeds  # noqa: E402
from learners.lstm import SequenceLSTM, make_windows, window_batch  # noqa: E402
from learners.train import seed_everything  # noqa: E402


class _Recurrence(torch.autograd.Function):
    """K members' LSTM recurrence, gate order (i, f, g, o) as ``nn.LSTM``: gx (K, T, B, 4H) with both biases,
    w (K, H, 4H) = W_hh transposed -> hs (K, T, B, H) from a zero state; backward through time by hand."""

    @staticmethod
    def forward(ctx, gx, w):
        k, steps, b, g4 = gx.shape
        hid = g4 // 4
        acts = torch.empty_like(gx)
        cs = gx.new_empty(k, steps, b, hid)
        tcs, hs = torch.empty_like(cs), torch.empty_like(cs)
        h = c = gx.new_zeros(k, b, hid)
        for t in range(steps):
            g = torch.baddbmm(gx[:, t], h, w)
            a = torch.sigmoid(g, out=acts[:, t])
            torch.tanh(g[..., 2 * hid:3 * hid], out=a[..., 2 * hid:3 * hid])
            c = torch.addcmul(a[..., hid:2 * hid] * c, a[..., :hid], a[..., 2 * hid:3 * hid], out=cs[:, t])
            h = torch.mul(a[..., 3 * hid:], torch.tanh(c, out=tcs[:, t]), out=hs[:, t])
        ctx.save_for_backward(w, acts, cs, tcs, hs)
        return hs

    @staticmethod
    def backward(ctx, dout):
        w, acts, cs, tcs, hs = ctx.saved_tensors
        k, steps, b, g4 = acts.shape
        hid = g4 // 4
        i, f, cand, o = acts.split(hid, -1)
        c_prev = torch.cat([cs.new_zeros(k, 1, b, hid), cs[:, :-1]], 1)
        local = torch.cat([cand * i * (1 - i), c_prev * f * (1 - f), i * (1 - cand * cand), tcs * o * (1 - o)], -1)
        through_c = o * (1 - tcs * tcs)
        dgates = torch.empty_like(acts)
        wt = w.transpose(1, 2).contiguous()
        dh, dc = dout.new_zeros(k, b, hid), dout.new_zeros(k, b, hid)
        for t in reversed(range(steps)):
            dh = dh + dout[:, t]
            dc = torch.addcmul(dc, dh, through_c[:, t])
            torch.mul(torch.cat([dc, dc, dc, dh], -1), local[:, t], out=dgates[:, t])
            dc = dc * f[:, t]
            dh = torch.bmm(dgates[:, t], wt)
        dw = torch.bmm(hs[:, :-1].reshape(k, (steps - 1) * b, hid).transpose(1, 2),
                       dgates[:, 1:].reshape(k, (steps - 1) * b, g4))
        return dgates, dw


class BatchedLSTMs(nn.Module):
    """K ``SequenceLSTM``s with stacked parameters: ``forward(x (K, B, T, D)) -> (K, B, T, D)``."""

    def __init__(self, models: list[SequenceLSTM]) -> None:
        super().__init__()
        self.config = models[0].config
        self.names = list(models[0].state_dict())
        self.stacked = nn.ParameterList([nn.Parameter(torch.stack([m.state_dict()[n] for m in models]))
                                         for n in self.names])

    def p(self, name: str) -> torch.Tensor:
        return self.stacked[self.names.index(name)]

    def forward(self, x):
        k, b, steps, _ = x.shape
        h = x.transpose(1, 2).reshape(k, steps * b, -1)
        for layer in range(self.config.num_layers):
            bias = (self.p(f"lstm.bias_ih_l{layer}") + self.p(f"lstm.bias_hh_l{layer}"))[:, None]
            gx = torch.baddbmm(bias, h, self.p(f"lstm.weight_ih_l{layer}").transpose(1, 2)).view(k, steps, b, -1)
            h = _Recurrence.apply(gx, self.p(f"lstm.weight_hh_l{layer}").transpose(1, 2).contiguous())
            h = h.reshape(k, steps * b, -1)
        y = torch.baddbmm(self.p("head.bias")[:, None], h, self.p("head.weight").transpose(1, 2))
        return y.view(k, steps, b, -1).transpose(1, 2)


def fit_batched(ens: BatchedLSTMs, train, resamples, cfg: LSTMTrainConfig) -> float:
    """The members' training in one pass (same sampling, noise, loss, clipping and Adam as ``fit_lstm``); wall s."""
    windows = make_windows(train, ens.config.window)
    x_all, y_all, m_all = (torch.from_numpy(a) for a in window_batch(train, windows))
    by_ep: dict[int, list[int]] = {}
    for w, (e, _, _) in enumerate(windows):
        by_ep.setdefault(e, []).append(w)
    pools = [np.concatenate([by_ep[int(e)] for e in r]) for r in resamples]
    rng, gen = np.random.default_rng(cfg.seed), torch.Generator().manual_seed(cfg.seed)
    params = list(ens.parameters())
    opt = torch.optim.Adam(params, lr=cfg.lr)
    start = time.perf_counter()
    for _ in range(cfg.iterations):
        idx = torch.from_numpy(np.stack([p[rng.integers(len(p), size=cfg.batch_size)] for p in pools]))
        x, y, mask = x_all[idx], y_all[idx], m_all[idx]
        x = x + ens.config.input_noise_std * torch.randn(x.shape, generator=gen)
        per_step = (ens(x) - y).pow(2).mean(-1)
        loss = (per_step * mask).sum((1, 2)) / mask.sum((1, 2)).clamp_min(1.0)
        opt.zero_grad(set_to_none=True)
        loss.sum().backward()  # a sum: each member's gradient is its own loss's
        norms = sum(q.grad.flatten(1).square().sum(1) for q in params).sqrt()  # clip each member on its own
        factor = (cfg.grad_clip / (norms + 1e-6)).clamp(max=1.0)
        for q in params:
            q.grad.mul_(factor.view(-1, *([1] * (q.dim() - 1))))
        opt.step()
    return time.perf_counter() - start


def check_against_nn_lstm() -> float:
    """Largest difference of outputs and gradients between the batched module and K ``nn.LSTM``s."""
    torch.manual_seed(0)
    models = [SequenceLSTM(LSTMConfig(hidden_size=12, num_layers=2, window=7)) for _ in range(3)]
    ens = BatchedLSTMs(models)
    x = torch.randn(3, 5, 7, 16)
    y = ens(x)
    y.square().sum().backward()
    worst = 0.0
    for k, m in enumerate(models):
        yk, _ = m(x[k])
        yk.square().sum().backward()
        yk, y = yk.detach(), y.detach()
        worst = max(worst, float((yk - y[k]).abs().max()))
        for n, q in m.named_parameters():
            worst = max(worst, float((q.grad - ens.p(n).grad[k]).abs().max() / (q.grad.abs().max() + 1e-12)))
    return worst


def episodes(n: int = 8, frames: int = 120) -> list[np.ndarray]:
    """Normalised 16-dimensional periodic episodes of different phases (the shape of the real inputs)."""
    out = []
    for e in range(n):
        a = 2 * np.pi * np.arange(frames)[:, None] / 40 + e * 0.8 + np.arange(16) * 0.4
        out.append((0.8 * np.sin(a)).astype(np.float32))
    return out


def training(iterations: int, members: int, rounds: int) -> dict:
    """The best of ``rounds`` interleaved rounds of each way (the machine is shared: interleaving is fairer)."""
    config, train = LSTMConfig(), episodes()
    cfg = LSTMTrainConfig(iterations=iterations, progress=False, device="cpu")
    extra = members - 1
    seeds = member_seeds(cfg.seed, extra)
    sequential = batched = processes = float("inf")
    for _ in range(rounds):
        _, info = fit_ensemble_members(config, train, [], cfg, extra)
        sequential = min(sequential, info["wall_s"])
        _, info = fit_ensemble_members(config, train, [], replace(cfg, threads=1, workers=2), extra)
        processes = min(processes, info["wall_s"])
        models = []
        for s in seeds:
            seed_everything(s)
            models.append(SequenceLSTM(config))
        batched = min(batched, fit_batched(BatchedLSTMs(models), train, bootstrap_resamples(len(train), seeds), cfg))
    per_it = {"sequential": sequential / iterations, "processes": processes / iterations,
              "batched": batched / iterations}
    return {"extra_members": extra, "iterations": iterations, **{f"{k}_s": v * iterations for k, v in per_it.items()},
            **{f"{k}_ms_per_iteration": 1e3 * v for k, v in per_it.items()},
            **{f"{k}_s_at_3000": 3000 * v for k, v in per_it.items()}}


def online(steps: int, members: int) -> dict:
    from learners.checkpoint import load_dcae, save_dcae, save_lstm
    from learners.confidence import Calibration
    from learners.dcae import DCAE
    from learners.feature_bank import FeatureBank
    from learners.image_normaliser import ImageNormaliser
    from learners.lstm import MinMaxNormaliser
    from learners.predictor import OnlinePredictor, load_predictor
    from learners.synthetic import disk_frames, sinusoid_joints

    with tempfile.TemporaryDirectory() as tmp:
        torch.manual_seed(0)
        save_dcae(Path(tmp) / "d.pt", DCAE(), ImageNormaliser("rgb"), Calibration(), {}, {})
        dcae = load_dcae(Path(tmp) / "d.pt")
        config = LSTMConfig()
        norm = MinMaxNormaliser(tuple([-1.0] * 16), tuple([1.0] * 16))
        rng = np.random.default_rng(0)
        bank = FeatureBank(rng.uniform(-0.9, 0.9, (4000, 16)), rng.integers(0, 300, 4000), np.zeros(4000), 5, 10,
                           4000)
        save_lstm(Path(tmp) / "l.pt", SequenceLSTM(config), norm, Calibration(), {}, {}, dcae,
                  [SequenceLSTM(config) for _ in range(members - 1)], bank)
        full = load_predictor(Path(tmp) / "l.pt", Path(tmp) / "d.pt", mc_samples=8)
        plain = OnlinePredictor(full.dcae, full.lstm, mc_samples=8)
        plain.members, plain.bank = (), None
        rgb, q = disk_frames(steps, "s1")[0], sinusoid_joints(steps)
        out = {}
        for _ in range(2):  # interleaved rounds, the best of each
            for name, predictor in (("without", plain), ("with", full)):
                predictor.reset()
                times = []
                for t in range(steps):
                    start = time.perf_counter()
                    predictor.step({"rgb": rgb[t], "joint_pos": q[t]})
                    times.append(time.perf_counter() - start)
                times = times[config.window:]  # a full queue
                best = out.get(name, (1e9, 1e9))
                out[name] = min(best[0], 1e3 * statistics.mean(times)), min(best[1], 1e3 * np.quantile(times, 0.95))
        return {f"step_ms_{k}_mean_p95": v for k, v in out.items()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--iterations", type=int, default=200, help="iterations per member (default %(default)s)")
    parser.add_argument("--members", type=int, default=5, help="K, the main LSTM included (default %(default)s)")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved training rounds (default %(default)s)")
    parser.add_argument("--steps", type=int, default=300, help="online predictor steps (default %(default)s)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default %(default)s)")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    print(f"batched vs nn.LSTM, largest relative difference (outputs, gradients): {check_against_nn_lstm():.2e}")
    print("training:", {k: round(v, 3) if isinstance(v, float) else v for k, v in
                        training(args.iterations, args.members, args.rounds).items()}, flush=True)
    print("online:", {k: tuple(round(x, 2) for x in v) for k, v in online(args.steps, args.members).items()})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
