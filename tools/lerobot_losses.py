"""The training loss curves of `lerobot-train` runs, from their logs, as one figure.

    python tools/lerobot_losses.py docs/results/lerobot/comparison/act_train.log \
        docs/results/lerobot/comparison/diffusion_train.log --out docs/results/lerobot/comparison/training_loss.png

A log line of lerobot-train (0.4.4) reads `... step:1K smpl:8K ep:79 epch:19.75 loss:1.882 ...`; past 1,000 it
rounds the step to thousands, so the curve is drawn over the epochs (passes over the dataset), which it prints
exactly. Each log is one panel (the losses of ACT and Diffusion Policy are not on one
scale: ACT's is L1 + KL, Diffusion Policy's the noise's MSE).
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

LINE = re.compile(r"step:\S+ .*?epch:(?P<epoch>[\d.]+) loss:(?P<loss>[\d.]+)")


def read_losses(log: Path) -> tuple[list[float], list[float]]:
    epochs, losses = [], []
    for match in LINE.finditer(log.read_text(errors="replace")):
        epochs.append(float(match["epoch"]))
        losses.append(float(match["loss"]))
    if not epochs:
        raise SystemExit(f"{log}: no `step:... epch:... loss:...` lines (is it a lerobot-train log?)")
    return epochs, losses


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("logs", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(args.logs), figsize=(4.5 * len(args.logs), 3.4), squeeze=False)
    for ax, log in zip(axes[0], args.logs, strict=True):
        epochs, losses = read_losses(log)
        ax.plot(epochs, losses, marker=".", lw=1)
        ax.set_yscale("log")
        ax.set_xlabel("epoch")
        ax.set_ylabel("training loss")
        ax.set_title(f"{log.stem.replace('_train', '')}: lerobot-train's loss, 50-step means", fontsize=9)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
