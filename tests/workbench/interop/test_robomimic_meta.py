"""What robomimic-style tools read from an episode file: env_args as env_meta, and /mask/* filter keys."""

from __future__ import annotations

import json
import shutil

import h5py
import numpy as np

from learners.data import list_episodes, split_episodes
from learners.episodes.inspect import validate
from learners.episodes.masks import read_masks, split_masks
from workbench.cli import main


def _robomimic_env_meta(path):
    """robomimic.utils.file_utils.get_env_metadata_from_dataset and env_utils.get_env_type, as they read a file."""
    with h5py.File(path, "r") as f:
        env_meta = json.loads(f["data"].attrs["env_args"])
    if "env_lang" in env_meta["env_kwargs"]:
        del env_meta["env_kwargs"]["env_lang"]
    return env_meta, env_meta["type"]


def _robomimic_filter_keys(path):
    """robomimic/scripts/get_dataset_info.py: the demos under each filter key."""
    with h5py.File(path, "r") as f:
        return {fk: sorted(e.decode("utf-8") for e in np.array(f[f"mask/{fk}"])) for fk in f["mask"]}


def test_env_args_read_as_robomimic_env_meta_and_back_as_the_cell(tiny_h5):
    from learners.episodes.read import open_episode_file, read_attrs, read_env_args
    from workbench.data.env_args import cell_config_from_env_args

    env_meta, env_type = _robomimic_env_meta(tiny_h5)
    assert env_meta["env_name"] == "ScoopCell" and env_type == 2 and isinstance(env_meta["env_kwargs"], dict)
    with open_episode_file(tiny_h5) as f:
        config = cell_config_from_env_args(read_env_args(f["data"]), read_attrs(f["data/demo_1"]))
    assert config.bowl_xy == (0.41, -0.09 + 1 / 3)


def test_a_split_writes_robomimics_masks_that_training_uses(tiny_h5, tmp_path, capsys):
    path = tmp_path / "demos.h5"
    shutil.copy(tiny_h5, path)
    assert main(["dataset", "split", str(path), "--valid", "0.34", "--seed", "3"]) == 0
    assert "mask/train 2 episodes, mask/valid 1" in capsys.readouterr().out
    assert validate(path).ok  # sealed again
    keys = _robomimic_filter_keys(path)
    assert keys == {k: sorted(v) for k, v in split_masks(["demo_0", "demo_1", "demo_2"], 0.34, 3).items()}
    assert read_masks(path) == {k: sorted(v) for k, v in keys.items()}
    train, held = split_episodes(list_episodes([path]), holdout=0.5)
    assert [i.uid.rsplit(":", 1)[1] for i in held] == keys["valid"] and len(train) == 2
    assert main(["dataset", "split", str(path), "--valid", "1.5"]) == 2
