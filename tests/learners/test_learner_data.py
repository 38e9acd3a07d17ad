"""Reading episodes in the documented layout; selection by attributes; splits; experiment names."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from learners.data import (
    EpisodeFilter,
    EpisodeInfo,
    list_episodes,
    load_images,
    load_sequences,
    provenance,
    select_episodes,
    split_episodes,
)
from learners.episodes.digest import seal
from learners.episodes.masks import read_masks
from learners.experiments import parse_experiment
from learners.image_normaliser import ImageNormaliser
from learners.synthetic import STANDARD, disk_frames, write_episodes


def test_list_episodes_reads_attributes_in_order(episode_file):
    infos = list_episodes([episode_file])
    assert [i.name for i in infos] == [f"demo_{n}" for n in range(10)]
    first = infos[0]
    assert (first.position, first.bowl, first.volume, first.source, first.num_samples) == ("s1", "yellow", "high",
                                                                                           "teleop", 20)
    assert first.bowl_xy == (0.5, 0.1) and first.success is True and first.grains_scooped == 12
    assert {i.source for i in infos} == {"teleop", "planner"}


def test_select_by_position_source_bowl_volume(episode_file):
    infos = list_episodes([episode_file])
    s4_green = select_episodes(infos, [EpisodeFilter(positions=("s4",), bowls=("green",))])
    assert len(s4_green) == 2 and all(i.position == "s4" and i.bowl == "green" for i in s4_green)
    either = select_episodes(infos, [EpisodeFilter(positions=("s1",)), EpisodeFilter(sources=("planner",))])
    assert len(either) == 4 + 2
    assert len(select_episodes(infos, [EpisodeFilter(volumes=("high",))])) == 10
    assert len(select_episodes(infos, [])) == 10


def test_no_match_names_what_is_present(episode_file):
    with pytest.raises(ValueError, match=r"positions=s9.*positions grid_0_0, s1, s4.*Change the positions"):
        select_episodes(list_episodes([episode_file]), [EpisodeFilter(positions=("s9",))])


def test_filter_rejects_a_bare_string():
    with pytest.raises(ValueError, match=r"write \('s1',\)"):
        EpisodeFilter(positions="s1")


def test_missing_and_foreign_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        list_episodes([tmp_path / "nope.h5"])
    (tmp_path / "text.h5").write_text("not hdf5")
    with pytest.raises(ValueError, match="not an HDF5 file"):
        list_episodes([tmp_path / "text.h5"])
    with h5py.File(tmp_path / "empty.h5", "w"):
        pass
    with pytest.raises(ValueError, match="no /data group"):
        list_episodes([tmp_path / "empty.h5"])


def test_split_is_by_episode_and_seeded(episode_file):
    infos = list_episodes([episode_file])
    train, held = split_episodes(infos, holdout=0.2, seed=3)
    assert len(held) == 2 and len(train) == 8 and not {i.uid for i in train} & {i.uid for i in held}
    assert split_episodes(infos, 0.2, seed=3) == (train, held)
    assert split_episodes(infos[:1], 0.2) == (infos[:1], [])


def test_split_uses_valid_mask(tmp_path):
    path = write_episodes(tmp_path / "masked.h5", STANDARD[:4], valid=["demo_2"])
    assert read_masks(path) == {"train": ["demo_0", "demo_1", "demo_3"], "valid": ["demo_2"]}  # via write_masks
    train, held = split_episodes(list_episodes([path]), holdout=0.5, seed=0)
    assert [i.name for i in held] == ["demo_2"] and len(train) == 3


def test_images_are_uint8_chw_and_depth_normalised(episode_file):
    infos = select_episodes(list_episodes([episode_file]), [EpisodeFilter(positions=("s1",))])
    rgb = load_images(infos, "rgb")
    assert rgb.images.dtype == np.uint8 and rgb.images.shape == (80, 3, 130, 130)
    assert np.array_equal(rgb.episode[:21], [0] * 20 + [1])
    depth = load_images(infos, "depth")
    assert depth.images.shape == (80, 1, 130, 130)
    assert depth.normaliser.depth_near_m < 0.85 and depth.normaliser.depth_far_m > 1.0
    assert depth.images[0, 0, 0, 0] == 0  # no reading stays 0
    assert depth.images[0, 0, 129, 129] > depth.images[0, 0, 45, 45]  # the table is farther than the bowl
    again = ImageNormaliser.from_dict(depth.normaliser.to_dict())
    assert again == depth.normaliser


def test_missing_modality_says_how_to_fix(tmp_path):
    path = write_episodes(tmp_path / "nodepth.h5", STANDARD[:1])
    with h5py.File(path, "a") as f:  # a file recorded without the depth camera
        del f["data/demo_0/obs/depth"]
    seal(path)  # edited on purpose: seal it again
    with pytest.raises(ValueError, match="has no 'depth'.*modality 'rgb'"):
        load_images(list_episodes([path]), "depth")
    with pytest.raises(ValueError, match="use modality 'rgb' or 'depth'"):
        load_images(list_episodes([path]), "infrared")


def test_sequences_and_provenance(episode_file):
    infos = list_episodes([episode_file])[:2]
    seqs = load_sequences(infos, "rgb", ImageNormaliser("rgb"))
    assert seqs[0].joints.shape == (20, 6) and seqs[0].images.shape == (20, 3, 130, 130)
    prov = provenance(infos[:1], infos[1:], "test")
    assert prov["train_frames"] == 20 and prov["held_out_episodes"] == [infos[1].uid]
    assert list(prov["files"].values())[0]["bytes"] > 0


@pytest.mark.parametrize(("name", "dcae", "planner", "lstm"), [
    ("A1-A7r_s1s4", tuple(f"s{k}" for k in range(1, 8)), True, ("s1", "s4")),
    ("A1-A7r_s1", tuple(f"s{k}" for k in range(1, 8)), True, ("s1",)),
    ("A1_s1", ("s1",), False, ("s1",)),
    ("A1A4_s1s4", ("s1", "s4"), False, ("s1", "s4")),
    ("A4_s4", ("s4",), False, ("s4",)),
])
def test_parse_experiment(name, dcae, planner, lstm):
    spec = parse_experiment(name)
    assert (spec.dcae_positions, spec.dcae_planner_images, spec.lstm_positions) == (dcae, planner, lstm)


def test_the_grid_lstm_adds_every_generated_demonstration():
    grid = parse_experiment("A1-A7r_grid")
    assert (grid.dcae_positions, grid.dcae_planner_images) == (parse_experiment("A1-A7r_s1").dcae_positions, True)
    assert grid.lstm_positions == tuple(f"s{n}" for n in range(1, 8)) and grid.lstm_generated
    assert parse_experiment("A1-A7r_s1-s7g").lstm_filters() == grid.lstm_filters()
    assert parse_experiment("A1_s1g").lstm_generated and not parse_experiment("A1_s1").lstm_generated
    generated = EpisodeInfo("f.h5", "demo_0", 10, "grid_3_4", "generated", "yellow", "low", 1, True, 20, (0.5, 0.0),
                            "generated/grid_3_4/yellow/low/00")
    assert any(f.matches(generated) for f in grid.lstm_filters())
    assert not any(f.matches(generated) for f in parse_experiment("A1-A7r_s1s4").lstm_filters())
    assert not any(f.matches(generated) for f in grid.dcae_filters())  # the DCAE is A1-A7r's either way


def test_experiment_maps_onto_selections(episode_file):
    spec = parse_experiment("A1-A7r_s1s4")
    infos = list_episodes([episode_file])
    assert len(select_episodes(infos, spec.dcae_filters())) == 10  # demonstrations + planner images
    assert len(select_episodes(infos, spec.lstm_filters())) == 8
    assert len(select_episodes(infos, parse_experiment("A1_s1").dcae_filters())) == 4


@pytest.mark.parametrize("bad", ["A1A7", "A1-A7r", "B1_s1", "A7-A1_s1", "A1_x4", "A1__s1"])
def test_bad_experiment_names_show_the_form(bad):
    with pytest.raises(ValueError, match="experiment name"):
        parse_experiment(bad)


def test_reads_files_written_by_the_workbench_recorder(tmp_path):
    """The real writer's output (gzip chunks, checksums, shards consolidated) reads the same way."""
    recording = pytest.importorskip("learners.episodes.store")
    from learners.episodes.spec import make_env_args

    store = recording.EpisodeStore(tmp_path / "demos.h5", make_env_args())
    rgb, depth = disk_frames(6, "s4", "green")
    q = np.zeros((6, 6), np.float32)
    obs = {"rgb": rgb, "depth": depth, "joint_pos": q, "master_joint_pos": q, "ft": np.zeros((6, 6), np.float32)}
    attrs = {"bowl": "green", "volume": "low", "position": "s4", "bowl_xy": (0.5, 0.1), "seed": 3,
             "source": "scripted", "success": False, "grains_scooped": 0}
    store.put("exp2/s4/green/low/00", obs, recording.actions_from_joint_pos(q), attrs)
    store.consolidate()
    (info,) = list_episodes([tmp_path / "demos.h5"])
    assert (info.position, info.bowl, info.volume, info.source, info.plan_key) == ("s4", "green", "low", "scripted",
                                                                                   "exp2/s4/green/low/00")
    assert np.array_equal(load_images([info], "rgb").images, rgb.transpose(0, 3, 1, 2))
    assert load_sequences([info], "depth", load_images([info], "depth").normaliser)[0].images.shape == (6, 1, 130, 130)


def test_an_episode_without_a_documented_attribute_is_named(tmp_path):
    path = write_episodes(tmp_path / "noseed.h5", STANDARD[:3])
    with h5py.File(path, "a") as f:
        del f["data/demo_1"].attrs["seed"]
    seal(path)  # edited on purpose: seal it again (the digest check comes after the attribute check)
    with pytest.raises(ValueError, match=r"noseed.h5:/data/demo_1: episode 'synthetic/1': attribute 'seed' is missing"):
        list_episodes([path])


def test_synthetic_files_pass_validate(tmp_path, episode_file):
    from learners.episodes.inspect import validate
    from learners.synthetic import write_synthetic_episodes

    bench = write_synthetic_episodes(tmp_path / "bench.h5", [{"position": "s2", "frames": 5, "source": "planner"}])
    for path in (episode_file, bench):
        report = validate(path)
        assert report.ok and not report.warnings, report.format()
    assert validate(bench).episodes == 1 and list_episodes([bench])[0].source == "planner"
