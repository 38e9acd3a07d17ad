"""Why the DCAE's features die: a small ablation on a planned set (groundwork for issue 9).

For each variant, trains a paper-structure DCAE (2 conv 32/16, FC 100/10) on the RGB crops of the given
episode files and reports the held-out PSNR, the number of dead features (std < 1e-3 over all crops)
and a linear probe from the 10 features to the bowl's position: fit on 3/4 of the bowl positions,
tested on the positions it never saw (4 folds), median error in cm, against always guessing the mean.

    workbench plan-dataset --out runs/p5/planned.h5 --grid 5 --poses 12 --rotations 1 --workers 2
    python benchmarks/dcae_ablation.py runs/p5/planned.h5

Variants: `paper` (the defaults: LeakyReLU on every layer, the features included, LeakyReLU output),
`linear_code` (no activation on the 10 features), `sigmoid` (sigmoid output), `linear_sigmoid`
(both), each at the demo's short budget and at 8x the epochs (`_x8`).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from torch import nn

from learners.configs import DCAETrainConfig
from learners.data import list_episodes, load_images
from learners.dcae import DCAE, DCAEConfig, to_float_images
from learners.train import fit_dcae, seed_everything

VARIANTS = {  # name -> (config, linear code layer)
    "paper": (DCAEConfig(), False),
    "linear_code": (DCAEConfig(), True),
    "sigmoid": (DCAEConfig(output_activation="sigmoid"), False),
    "linear_sigmoid": (DCAEConfig(output_activation="sigmoid"), True),
}


def probe_cm(features: np.ndarray, xy: np.ndarray, positions: np.ndarray, folds: int = 4) -> float:
    """Median error (cm) of a linear map features -> bowl xy on bowl positions left out of its fit."""
    names = sorted(set(positions))
    order = np.random.default_rng(1).permutation(len(names))
    errors: list[float] = []
    for fold in range(folds):
        test = np.isin(positions, [names[i] for i in order[fold::folds]])
        design = np.c_[features, np.ones(len(features))]
        weights, *_ = np.linalg.lstsq(design[~test], xy[~test], rcond=None)
        errors.extend(np.hypot(*(design[test] @ weights - xy[test]).T))
    return 100 * float(np.median(errors))


def evaluate(model: DCAE, images: np.ndarray, held: np.ndarray) -> tuple[np.ndarray, float]:
    """Features (N, 10) of every crop and the held-out PSNR (dB)."""
    model.eval()
    features, errors = [], []
    with torch.no_grad():
        for i in range(0, len(images), 256):
            x = to_float_images(torch.from_numpy(images[i:i + 256]), channels_last=False)
            recon, z = model(x)
            features.append(z.numpy())
            errors.append((recon - x).pow(2).flatten(1).mean(1).numpy())
    mse = np.concatenate(errors)
    return np.concatenate(features), float(10 * np.log10(1.0 / mse[held].mean()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", help="comma-separated episode files")
    parser.add_argument("--variants", default=",".join([*VARIANTS, *(f"{v}_x8" for v in VARIANTS)]))
    parser.add_argument("--epochs", type=int, default=6, help="the short budget (the demo's); _x8 is 8 times it")
    args = parser.parse_args()
    infos = list_episodes(args.data.split(","))
    crops = load_images(infos, "rgb")
    xy = np.array([infos[k].bowl_xy for k in crops.episode])
    positions = np.array([infos[k].position for k in crops.episode])
    held = np.random.default_rng(0).random(len(crops)) < 0.1
    print(f"{len(crops)} crops at {len(set(positions))} bowl positions; always guessing the mean: "
          f"{probe_cm(np.zeros((len(xy), 0)), xy, positions):.1f} cm")
    print("| variant | epochs | held-out PSNR dB | dead features | probe on unseen positions cm | s |")
    print("|---|---|---|---|---|---|")
    for name in args.variants.split(","):
        base, x8 = name.removesuffix("_x8"), name.endswith("_x8")
        config, linear_code = VARIANTS[base]
        epochs = args.epochs * (8 if x8 else 1)
        seed_everything(0)
        model = DCAE(config)
        if linear_code:  # the code layer's LeakyReLU (slope 0.01) flattens every negative feature
            model.encoder_fc[-1] = nn.Identity()
        start = time.perf_counter()
        fit_dcae(model, crops.images[~held], crops.images[held],
                 DCAETrainConfig(epochs=epochs, threads=2, progress=False, device="cpu"))
        features, psnr = evaluate(model, crops.images, held)
        dead = int((features.std(0) < 1e-3).sum())
        print(f"| {name} | {epochs} | {psnr:.1f} | {dead}/10 | {probe_cm(features, xy, positions):.1f} | "
              f"{time.perf_counter() - start:.0f} |", flush=True)


if __name__ == "__main__":
    main()
