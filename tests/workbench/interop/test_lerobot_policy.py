"""`--policy lerobot`: a LeRobot policy (ACT here) run in the cell through the loop, where lerobot imports; and the
refusals that hold everywhere (no LeRobot, a folder that holds no policy, --pretrained without the policy).

LeRobot 0.4.4 needs torch < 2.11, so it lives in an environment of its own (docs/interop.md): the tests that run a
policy are skipped elsewhere. The policy is LeRobot's own ACT, small and untrained (the loop, not the skill, is
under test), built from a real export's metadata and saved as lerobot-train saves one.
"""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest

from workbench.cli import main
from workbench.errors import UserError

HAS_LEROBOT = importlib.util.find_spec("lerobot") is not None


def _fake_folder(path, kind="act", weights=b"weights"):
    """The two files that make a folder look like a LeRobot policy to `find_pretrained` (no model inside)."""
    path.mkdir(parents=True, exist_ok=True)
    (path / "config.json").write_text(json.dumps({"type": kind}))
    (path / "model.safetensors").write_bytes(weights)
    return path


def test_a_folder_without_a_policy_is_refused_in_one_line(tmp_path, capsys):
    assert main(["run", "--policy", "lerobot", "--pretrained", str(tmp_path), "--position", "s1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "holds no LeRobot policy" in err and "lerobot-train" in err and len(err.splitlines()) == 1


def test_the_lerobot_policy_needs_pretrained_and_pretrained_needs_it(tmp_path, capsys):
    assert main(["run", "--policy", "lerobot", "--position", "s1"]) == 2
    assert "needs --pretrained DIR" in capsys.readouterr().err
    folder = _fake_folder(tmp_path / "p")
    assert main(["run", "--policy", "planner", "--pretrained", str(folder), "--position", "s1"]) == 2
    assert "--pretrained is for the lerobot policy" in capsys.readouterr().err
    assert main(["compare", "--policies", "planner", "--pretrained", str(folder), "--out", str(tmp_path / "c")]) == 2
    assert "add lerobot to --policies" in capsys.readouterr().err


@pytest.mark.skipif(HAS_LEROBOT, reason="lerobot is installed here: the missing-LeRobot message cannot show")
def test_without_lerobot_the_error_names_the_set_up_command(tmp_path, capsys):
    folder = _fake_folder(tmp_path / "p")
    assert main(["run", "--policy", "lerobot", "--pretrained", str(folder), "--position", "s1"]) == 2
    err = capsys.readouterr().err
    assert "needs LeRobot" in err and "pip install -e '.[lerobot]'" in err and "Traceback" not in err


def test_the_stamp_fingerprint_follows_the_weights(tmp_path):
    from workbench.execution.lerobot_policy import find_pretrained, pretrained_fingerprint, pretrained_type

    a, b = _fake_folder(tmp_path / "a"), _fake_folder(tmp_path / "b", weights=b"other weights")
    nested = _fake_folder(tmp_path / "run" / "checkpoints" / "last" / "pretrained_model")
    assert pretrained_type(a) == "act" and pretrained_fingerprint(a) != pretrained_fingerprint(b)
    assert find_pretrained(tmp_path / "run") == nested  # a lerobot-train output folder
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "config.json").write_text("{}")
    (tmp_path / "bad" / "model.safetensors").write_bytes(b"")
    with pytest.raises(UserError, match="names no policy type"):
        pretrained_type(tmp_path / "bad")


# --- with LeRobot ---------------------------------------------------------------------------------------------------
needs_lerobot = pytest.mark.skipif(not HAS_LEROBOT, reason="lerobot is not installed (it needs torch < 2.11: an "
                                                           "environment of its own, docs/interop.md)")


@pytest.fixture(scope="module")
def act_folder(tmp_path_factory, tiny_h5):
    """A small, untrained ACT built from a depth-free export's metadata, saved as lerobot-train saves one."""
    pytest.importorskip("lerobot")
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.policies.act.configuration_act import ACTConfig
    from lerobot.policies.factory import make_policy, make_pre_post_processors

    from workbench.interop.lerobot_export import export_lerobot

    root = tmp_path_factory.mktemp("lerobot_policy")
    export_lerobot([tiny_h5], root / "ds", progress=False, depth=False, video_scale=1)
    torch.manual_seed(0)
    cfg = ACTConfig(device="cpu", pretrained_backbone_weights=None, chunk_size=4, n_action_steps=2, dim_model=32,
                    n_heads=4, dim_feedforward=64, n_encoder_layers=1, n_vae_encoder_layers=1, latent_dim=8)
    meta = LeRobotDatasetMetadata("ds", root=root / "ds")
    policy = make_policy(cfg, ds_meta=meta)
    pre, post = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    folder = root / "out" / "checkpoints" / "000000" / "pretrained_model"
    for part in (policy, pre, post):
        part.save_pretrained(folder)
    return folder


@needs_lerobot
def test_an_act_policy_runs_in_the_cell_through_the_loop(act_folder):
    from workbench.execution.build import make_policy
    from workbench.execution.loop import LoopConfig, run_episode
    from workbench.sim.cell import CellConfig, ScoopCell

    with ScoopCell(CellConfig(position="s1", seed=0, volume="low")) as cell:
        policy = make_policy("lerobot", cell.camera, pretrained=act_folder, task="scoop", horizon_s=0.5)
        start = cell.slave.get_q()
        result = run_episode(cell, policy, LoopConfig(max_seconds=0.6))
    targets = np.array([row["target"] for row in result.log])
    assert result.ticks_by_policy == {"learned": len(result.log)} and len(result.log) >= 5
    assert targets.shape[1] == 6 and np.isfinite(targets).all()
    # un-normalised with the export's action statistics: an untrained ACT's ~N(0, 1) output lands near their mean
    stats = json.loads((act_folder.parents[3] / "ds" / "meta" / "stats.json").read_text())["action"]
    mean, std = np.array(stats["mean"]), np.array(stats["std"])
    assert (np.abs(targets - mean) < 5 * std + 1e-3).all() and np.abs(targets - start).max() > 0.5
    assert result.info["lerobot"]["type"] == "act"
    assert policy.video_scale == 1 and policy.wants_images()


@needs_lerobot
def test_a_policy_reading_what_the_cell_does_not_give_is_refused(act_folder, tmp_path):
    import shutil

    from workbench.execution.lerobot_policy import load_lerobot_config

    for change, message in ((lambda c: c["input_features"].update(
            {"observation.environment_state": {"type": "ENV", "shape": [4]}}), "observation.environment_state"),
            (lambda c: c["input_features"]["observation.images.kinect"].update(shape=[3, 100, 100]), "Kinect crop"),
            (lambda c: c["output_features"]["action"].update(shape=[7]), "6 joint targets")):
        folder = tmp_path / message.replace(" ", "_")
        shutil.copytree(act_folder, folder)
        config = json.loads((folder / "config.json").read_text())
        change(config)
        (folder / "config.json").write_text(json.dumps(config))
        with pytest.raises(UserError, match=message):
            load_lerobot_config(folder)
