"""Is the bowl's position in a DCAE's features at all, if not linearly? A linear probe against a
k-nearest-neighbour probe on the same kind of folds (grouped by bowl position: every crop is predicted
from positions other than its own).

    python benchmarks/dcae_knn_probe.py runs/paper/models/dcae_A1-A7r_rgb.pt runs/paper/planned.h5 runs/paper/demos.h5

Prints each probe's median over positions of the per-position median error (cm), as `workbench eval dcae`
reports the linear one. A diagnostic (docs/learners.md, "At the paper's scale"), not a goal of its own.
"""

from __future__ import annotations

import argparse

import numpy as np


def knn_probe(features: np.ndarray, xy: np.ndarray, groups: np.ndarray, k: int = 10, folds: int = 4,
              seed: int = 0) -> np.ndarray:
    """Each sample's position predicted as the mean of its k nearest neighbours (standardised features) among
    the samples of the other folds' groups; returns the predictions ``(N, 2)``."""
    rng = np.random.default_rng(seed)
    names = np.unique(groups)
    rng.shuffle(names)
    fold_of = {g: i % folds for i, g in enumerate(names)}
    fold = np.array([fold_of[g] for g in groups])
    pred = np.zeros_like(xy, dtype=float)
    for f in range(folds):
        train, test = fold != f, np.flatnonzero(fold == f)
        mu, sd = features[train].mean(0), features[train].std(0) + 1e-9
        a = (features[train] - mu) / sd
        for start in range(0, len(test), 2000):
            rows = test[start:start + 2000]
            b = (features[rows] - mu) / sd
            d = ((b[:, None, :] - a[None]) ** 2).sum(-1)
            nearest = np.argpartition(d, k, axis=1)[:, :k]
            pred[rows] = xy[train][nearest].mean(1)
    return pred


def main() -> None:
    import torch

    from learners.checkpoint import load_dcae
    from learners.data import list_episodes, load_images
    from learners.probe import linear_probe
    from learners.train import evaluate_dcae

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dcae")
    parser.add_argument("data", nargs="+")
    parser.add_argument("--k", type=int, default=10)
    args = parser.parse_args()
    torch.set_num_threads(1)
    loaded = load_dcae(args.dcae)
    images = load_images(list_episodes(args.data), loaded.config.modality, loaded.normaliser)
    features = evaluate_dcae(loaded.model, images.images)["features"]
    xy = np.array([images.episodes[e].bowl_xy for e in images.episode])
    groups = np.array([f"{x:.4f},{y:.4f}" for x, y in xy])
    linear = linear_probe(features, xy, groups, folds=4)
    errors = np.linalg.norm(knn_probe(features, xy, groups, args.k) - xy, axis=1)
    knn = np.median([np.median(errors[groups == g]) for g in np.unique(groups)])
    print(f"linear probe {100 * linear.median_error:.2f} cm (mean guess {100 * linear.baseline_median_error:.2f} cm); "
          f"{args.k}-nearest-neighbour probe {100 * knn:.2f} cm; {len(np.unique(groups))} positions, {len(xy)} crops")


if __name__ == "__main__":
    main()
