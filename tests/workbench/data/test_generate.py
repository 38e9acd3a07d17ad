"""`workbench generate`: a recorded scoop moved to new bowl positions, executed through the bilateral controller,
kept when it succeeds, resumable, and its refusals."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from learners.data import list_episodes, read_contact_force
from learners.episodes.inspect import validate
from workbench.cli import main
from workbench.data.collection import collect, experiment_plan
from workbench.data.generate import run_generate
from workbench.data.generate_config import GenerateConfig
from workbench.errors import UserError
from workbench.sim.layout import grid_cell_xy

TARGETS = ("grid_3_7", "xy_0.55_0.05")


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """One scripted demonstration at s1 (yellow bowl, low barley)."""
    out = tmp_path_factory.mktemp("gen") / "demos.h5"
    summary = collect([p for p in experiment_plan(1) if p.bowl == "yellow" and p.volume == "low"][:1], out)
    assert summary.successes == 1
    return out


def test_generate_moves_a_demonstration_to_new_bowls_and_records_what_succeeds(source, tmp_path, capsys):
    out = tmp_path / "generated.h5"
    args = ["generate", "--from", str(source), "--positions", ",".join(TARGETS), "--bowl", "yellow", "--volume", "low",
            "--out", str(out), "--no-progress"]
    assert main(args) == 0
    printed = capsys.readouterr().out
    report = json.loads((tmp_path / "generated.h5.report.json").read_text())
    assert report["attempted"] == 2 and f"kept {report['kept']} of 2" in printed
    assert report["kept"] >= 1, report["attempts"]  # the scoop as demonstrated, 20 cm and more from where it was
    assert (tmp_path / "generated.h5.report.png").stat().st_size > 10_000  # the kept/rejected picture
    from workbench.viz.generation_map import generation_figure

    texts = [t.get_text() for t in generation_figure(report).axes[0].texts]
    assert f"{int(report['attempts']['generated/grid_3_7/yellow/low/00']['status'] == 'kept')}/1" in texts
    checked = validate(out)
    assert checked.problems == [] and checked.episodes == report["kept"]
    (demo,) = list_episodes([source])
    episodes = list_episodes([out])
    assert len(episodes) == report["kept"] == report["episodes_in_file"]
    expected = {"grid_3_7": grid_cell_xy(3, 7), "xy_0.55_0.05": (0.55, 0.05)}
    for info in episodes:
        with h5py.File(out, "r") as f:
            attrs = dict(f["data"][info.name].attrs)
        target = attrs["target"]
        assert info.source == "generated" and info.success and info.grains_scooped >= 5
        assert attrs["from_episode"].endswith(demo.name) and (info.bowl, info.volume) == ("yellow", "low")
        np.testing.assert_allclose(info.bowl_xy, expected[target], atol=1e-9)
        # Recorded as teleoperation records: the master's joints and the contact force the master felt, and a
        # scoop that reached the barley (some contact).
        assert read_contact_force(info).shape == (info.num_samples, 3)
        assert np.linalg.norm(read_contact_force(info), axis=1).max() > 0.2
    for attempt in report["attempts"].values():
        assert attempt["status"] == "kept" or attempt["status"] in ("missed", "too few grains", "protective stop") \
            or attempt["status"].startswith("retarget: "), attempt
    # Rerun: nothing is done again.
    assert main(args) == 0
    again = json.loads((tmp_path / "generated.h5.report.json").read_text())
    assert all(a["skipped"] for a in again["attempts"].values()) and again["kept"] == report["kept"]
    # Both sessions beside the file: the command and its commit (what a result of record cites).
    sessions = json.loads((tmp_path / "generated.provenance.json").read_text())["sessions"]
    assert len(sessions) == 2 and {"command", "commit", "seconds"} <= set(sessions[0])


def test_generate_refuses_what_it_cannot_do(source, tmp_path):
    out = str(tmp_path / "g.h5")
    with pytest.raises(UserError, match="no successful green/high demonstration to transform"):
        run_generate(GenerateConfig((str(source),), out, ("grid_3_7",), bowl="green", volume="high"))
    with pytest.raises(UserError, match="off the table"):
        GenerateConfig((str(source),), out, ("xy_2.0_0.0",))
    with pytest.raises(UserError, match="unknown position"):
        GenerateConfig((str(source),), out, ("s9",))
    # A file generated with other settings is refused before any work (the report holds them).
    config = GenerateConfig((str(source),), out, ("grid_3_7",), bowl="yellow", volume="low", seed=1)
    (tmp_path / "g.h5.report.json").write_text(json.dumps({"settings": {**json.loads(json.dumps(
        {"repetitions": 1, "bowl": "yellow", "volume": "low", "seed": 0, "rate_hz": 10.0, "sources": {}}))}}))
    with pytest.raises(UserError, match="generated with other settings .*seed"):
        run_generate(config)
    with pytest.raises(UserError, match=r"--slowdown must be in \[1, 2.5\]"):
        GenerateConfig((str(source),), out, ("grid_3_7",), slowdown=0.5)


def test_a_report_from_before_slowdown_resumes_at_the_default_and_refuses_another(source):
    from workbench.data.generate import check_resumable

    old = {"settings": {"repetitions": 1, "bowl": "yellow", "volume": "low", "seed": 0, "rate_hz": 10.0,
                        "sources": {}}}  # a report written before --slowdown existed: played at 1.75
    config = GenerateConfig((str(source),), "g.h5", ("grid_3_7",), bowl="yellow", volume="low")
    check_resumable(config, old, {})  # the default: no difference
    faster = GenerateConfig((str(source),), "g.h5", ("grid_3_7",), bowl="yellow", volume="low", slowdown=1.25)
    with pytest.raises(UserError, match="generated with other settings .*slowdown"):
        check_resumable(faster, old, {})


def test_generate_grows_by_repetitions_without_redoing_any(source, tmp_path):
    """More repetitions on resume add tasks only (each is seeded from its key): the learning curve's larger
    sets contain its smaller ones, and a smaller rerun keeps the larger set in the report."""
    out = str(tmp_path / "grow.h5")
    one = GenerateConfig((str(source),), out, ("grid_3_7",), bowl="yellow", volume="low")
    first = run_generate(one, progress=False)
    assert first["attempted"] == 1
    two = GenerateConfig((str(source),), out, ("grid_3_7",), repetitions=2, bowl="yellow", volume="low")
    grown = run_generate(two, progress=False)
    key0 = "generated/grid_3_7/yellow/low/00"
    assert grown["attempted"] == 2 and grown["attempts"][key0]["skipped"]
    assert not grown["attempts"]["generated/grid_3_7/yellow/low/01"]["skipped"]
    assert grown["attempts"][key0]["grains"] == first["attempts"][key0]["grains"]
    again = run_generate(one, progress=False)  # the smaller set again: nothing done, nothing forgotten
    assert again["attempted"] == 2 and all(a["skipped"] for a in again["attempts"].values())
