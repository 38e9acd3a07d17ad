"""`workbench eval dcae` end to end on synthetic episodes: JSON, figures, probes and bad input."""

from __future__ import annotations

import json

import pytest

from learners.synthetic import write_episodes
from workbench.cli import main
from workbench.errors import UserError

POSITIONS = ("s1", "s2", "s3", "s4", "s5", "s6", "s7")


@pytest.fixture(scope="module")
def trained_dcae(tmp_path_factory):
    import torch

    from learners.data import EpisodeFilter
    from learners.jobs import CalibrationConfig, train_dcae_job
    from learners.train import DCAETrainConfig

    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("eval_dcae")
    data = write_episodes(root / "eps.h5", [{"position": p, "bowl": "yellow", "frames": 10, "phase": k % 3}
                                            for k, p in enumerate(POSITIONS)])
    dcae = root / "DCAE.pt"
    train_dcae_job([data], [EpisodeFilter(positions=("s1", "s2", "s3", "s4", "s5"))], "rgb", dcae,
                   train_config=DCAETrainConfig(epochs=2, batch_size=16, progress=False),
                   calibration=CalibrationConfig(holdout=0.0, mc_samples=0, figure_images=2))
    return data, dcae, root


def _psnr_db_by_position(dcae_path, data, trained) -> dict[str, float]:
    """PSNR (dB, [0, 1] pixels) of the mean per-crop MSE of the DCAE's reconstructions of the crops at the
    positions it trained on and at the others, read from the file and reconstructed here."""
    import h5py
    import numpy as np
    import torch

    from learners.checkpoint import load_dcae

    loaded = load_dcae(dcae_path)
    mse = {"trained_on": [], "not_trained_on": []}
    with h5py.File(data) as f, torch.inference_mode():
        for episode in f["data"].values():
            x = torch.from_numpy(loaded.normaliser.to_uint8(episode["obs/rgb"][()])).double() / 255.0
            recon = loaded.model(x.float())[0].double()
            split = "trained_on" if episode.attrs["position"] in trained else "not_trained_on"
            mse[split].extend((recon - x).pow(2).flatten(1).mean(1).tolist())
    return {k: float(10 * np.log10(1.0 / np.mean(v))) for k, v in mse.items()}


def test_eval_dcae_writes_the_json_and_figures(trained_dcae, capsys):
    data, dcae, root = trained_dcae
    out = root / "eval"
    assert main(["eval", "dcae", "--dcae", str(dcae), "--data", str(data), "--out", str(out)]) == 0
    result = json.loads((out / "dcae_eval.json").read_text())
    assert result["data"]["bowl_positions"] == 7
    assert result["data"]["images_not_trained_on"] == 20  # s6 and s7 were left out of its training
    # The PSNR is the checkpoint's own reconstructions', split by the episodes it trained on (s1..s5), as recomputed
    # here from the model. A bound alone could not tell: after 2 epochs on these disks the DCAE is about as good as
    # a grey image (measured: 20.1 dB both, a grey image 20.0, an untrained DCAE 19.6, the two splits 0.03 apart).
    expected = _psnr_db_by_position(dcae, data, trained=POSITIONS[:5])
    assert result["psnr_db"]["trained_on"] == pytest.approx(expected["trained_on"], abs=0.005)
    assert result["psnr_db"]["not_trained_on"] == pytest.approx(expected["not_trained_on"], abs=0.005)
    assert 15.0 < result["psnr_db"]["all"] < 30.0
    probe = result["bowl_probe_cm"]
    assert probe["groups"] == 7 and probe["samples"] == 70 and probe["median"] > 0
    never = result["bowl_probe_cm_positions_dcae_never_saw"]  # its training covered s1..s5 only
    assert never["groups"] == 2 and never["samples"] == 20
    assert result["position_weight"] == 0.0
    assert (out / "reconstructions.png").stat().st_size > 0 and (out / "probe.png").stat().st_size > 0
    assert "bowl position probe on unseen positions" in capsys.readouterr().out
    # The synthetic joints keep the spoon out of the crop: no crop to measure its PSNR on, said as None
    # (the masks themselves are checked against a rendered crop in tests/workbench/perception/test_spoon.py).
    assert result["spoon_psnr_db"] == {"not_trained_on": None, "trained_on": None, "crops_counted": 0,
                                       "min_spoon_pixels": 40,
                                       "in_view": {"not_trained_on": None, "trained_on": None, "crops_counted": 0}}


def test_train_dcae_spoon_weight_trains_on_the_spoon_masks_and_refuses_without_them(trained_dcae, tmp_path):
    from learners.data import EpisodeFilter
    from learners.jobs import CalibrationConfig, train_dcae_job
    from learners.train import DCAETrainConfig

    data, _, _ = trained_dcae
    out = tmp_path / "spoon.pt"
    assert main(["train", "dcae", "--data", str(data), "--out", str(out), "--epochs", "1", "--spoon-weight", "5",
                 "--quiet", "--threads", "1"]) == 0
    from learners.checkpoint import load_dcae

    assert load_dcae(out).meta["training"]["config"]["spoon_weight"] == 5.0
    with pytest.raises(UserError, match="spoon_masks=workbench.perception.spoon.episode_spoon_masks"):
        train_dcae_job([data], [EpisodeFilter()], "rgb", tmp_path / "no.pt",
                       train_config=DCAETrainConfig(epochs=1, progress=False, spoon_weight=5.0),
                       calibration=CalibrationConfig(holdout=0.0, mc_samples=0, figure_images=2))
    assert not (tmp_path / "no.pt").exists()


def test_one_bowl_position_is_refused_before_anything_is_written(trained_dcae, tmp_path):
    from workbench.eval.dcae import evaluate_dcae_checkpoint

    _, dcae, _ = trained_dcae
    single = write_episodes(tmp_path / "one.h5", [{"position": "s1", "frames": 5}])
    with pytest.raises(UserError, match="one bowl position.*plan-dataset"):
        evaluate_dcae_checkpoint(dcae, [single], tmp_path / "out")
    assert not (tmp_path / "out" / "dcae_eval.json").exists()


def test_missing_and_wrong_checkpoints_are_one_line(trained_dcae, tmp_path, capsys):
    data, _, _ = trained_dcae
    assert main(["eval", "dcae", "--dcae", str(tmp_path / "none.pt"), "--data", str(data),
                 "--out", str(tmp_path / "o")]) == 2
    assert "does not exist" in capsys.readouterr().err
    not_a_model = tmp_path / "bad.pt"
    not_a_model.write_bytes(b"not a checkpoint")
    assert main(["eval", "dcae", "--dcae", str(not_a_model), "--data", str(data), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad.pt" in err


def test_an_episode_without_bowl_xy_is_one_line_naming_the_attribute(trained_dcae, tmp_path, capsys):
    import h5py

    from learners.episodes.digest import seal

    _, dcae, _ = trained_dcae
    data = write_episodes(tmp_path / "eps.h5", [{"position": "s1", "frames": 5}, {"position": "s2", "frames": 5}])
    with h5py.File(data, "r+") as f:
        del f["data/demo_0"].attrs["bowl_xy"]
    seal(data)
    assert main(["eval", "dcae", "--dcae", str(dcae), "--data", str(data), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bowl_xy" in err and "missing" in err
    assert not (tmp_path / "o" / "dcae_eval.json").exists()


def test_the_spoon_panel_shows_crops_with_the_spoon_in_view_not_trained_on_first():
    import numpy as np

    from workbench.eval.dcae import SPOON_IN_VIEW_PIXELS, _spoon_figure_picks

    positions = np.repeat(np.array(["a", "b", "c", "d"]), 5)
    seen = np.repeat([True, True, False, False], 5)
    pixels = np.zeros(20)
    pixels[[1, 6, 12, 17]] = SPOON_IN_VIEW_PIXELS  # one crop a position with the spoon well in view
    pixels[13] = SPOON_IN_VIEW_PIXELS - 1  # the spoon at the crop's edge: not shown
    visible = np.ones(20)
    assert sorted(_spoon_figure_picks(positions, seen, pixels, visible, 8)) == [12, 17]
    assert sorted(_spoon_figure_picks(positions, np.ones(20, bool), pixels, visible, 8)) == [1, 6, 12, 17]
    assert len(_spoon_figure_picks(positions, seen, np.zeros(20), visible, 8)) == 0
    visible[17] = 0.75  # the wrist hides part of the spoon: not shown
    assert sorted(_spoon_figure_picks(positions, seen, pixels, visible, 8)) == [12]


def test_the_spoon_psnr_in_view_counts_only_the_crops_in_which_nothing_hides_the_spoon():
    import numpy as np

    from workbench.eval.dcae import spoon_psnr

    images = np.zeros((2, 3, 8, 8), np.uint8)
    images[1] = 255  # the second crop's spoon is drawn 0.5 off where the first's is right
    masks = np.ones((2, 1, 8, 8), bool)
    half_grey = lambda x: (x * 0 + (x.mean() > 0.4) * 0.5,)  # noqa: E731 - a decoder that misses crop 2 by 0.5
    result = spoon_psnr(half_grey, images, masks, seen=np.array([False, False]), visible=np.array([1.0, 0.5]),
                        batch_size=1)
    assert result["not_trained_on"] == pytest.approx(10 * np.log10(128 / (64 * 0.25)))  # both crops
    assert result["in_view"]["crops_counted"] == 1 and result["in_view"]["not_trained_on"] > 100  # crop 1 only
