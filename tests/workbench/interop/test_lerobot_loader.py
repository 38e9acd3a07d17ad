"""LeRobot's own code on `workbench export lerobot` output: LeRobotDataset, MultiLeRobotDataset, its statistics,
and make_policy + a training step of ACT and Diffusion Policy with the export's metadata (lerobot 0.4.4's API).

Runs only where lerobot imports: lerobot 0.4.4 needs torch < 2.11, outside this project's pin, so it lives in
an environment of its own (docs/interop.md); test_lerobot_contract.py checks the same rules with pyarrow alone,
everywhere. Small policies (a few layers, no pretrained backbone: nothing is downloaded), CPU.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from workbench.interop import lerobot_format as fmt
from workbench.interop.lerobot_export import export_lerobot

pytest.importorskip("lerobot", reason="lerobot is not installed (it needs torch < 2.11: an environment of its "
                                      "own, docs/interop.md); test_lerobot_contract.py checks the same rules")
torch = pytest.importorskip("torch")


@pytest.fixture(scope="module")
def two_exports(tmp_path_factory, tiny_h5):
    """Two exports under one root, as MultiLeRobotDataset finds them (root / repo_id)."""
    root = tmp_path_factory.mktemp("lerobot_root")
    for name in ("a", "b"):
        export_lerobot([tiny_h5], root / name, progress=False)
    return root


def _dataset(root, repo_id="a", delta_timestamps=None):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(repo_id, root=root / repo_id, video_backend="pyav", delta_timestamps=delta_timestamps)


def test_lerobotdataset_loads_depth_in_metres_and_reward_done(two_exports):
    ds = _dataset(two_exports)
    info = json.loads((two_exports / "a" / fmt.INFO_PATH).read_text())
    assert len(ds) == info["total_frames"] and ds.num_episodes == 3 and ds.meta.camera_keys == [fmt.RGB_KEY]
    item = ds[11]  # the last frame of episode 0 (12 frames)
    assert tuple(item[fmt.RGB_KEY].shape) == (3, 260, 260) and float(item[fmt.RGB_KEY].min()) >= 0
    depth = item[fmt.DEPTH_KEY]
    assert tuple(depth.shape) == (130, 130, 1) and depth.dtype == torch.float32
    assert 0.5 < float(depth[depth > 0].mean()) < 3.0  # metres
    assert bool(item[fmt.DONE]) and float(item[fmt.REWARD]) == 1.0 and "barley level" in item["task"]
    assert not bool(ds[10][fmt.DONE])
    batch = next(iter(torch.utils.data.DataLoader(ds, batch_size=8, shuffle=True, num_workers=0)))
    assert tuple(batch[fmt.DEPTH_KEY].shape) == (8, 130, 130, 1)


def test_lerobots_compute_episode_stats_gives_the_exports_stats(two_exports):
    import pyarrow.parquet as pq
    from lerobot.datasets.compute_stats import compute_episode_stats

    ds = _dataset(two_exports)
    features = ds.meta.features
    keys = [fmt.STATE, fmt.ACTION, fmt.FORCE, fmt.DEPTH_KEY, fmt.REWARD]
    frames = [ds[i] for i in range(12)]  # episode 0, as the loader gives it
    data = {k: np.stack([f[k].numpy() for f in frames]) for k in keys}
    data[fmt.REWARD] = data[fmt.REWARD].reshape(-1, 1)
    theirs = compute_episode_stats(data, {k: features[k] for k in keys})
    # meta.episodes drops the stats/ columns (load_episodes): read them from the parquet
    episode = pq.read_table(two_exports / "a" / "meta/episodes/chunk-000/file-000.parquet").to_pylist()[0]
    for key in keys:
        for name, value in theirs[key].items():
            np.testing.assert_allclose(np.asarray(episode[f"stats/{key}/{name}"]), value, rtol=1e-6, atol=1e-9,
                                       err_msg=f"{key} {name}")


def test_multilerobotdataset_aggregates_two_exports(two_exports):
    from lerobot.datasets.lerobot_dataset import MultiLeRobotDataset

    multi = MultiLeRobotDataset(["a", "b"], root=two_exports, video_backend="pyav")
    assert len(multi) == 2 * len(_dataset(two_exports)) and not multi.disabled_features
    assert np.shape(multi.stats[fmt.RGB_KEY]["mean"]) == (3, 1, 1)
    assert np.shape(multi.stats[fmt.DEPTH_KEY]["mean"]) == (1,)
    assert tuple(multi[0][fmt.DEPTH_KEY].shape) == (130, 130, 1)


def _train_steps(cfg, root, steps=2):
    """make_policy with the export's metadata and a few optimiser steps, as lerobot-train does them."""
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.policies.factory import make_policy, make_pre_post_processors

    meta = LeRobotDatasetMetadata("a", root=root / "a")
    policy = make_policy(cfg, ds_meta=meta)
    assert list(cfg.image_features) == [fmt.RGB_KEY] and cfg.image_features[fmt.RGB_KEY].shape == (3, 260, 260)
    ds = _dataset(root, delta_timestamps=resolve_delta_timestamps(cfg, meta))
    preprocessor, _ = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-4)
    loader = torch.utils.data.DataLoader(ds, batch_size=4, shuffle=True, num_workers=0)
    policy.train()
    losses = []
    for _, batch in zip(range(steps), loader, strict=False):
        loss, _ = policy.forward(preprocessor(batch))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(float(loss))
    assert len(losses) == steps and all(np.isfinite(losses))
    return losses


def test_act_builds_from_the_metadata_and_trains(two_exports):
    from lerobot.policies.act.configuration_act import ACTConfig

    _train_steps(ACTConfig(device="cpu", pretrained_backbone_weights=None, chunk_size=4, n_action_steps=4,
                           dim_model=32, n_heads=4, dim_feedforward=64, n_encoder_layers=1, n_vae_encoder_layers=1,
                           latent_dim=8), two_exports)


def test_diffusion_policy_builds_from_the_metadata_and_trains(two_exports):
    from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig

    _train_steps(DiffusionConfig(device="cpu", n_obs_steps=2, horizon=8, n_action_steps=4, drop_n_last_frames=3,
                                 down_dims=(32, 64), diffusion_step_embed_dim=32, spatial_softmax_num_keypoints=8,
                                 crop_shape=(224, 224)), two_exports)
