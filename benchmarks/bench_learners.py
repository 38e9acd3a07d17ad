"""Learners benchmarks: DCAE training throughput against a straightforward baseline, DCAE and LSTM latencies.

`python benchmarks/run.py --only learners [--quick]`, or `python benchmarks/bench_learners.py [--quick]`.

Figures (CPU, measured in the same run):
- DCAE training images/s with 1 and 2 torch threads: `learners.train.fit_dcae` against a straightforward
  implementation of the same network (the paper's DCAE, same init, same batch 32 and Adam): a torch
  `Dataset` reading each frame from the HDF5 file in `__getitem__`, a `DataLoader` (batch 32, shuffle,
  no workers), NCHW float32, `nn.ConvTranspose2d`, `loss.item()` every step. Goal >= 2x.
  A third figure times the baseline's *compute path only* (preloaded float batches), to show how much
  of the gain is the network's execution rather than the data pipeline.
- DCAE training images/s, 2 threads, against the loop as it stood before issue 33 (2026-12-25): the same
  preloaded uint8, channels-last, bf16-autocast loop, but autograd through the sub-pixel decoder layers
  (instead of their written-out adjoint backward), the decoder's input left NCHW, unfused Adam and the
  reconstruction loss as five tensor ops. Goal >= 2x and >= 1,000 images/s (issue 33).
- DCAE encode latency per crop, one thread (goal <= 2 ms); the predictor's full DCAE work per step
  (encode + reconstruction for novelty); LSTM step latency with a full queue, one thread (goal <= 0.5 ms);
  a whole `OnlinePredictor.step`.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.data import DataLoader, Dataset

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(ROOT))

from timing import latency_ms  # noqa: E402  - benchmarks/ is on the path: `python benchmarks/run.py`

from learners.dcae import DCAE, DCAEConfig, to_float_images  # noqa: E402
from learners.layers import SubPixelConvTranspose2d, subpixel_conv_transpose2d  # noqa: E402
from learners.lstm import LSTMConfig, SequenceLSTM  # noqa: E402
from learners.predictor import QueuedLSTM  # noqa: E402
from learners.synthetic import write_synthetic_episodes  # noqa: E402
from learners.train import DCAETrainConfig, fit_dcae, resolve_precision, thread_limit  # noqa: E402


class FrameDataset(Dataset):
    """The straightforward baseline's data: one HDF5 read and one float conversion per frame."""

    def __init__(self, path: Path) -> None:
        self.path = path
        with h5py.File(path, "r") as f:
            self.index = [(name, t) for name in f["data"] for t in range(int(f["data"][name].attrs["num_samples"]))]
        self._file = None

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, i: int) -> torch.Tensor:
        if self._file is None:
            self._file = h5py.File(self.path, "r")
        name, t = self.index[i]
        frame = self._file["data"][name]["obs"]["rgb"][t]
        return torch.from_numpy(frame).permute(2, 0, 1).float() / 255.0


def baseline_train(path: Path, threads: int, epochs: int, preloaded: torch.Tensor | None = None) -> float:
    """Images/s of the straightforward loop; with ``preloaded`` float batches it skips the data pipeline."""
    with thread_limit(threads):
        torch.manual_seed(0)
        model = DCAE(DCAEConfig(fast_deconv=False))
        opt = torch.optim.Adam(model.parameters(), lr=1e-3)
        batches = (list(preloaded.split(32)) if preloaded is not None
                   else DataLoader(FrameDataset(path), batch_size=32, shuffle=True))
        model.train()
        losses, seen = [], 0
        start = time.perf_counter()
        for _ in range(epochs):
            for x in batches:
                opt.zero_grad()
                recon, _ = model(x)
                loss = F.mse_loss(recon, x)
                loss.backward()
                opt.step()
                losses.append(loss.item())
                seen += len(x)
        return seen / (time.perf_counter() - start)


class _AutogradSubPixel(torch.nn.ConvTranspose2d):
    """The sub-pixel layer before issue 33: its forward differentiated by autograd, its input taken as it comes."""

    def forward(self, x: torch.Tensor, output_size=None) -> torch.Tensor:
        return subpixel_conv_transpose2d(x, self.weight, self.bias, self.stride[0], self.padding[0],
                                         self.output_padding[0])


def previous_loop_train(images: np.ndarray, threads: int, epochs: int) -> float:
    """Images/s of `fit_dcae`'s loop as it stood before issue 33 (the module docstring lists what differs)."""
    with thread_limit(threads):
        torch.manual_seed(0)
        model = DCAE()
        for i, layer in enumerate(model.decoder_conv):
            if isinstance(layer, SubPixelConvTranspose2d):
                old = _AutogradSubPixel(layer.in_channels, layer.out_channels, layer.kernel_size, layer.stride,
                                        layer.padding, output_padding=layer.output_padding)
                old.load_state_dict(layer.state_dict())
                model.decoder_conv[i] = old
        model.to(memory_format=torch.channels_last).train()
        opt = torch.optim.Adam(model.parameters(), lr=1e-3)
        data, gen = torch.from_numpy(images), torch.Generator().manual_seed(0)
        start = time.perf_counter()
        for _ in range(epochs):
            for idx in torch.randperm(len(data), generator=gen).split(32):
                x = to_float_images(data.index_select(0, idx))
                with torch.autocast("cpu", dtype=torch.bfloat16):
                    recon, _ = model(x)
                err = (recon.float() - x).pow(2)
                weight = torch.ones_like(err[:, :1])
                loss = (err * weight).mean() / weight.mean()
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
        return epochs * len(data) / (time.perf_counter() - start)


def fast_train(images: np.ndarray, threads: int, epochs: int) -> tuple[float, str]:
    torch.manual_seed(0)
    model = DCAE()
    history = fit_dcae(model, images, None, DCAETrainConfig(epochs=epochs, threads=threads, device="cpu",
                                                            progress=False))
    return history["images_per_s"], history["precision"]


def _figure(name: str, value: float, unit: str, goal: str, met: bool | None, notes: str,
            baseline: float | None = None) -> dict:
    fig = {"figure": name, "value": round(value, 4), "unit": unit, "goal": goal, "met": met, "notes": notes}
    if baseline is not None:
        fig.update(baseline=round(baseline, 4), ratio=round(value / baseline, 3))
    return fig


def training_figures(quick: bool, workdir: Path) -> list[dict]:
    frames, episodes = 64, (4 if quick else 16)  # 256 or 1024 crops
    rounds, epochs = (1, 1) if quick else (3, 1)
    path = write_synthetic_episodes(workdir / "bench.h5", [
        {"position": f"s{1 + k % 7}", "bowl": ("yellow", "green")[k % 2], "phase": 0.3 * k, "frames": frames}
        for k in range(episodes)])
    with h5py.File(path, "r") as f:
        images = np.concatenate([f["data"][f"demo_{k}"]["obs"]["rgb"][()] for k in range(episodes)])
    images = np.ascontiguousarray(images.transpose(0, 3, 1, 2))
    preloaded = torch.from_numpy(images).float() / 255.0
    # Warm up oneDNN's kernel caches for both implementations before anything is timed.
    baseline_train(path, 1, 1, preloaded[:64])
    fast_train(images[:64], 1, 1)
    out = []
    for threads in (1, 2):
        base, fast, compute = [], [], []
        for _ in range(rounds):  # interleaved, best of each: the machine is shared
            base.append(baseline_train(path, threads, epochs))
            fast_ips, precision = fast_train(images, threads, epochs)
            fast.append(fast_ips)
            if threads == 1:
                compute.append(baseline_train(path, threads, epochs, preloaded))
        notes = (f"{len(images)} synthetic 130x130 RGB crops x {epochs * rounds} epoch(s), batch 32, Adam; "
                 f"learners: preloaded uint8, channels-last, sub-pixel deconv, {precision} autocast; "
                 f"baseline: h5py Dataset + DataLoader, NCHW fp32, nn.ConvTranspose2d")
        out.append(_figure(f"DCAE training throughput, {threads} thread(s)", max(fast), "images/s",
                           ">= 2x baseline", max(fast) >= 2 * max(base), notes, max(base)))
        if compute:
            out.append(_figure("DCAE training throughput, 1 thread, vs the baseline's compute path alone",
                               max(fast), "images/s", "-", None,
                               "baseline fed preloaded float batches (no HDF5, no DataLoader): the part of the "
                               "gain that is the network's execution", max(compute)))
    previous, now = [], []
    for _ in range(rounds + 1):  # interleaved, best of each: the host's speed drifts over minutes
        previous.append(previous_loop_train(images, 2, epochs))
        now.append(fast_train(images, 2, epochs)[0])
    out.append(_figure("DCAE training throughput, 2 threads, vs the loop before issue 33", max(now), "images/s",
                       ">= 2x and >= 1,000 images/s", max(now) >= max(2 * max(previous), 1000.0),
                       f"{len(images)} synthetic crops, batch 32, Adam, bf16 autocast where native; before: "
                       f"autograd through the sub-pixel layers, NCHW decoder input, unfused Adam, five-op MSE",
                       max(previous)))
    return out


def latency_figures(quick: bool) -> list[dict]:
    calls = 200 if quick else 1000
    out = []
    with thread_limit(1), torch.inference_mode():
        model = DCAE().eval()
        crop = torch.randint(0, 256, (1, 3, 130, 130), dtype=torch.uint8)
        median, p90 = latency_ms(lambda: model.encode(crop.float().mul_(1 / 255)), calls)
        out.append(_figure("DCAE encode latency per crop, 1 thread", median, "ms", "<= 2 ms", median <= 2.0,
                           f"uint8 crop -> 10 features, inference_mode, fp32; p90 {p90:.3f} ms"))

        def full():
            x = crop.float().mul_(1 / 255)
            trunk = model.encoder_conv(x)
            z = model.encoder_fc(trunk)
            (model.decode(z) - x).pow(2).mean()
            model.mc_features_from_trunk(trunk, 8)

        median, p90 = latency_ms(full, calls)
        out.append(_figure("DCAE per predictor step (encode + reconstruction + 8 MC-dropout heads), 1 thread",
                           median, "ms", "-", None, f"what OnlinePredictor.step spends in the DCAE; p90 {p90:.3f} ms"))

        cfg = LSTMConfig()
        queue = QueuedLSTM(SequenceLSTM(cfg).eval(), cfg.window)
        x = np.zeros(cfg.input_dim, np.float32)
        for _ in range(cfg.window):
            queue.push(x)
        median, p90 = latency_ms(lambda: queue.push(x), calls)
        out.append(_figure("LSTM step latency (full queue), 1 thread", median, "ms", "<= 0.5 ms", median <= 0.5,
                           f"{cfg.num_layers} layers x {cfg.hidden_size} units, queue of {cfg.window} steps re-run "
                           f"from a zero state each step; p90 {p90:.3f} ms"))
    return out


def predictor_figure(quick: bool, workdir: Path) -> list[dict]:
    from learners.checkpoint import load_dcae, save_dcae, save_lstm
    from learners.confidence import Calibration, calibrate
    from learners.image_normaliser import ImageNormaliser
    from learners.lstm import MinMaxNormaliser
    from learners.predictor import OnlinePredictor

    calib = Calibration((calibrate("novelty", [0.01, 0.02]),
                         calibrate("mc_variance", [0.1, 0.2], params={"samples": 8})))
    save_dcae(workdir / "d.pt", DCAE(), ImageNormaliser("rgb"), calib, {}, {})
    dcae = load_dcae(workdir / "d.pt")
    cfg = LSTMConfig()
    save_lstm(workdir / "l.pt", SequenceLSTM(cfg), MinMaxNormaliser((0.0,) * 16, (1.0,) * 16),
              Calibration((calibrate("surprise", [0.01, 0.02]),)), {}, {}, dcae)
    from learners.checkpoint import load_lstm

    old = torch.get_num_threads()
    predictor = OnlinePredictor(dcae, load_lstm(workdir / "l.pt"), threads=1)
    rng = np.random.default_rng(0)
    obs = {"rgb": rng.integers(0, 256, (130, 130, 3), dtype=np.uint8), "joint_pos": np.zeros(6)}
    median, p90 = latency_ms(lambda: predictor.step(obs), 100 if quick else 500, warmup=cfg.window + 5)
    torch.set_num_threads(old)
    return [_figure("OnlinePredictor.step (DCAE + MC-dropout 8 + LSTM + confidence), 1 thread", median, "ms",
                    "<= 100 ms (the 10 Hz control period)", median <= 100.0, f"p90 {p90:.3f} ms")]


def run(quick: bool) -> list[dict]:
    with tempfile.TemporaryDirectory() as tmp:
        figures = training_figures(quick, Path(tmp))
        figures += latency_figures(quick)
        figures += predictor_figure(quick, Path(tmp))
    precision = resolve_precision("auto", torch.device("cpu"))
    for f in figures:
        f["notes"] += f" [torch {torch.__version__}, cpu auto precision {precision}]"
    return figures


if __name__ == "__main__":
    for fig in run(quick="--quick" in sys.argv):
        print(fig)
