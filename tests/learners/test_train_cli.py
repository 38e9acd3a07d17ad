"""`workbench train dcae|lstm` end to end on a tiny file, and its one-line errors."""

from __future__ import annotations

import json
import re

import h5py
import pytest

from learners.checkpoint import load_dcae, load_lstm
from learners.episodes.digest import seal
from learners.synthetic import write_episodes
from workbench import cli


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    eps = [{"position": p, "bowl": b, "frames": 8, "phase": ph}
           for p in ("s1", "s4") for b, ph in (("yellow", 0.0), ("green", 1.0))]
    eps += [{"position": "grid_0_0", "source": "planner", "frames": 6}, {"position": "s7", "frames": 8}]
    path = write_episodes(tmp_path_factory.mktemp("cli") / "tiny.h5", eps)
    with h5py.File(path, "a") as f:  # recorded without the depth camera: `--modality depth` must say so
        for name in f["data"]:
            del f["data"][name]["obs/depth"]
    seal(path)  # edited on purpose: seal it again (learners.episodes.digest)
    return path


def test_help_lists_train_and_its_parser_takes_the_documented_options(capsys):
    with pytest.raises(SystemExit) as done:
        cli.main(["--help"])
    assert done.value.code == 0
    assert re.search(r"^\s+train\s+train the DCAE or the LSTM-RNN", capsys.readouterr().out, re.M)
    args = cli.build_parser().parse_args(["train", "lstm", "--data", "a.h5", "b.h5", "--dcae", "d.pt", "--out", "l.pt",
                                          "--positions", "s1,s4", "--window", "5"])
    assert args.func.__name__ == "run_lstm" and args.data == ["a.h5", "b.h5"] and args.positions == ("s1", "s4")
    assert args.window == 5 and args.dcae == "d.pt"
    with pytest.raises(SystemExit) as done:
        cli.main(["train", "dcae", "--out", "x.pt"])
    assert done.value.code == 2 and "--data" in capsys.readouterr().err


def test_train_dcae_then_lstm_end_to_end(tiny, tmp_path, capsys):
    dcae_out, lstm_out = tmp_path / "DCAE.pt", tmp_path / "LSTM.pt"
    rc = cli.main(["train", "dcae", "--data", str(tiny), "--experiment", "A1-A7r_s1s4", "--out", str(dcae_out),
                   "--epochs", "1", "--batch-size", "8", "--device", "auto", "--seed", "1", "--quiet"])
    assert rc == 0
    for name in ("DCAE.pt", "DCAE_loss.png", "DCAE_reconstruction.png"):
        assert (tmp_path / name).stat().st_size > 0
    dcae = load_dcae(dcae_out)
    prov = dcae.meta["provenance"]
    assert len(prov["train_episodes"]) + len(prov["held_out_episodes"]) == 6  # s1, s4, s7 demos + planner images
    assert "A1-A7r_s1s4" in prov["selection"] and dcae.meta["training"]["config"]["seed"] == 1

    rc = cli.main(["train", "lstm", "--data", str(tiny), "--experiment", "A1-A7r_s1s4", "--dcae", str(dcae_out),
                   "--out", str(lstm_out), "--iterations", "10", "--window", "5", "--hidden-size", "16",
                   "--layers", "1", "--ensemble", "2", "--quiet"])
    assert rc == 0
    for name in ("LSTM.pt", "LSTM_loss.png", "LSTM_prediction.png"):
        assert (tmp_path / name).stat().st_size > 0
    lstm = load_lstm(lstm_out)
    assert {k.split(":")[1] for k in lstm.meta["provenance"]["train_episodes"] +
            lstm.meta["provenance"]["held_out_episodes"]} == {"demo_0", "demo_1", "demo_2", "demo_3"}  # s1 and s4
    assert lstm.config.window == 5 and lstm.dcae["fingerprint"] == dcae.fingerprint
    assert len(lstm.members) == 1 and lstm.meta["training"]["config"]["ensemble"] == 2  # --ensemble 2: one extra
    out = capsys.readouterr().out
    assert "wrote" in out and "thresholds novelty" in out and "thresholds surprise" in out
    assert "ensemble of 2 LSTMs" in out and "feature_novelty" in out
    for name in ("DCAE", "LSTM"):  # each checkpoint's session beside it (the command is sys.argv: pytest's here)
        (session,) = json.loads((tmp_path / f"{name}.provenance.json").read_text())["sessions"]
        assert {"command", "commit", "seconds", "cpu"} <= set(session) and session["seconds"] > 0

    levers = tmp_path / "LSTM_levers.pt"
    rc = cli.main(["train", "lstm", "--data", str(tiny), "--experiment", "A1-A7r_s1s4", "--dcae", str(dcae_out),
                   "--out", str(levers), "--iterations", "5", "--window", "5", "--hidden-size", "8", "--layers", "1",
                   "--ensemble", "1", "--phase", "--joint-target", "increment", "--quiet"])
    config = load_lstm(levers).config
    assert rc == 0 and config.phase_input and config.joint_target == "increment"
    assert len(config.increment_scale) == 6 and config.input_dim == 17  # 10 features, 6 joints, the clock


@pytest.mark.parametrize(("extra", "message"), [
    (["--positions", "s9"], "no episodes in .* match positions=s9"),
    (["--modality", "depth"], "has no 'depth'.*use modality 'rgb'"),
    (["--experiment", "A1_s1", "--positions", "s1"], "drop --positions or --experiment"),
    (["--experiment", "Z9"], "experiment name 'Z9'"),
    (["--device", "tpu"], "use auto, cpu, cuda"),
])
def test_train_dcae_bad_input_is_one_line(tiny, tmp_path, capsys, extra, message):
    rc = cli.main(["train", "dcae", "--data", str(tiny), "--out", str(tmp_path / "x.pt"), "--epochs", "1",
                   "--quiet", *extra])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1
    assert err.startswith("workbench train: error:")
    assert re.search(message, err), err


def test_train_lstm_refuses_an_empty_ensemble_before_any_work(tiny, tmp_path, capsys):
    rc = cli.main(["train", "lstm", "--data", str(tiny), "--dcae", str(tmp_path / "none.pt"),
                   "--out", str(tmp_path / "l.pt"), "--ensemble", "0", "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "--ensemble must be at least 1 (got 0)" in err


def test_train_lstm_refuses_a_force_kept_out_of_an_lstm_without_force(tiny, tmp_path, capsys):
    rc = cli.main(["train", "lstm", "--data", str(tiny), "--dcae", str(tmp_path / "none.pt"),
                   "--out", str(tmp_path / "l.pt"), "--force-output-only", "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "--force-output-only needs --force" in err


def test_train_lstm_missing_files_are_named(tiny, tmp_path, capsys):
    rc = cli.main(["train", "lstm", "--data", str(tiny), "--dcae", str(tmp_path / "none.pt"),
                   "--out", str(tmp_path / "l.pt"), "--quiet"])
    assert rc == 2 and "none.pt does not exist" in capsys.readouterr().err
    rc = cli.main(["train", "dcae", "--data", str(tmp_path / "missing.h5"), "--out", str(tmp_path / "d.pt")])
    assert rc == 2 and "missing.h5 does not exist" in capsys.readouterr().err
