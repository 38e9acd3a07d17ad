"""Why the DCAE's features die, and what brings them back: an ablation within the paper's structure (issue 9).

For each variant, trains a paper-structure DCAE (2 conv 32/16, FC 100/10, LeakyReLU, dropout 0.4, Adam,
batch 32) on the RGB crops of the training files and reports the held-out PSNR, the number of dead
features (std < 1e-3) and, on each probe file, a linear probe from the 10 features to the bowl's position
fit on some bowl positions and tested on the others (`learners.probe`, 4 grouped folds, median error in cm;
"mean" is always guessing the mean of the fitted positions).

    workbench demo --out runs/demo                                              # demonstrations at s1
    workbench plan-dataset --out runs/p6b/planned.h5 --grid 6 --poses 10 --rotations 1 --bowl both --volume both
    workbench plan-dataset --out runs/p4g/planned.h5 --grid 4 --poses 12 --rotations 1 --bowl green --volume low \\
        --seed 1
    python benchmarks/dcae_ablation.py --train runs/demo/demos.h5,runs/p6b/planned.h5 \\
        --probe p6b=runs/p6b/planned.h5 --probe p4g=runs/p4g/planned.h5 --epochs 50 --variants paper,linear_sigmoid

A 4x4 grid's cells lie between a 6x6 grid's, so `p4g` holds bowl positions (and a bowl/volume) the DCAE
never saw in training. Each variant changes one thing against `paper` or `linear_sigmoid`; see VARIANTS.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from learners.configs import DCAETrainConfig
from learners.data import list_episodes, load_images
from learners.dcae import DCAE, DCAEConfig
from learners.probe import linear_probe
from learners.train import evaluate_dcae, fit_dcae, seed_everything

LINEAR_SIGMOID = {"code_activation": "linear", "output_activation": "sigmoid"}  # the defaults now
PAPER = {"code_activation": "leaky_relu", "output_activation": "leaky_relu"}  # "LeakyReLU ... for all layers"
VARIANTS: dict[str, tuple[dict, dict]] = {  # name -> (DCAEConfig fields, DCAETrainConfig fields)
    "paper": (PAPER, {}),
    "linear_code": ({**PAPER, "code_activation": "linear"}, {}),
    "sigmoid": ({**PAPER, "output_activation": "sigmoid"}, {}),
    "linear_sigmoid": (LINEAR_SIGMOID, {}),
    "linear_sigmoid_slope0.2": ({**LINEAR_SIGMOID, "negative_slope": 0.2}, {}),
    "linear_sigmoid_wd1e-4": (LINEAR_SIGMOID, {"weight_decay": 1e-4}),
    "linear_sigmoid_foreground10": (LINEAR_SIGMOID, {"foreground_weight": 10.0}),
    "linear_sigmoid_cosine": (LINEAR_SIGMOID, {"lr_schedule": "cosine"}),
    "linear_sigmoid_shift8": (LINEAR_SIGMOID, {"shift_px": 8}),
    "linear_sigmoid_scene10": (LINEAR_SIGMOID, {"scene_weight": 10.0}),
    "linear_sigmoid_scene30": (LINEAR_SIGMOID, {"scene_weight": 30.0}),
    "paper_scene10": (PAPER, {"scene_weight": 10.0}),
    "linear_sigmoid_dropout_all": ({**LINEAR_SIGMOID, "dropout_layers": "all"}, {}),
    "linear_sigmoid_no_dropout": ({**LINEAR_SIGMOID, "dropout": 0.0}, {}),
    "linear_sigmoid_position0.1": (LINEAR_SIGMOID, {"position_weight": 0.1}),
    "linear_sigmoid_position0.3": (LINEAR_SIGMOID, {"position_weight": 0.3}),
    "linear_sigmoid_position1": (LINEAR_SIGMOID, {"position_weight": 1.0}),
    "linear_sigmoid_position10": (LINEAR_SIGMOID, {"position_weight": 10.0}),
    "paper_position1": (PAPER, {"position_weight": 1.0}),
}


def _images(paths: list[str]):
    infos = list_episodes(paths)
    crops = load_images(infos, "rgb")
    xy = np.array([infos[k].bowl_xy for k in crops.episode])
    groups = np.array([f"{infos[k].bowl_xy[0]:.4f},{infos[k].bowl_xy[1]:.4f}" for k in crops.episode])
    return crops.images, xy, groups, crops.episode


def _encode(model: DCAE, images: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Features (N, 10) and per-crop reconstruction MSE (N,), in eval mode."""
    signals = evaluate_dcae(model, images)
    return signals["features"], signals["novelty"]


def _psnr(mse: np.ndarray) -> float:
    return float(10 * np.log10(1.0 / mse.mean()))


def run_variant(name: str, train: np.ndarray, episode: np.ndarray, xy: np.ndarray, held: np.ndarray, probes: dict,
                epochs: int, seed: int, threads: int) -> dict:
    model_fields, train_fields = VARIANTS[name]
    seed_everything(seed)
    model = DCAE(DCAEConfig(**model_fields))
    start = time.perf_counter()
    fit_dcae(model, train[~held], train[held],
             DCAETrainConfig(epochs=epochs, seed=seed, threads=threads, progress=False, device="cpu", **train_fields),
             episode=episode[~held], positions=xy[~held])
    features, mse = _encode(model, train)
    row = {"variant": name, "epochs": epochs, "seed": seed, "held_out_psnr_db": round(_psnr(mse[held]), 2),
           "dead": int((features.std(0) < 1e-3).sum()), "train_s": round(time.perf_counter() - start)}
    for probe_name, (images, xy, groups, _) in probes.items():
        f, e = _encode(model, images)
        result = linear_probe(f, xy, groups)
        row[f"{probe_name}_psnr_db"] = round(_psnr(e), 2)
        row[f"{probe_name}_probe_cm"] = round(100 * result.median_error, 2)
        row[f"{probe_name}_mean_cm"] = round(100 * result.baseline_median_error, 2)
    return row


def markdown_table(rows: list[dict]) -> str:
    """One line per variant (seeds averaged), the probe sets as columns, in VARIANTS' order."""
    probes = [k.removesuffix("_probe_cm") for k in rows[0] if k.endswith("_probe_cm")]
    by_variant: dict[str, list[dict]] = {}
    for row in rows:
        by_variant.setdefault(row["variant"], []).append(row)
    head = ["variant", "what changes", "seeds", "held-out PSNR dB", "dead features",
            *[f"probe {p} cm (mean guess)" for p in probes], "train s"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, runs in sorted(by_variant.items(), key=lambda item: list(VARIANTS).index(item[0])):
        def mean(key: str, runs: list[dict] = runs) -> float:
            return float(np.mean([r[key] for r in runs]))

        model_fields, train_fields = VARIANTS[name]
        change = ", ".join(f"{k}={v}" for k, v in {**model_fields, **train_fields}.items()
                           if not (k in LINEAR_SIGMOID and v == LINEAR_SIGMOID[k])) or "the defaults"
        cells = [name, change, ",".join(str(r["seed"]) for r in runs), f"{mean('held_out_psnr_db'):.1f}",
                 f"{mean('dead'):.0f}/10",
                 *[f"{mean(p + '_probe_cm'):.2f} ({mean(p + '_mean_cm'):.1f})" for p in probes],
                 f"{mean('train_s'):.0f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--table", metavar="RUNS.jsonl", help="print the markdown table of a --jsonl log and exit")
    parser.add_argument("--train", help="comma-separated episode files to train on")
    parser.add_argument("--probe", action="append", default=[], metavar="NAME=FILES",
                        help="a probe set: name=comma-separated files (repeatable)")
    parser.add_argument("--variants", default="paper,linear_sigmoid", help=f"comma-separated, of {', '.join(VARIANTS)}")
    parser.add_argument("--epochs", type=int, default=50)
    parser.add_argument("--seeds", default="0", help="comma-separated seeds (each variant runs once per seed)")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--jsonl", help="append one JSON row per run to this file")
    args = parser.parse_args()
    if args.table:
        with open(args.table) as f:
            print(markdown_table([json.loads(line) for line in f if line.strip()]))
        return
    if not args.train:
        parser.error("--train is required (or --table RUNS.jsonl)")
    torch.set_num_threads(args.threads)
    train, xy, _, episode = _images(args.train.split(","))
    held = np.random.default_rng(0).random(len(train)) < 0.1
    probes = {name: _images(files.split(",")) for name, files in (p.split("=", 1) for p in args.probe)}
    for name in args.variants.split(","):
        for seed in (int(s) for s in args.seeds.split(",")):
            row = run_variant(name, train, episode, xy, held, probes, args.epochs, seed, args.threads)
            print(json.dumps(row), flush=True)
            if args.jsonl:
                with open(args.jsonl, "a") as f:
                    f.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
