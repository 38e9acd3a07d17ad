"""Time the paper-scale DCAE training (experiment 3: ~30,000 crops x 50 epochs, batch 32) on a GPU.

    python benchmarks/gpu_dcae_paper_scale.py                          # CUDA when present: the real figure
    python benchmarks/gpu_dcae_paper_scale.py --images 256 --epochs 1  # smoke size, runs on a CPU too

Goal (issue 5): <= 5 minutes on one H100. The crops are synthetic (learners.synthetic: a bowl and a
spoon on a table, 130x130 RGB), rendered once into memory; training is `learners.train.fit_dcae`
exactly as `workbench train dcae` runs it (uint8 set moved to the GPU once, channels-last, bf16
autocast where supported, fused Adam on CUDA). Prints images/s, the training time and the final loss,
and writes them as JSON with --json.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from learners.dcae import DCAE, DCAEConfig  # noqa: E402
from learners.synthetic import synthetic_episode  # noqa: E402
from learners.train import DCAETrainConfig, fit_dcae, resolve_device, resolve_precision, seed_everything  # noqa: E402


def synthetic_crops(n: int, frames_per_episode: int = 120) -> np.ndarray:
    """``n`` uint8 crops ``(n, 3, 130, 130)`` from synthetic episodes over 7 positions, 2 bowls, 2 volumes."""
    parts, k = [], 0
    while sum(len(p) for p in parts) < n:
        rgb = synthetic_episode(frames=frames_per_episode, position=f"s{1 + k % 7}",
                                bowl=("yellow", "green")[k % 2], volume=("high", "low")[(k // 2) % 2],
                                phase=0.37 * k)["rgb"]
        parts.append(rgb)
        k += 1
    return np.ascontiguousarray(np.concatenate(parts)[:n].transpose(0, 3, 1, 2))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--images", type=int, default=30000, help="training crops (paper: 17,714 + 12,726)")
    parser.add_argument("--epochs", type=int, default=50, help="default 50 (the paper's)")
    parser.add_argument("--batch-size", type=int, default=32, help="default 32 (the paper's)")
    parser.add_argument("--device", default="auto", help="auto (cuda when available), cpu, cuda")
    parser.add_argument("--precision", choices=("auto", "fp32", "bf16"), default="auto")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)

    device = resolve_device(args.device)
    precision = resolve_precision(args.precision, device)
    name = torch.cuda.get_device_name(device) if device.type == "cuda" else platform.processor() or "cpu"
    print(f"device {device} ({name}), precision {precision}, torch {torch.__version__}", flush=True)
    start = time.perf_counter()
    images = synthetic_crops(args.images)
    print(f"rendered {len(images)} synthetic 130x130 crops in {time.perf_counter() - start:.1f} s", flush=True)

    seed_everything(args.seed)
    model = DCAE(DCAEConfig())
    history = fit_dcae(model, images, None, DCAETrainConfig(epochs=args.epochs, batch_size=args.batch_size,
                                                            device=args.device, precision=args.precision,
                                                            seed=args.seed, progress=not args.quiet))
    result = {
        "device": str(device), "device_name": name, "precision": history["precision"], "images": len(images),
        "epochs": args.epochs, "batch_size": args.batch_size, "steps": history["steps"],
        "train_s": round(history["wall_s"], 2), "images_per_s": round(history["images_per_s"], 1),
        "final_loss": history["train_loss"][-1], "torch": str(torch.__version__),
        "goal": "<= 300 s on one H100 at 30,000 images x 50 epochs",
    }
    print(f"trained {args.images} images x {args.epochs} epochs ({history['steps']} steps) in "
          f"{history['wall_s']:.1f} s: {history['images_per_s']:.0f} images/s, final loss {result['final_loss']:.4g}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
