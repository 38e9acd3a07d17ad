"""A checkpoint converted to safetensors is the same checkpoint: the same dict, fingerprints and model outputs,
and it loads wherever a `.pt` does; a `.pt` is still written and read by torch as before."""

from __future__ import annotations

import json

import pytest
import torch
from safetensors import safe_open
from safetensors.torch import save_file

from learners.checkpoint import CheckpointError, convert_checkpoint, load_dcae, load_lstm, read_checkpoint
from learners.checkpoint_file import METADATA_KEY, is_safetensors, read_payload, write_payload
from learners.predictor import load_predictor, recorded_dcae


@pytest.fixture(scope="module")
def converted(trained, tmp_path_factory):
    out = tmp_path_factory.mktemp("safetensors")
    fingerprints = {kind: convert_checkpoint(trained[kind].checkpoint, out / f"{kind.upper()}.safetensors")
                    for kind in ("dcae", "lstm")}
    return {"dir": out, "fingerprints": fingerprints, "dcae": out / "DCAE.safetensors",
            "lstm": out / "LSTM.safetensors"}


def _same(a, b, where="") -> None:
    """Equal nested values, tensors equal in dtype, shape and every value."""
    if isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and a.dtype == b.dtype and a.shape == b.shape, where
        assert torch.equal(a, b), where
    elif isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), f"{where}: {set(a) ^ set(b)}"
        for k in a:
            _same(a[k], b[k], f"{where}/{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{where}/{i}")
    else:
        assert a == b or (a != a and b != b), f"{where}: {a!r} != {b!r}"  # NaN == NaN here


def test_the_same_dict_and_fingerprints_in_either_file(trained, converted):
    for kind in ("dcae", "lstm"):
        pt, st = trained[kind].checkpoint, converted[kind]
        assert not is_safetensors(pt) and is_safetensors(st)
        raw_pt, raw_st = read_checkpoint(pt, kind), read_checkpoint(st, kind)
        _same(raw_pt, raw_st, kind)
        assert converted["fingerprints"][kind] == raw_pt["fingerprint"] == raw_st["fingerprint"]
    lstm_pt, lstm_st = load_lstm(trained["lstm"].checkpoint), load_lstm(converted["lstm"])
    assert lstm_st.fingerprint == lstm_pt.fingerprint and lstm_st.dcae == lstm_pt.dcae
    assert len(lstm_st.members) == len(lstm_pt.members) > 0 and lstm_st.bank is not None
    assert lstm_st.calibration == lstm_pt.calibration and lstm_st.normaliser == lstm_pt.normaliser


def test_the_same_outputs_from_either_file(trained, converted):
    dcae_pt, dcae_st = load_dcae(trained["dcae"].checkpoint), load_dcae(converted["dcae"])
    assert dcae_st.fingerprint == dcae_pt.fingerprint and dcae_st.config == dcae_pt.config
    x = torch.rand(2, 3, 130, 130)
    with torch.no_grad():
        for a, b in zip(dcae_pt.model(x), dcae_st.model(x), strict=True):
            assert torch.equal(a, b)
    lstm_pt, lstm_st = load_lstm(trained["lstm"].checkpoint), load_lstm(converted["lstm"])
    seq = torch.rand(1, 12, lstm_pt.config.input_dim)
    with torch.no_grad():
        for a, b in zip([lstm_pt.model, *lstm_pt.members], [lstm_st.model, *lstm_st.members], strict=True):
            assert torch.equal(a(seq)[0], b(seq)[0])


def test_a_safetensors_file_holds_tensors_and_json_only(converted):
    with safe_open(str(converted["lstm"]), framework="pt") as f:
        names, meta = set(f.keys()), f.metadata()  # noqa: SIM118 (not a dict)
    assert any(n.startswith("state_dict/") for n in names) and any(n.startswith("ensemble/") for n in names)
    assert any(n.startswith("feature_bank/") for n in names)
    tree = json.loads(meta[METADATA_KEY])
    assert tree["format"] == "scoop-workbench/learners" and tree["kind"] == "lstm" and len(tree["fingerprint"]) == 64


def test_training_still_writes_torch_files(trained, tmp_path):
    raw = torch.load(trained["dcae"].checkpoint, weights_only=True)  # what a .pt is, unchanged
    write_payload(tmp_path / "again.pt", raw)
    assert not is_safetensors(tmp_path / "again.pt")
    assert load_dcae(tmp_path / "again.pt").fingerprint == raw["fingerprint"]
    assert convert_checkpoint(tmp_path / "again.pt", tmp_path / "back.safetensors") == raw["fingerprint"]
    assert convert_checkpoint(tmp_path / "back.safetensors", tmp_path / "back.pt") == raw["fingerprint"]
    _same(read_checkpoint(tmp_path / "back.pt", "dcae"), raw)


def test_a_tampered_or_foreign_safetensors_file_is_refused(trained, converted, tmp_path):
    raw = read_payload(converted["dcae"])
    raw["state_dict"]["encoder_fc.0.bias"] += 1.0
    write_payload(tmp_path / "tampered.safetensors", raw)
    with pytest.raises(CheckpointError, match="do not match the recorded fingerprint"):
        load_dcae(tmp_path / "tampered.safetensors")
    save_file({"w": torch.zeros(2)}, str(tmp_path / "foreign.safetensors"))
    with pytest.raises(CheckpointError, match="not a learners checkpoint"):
        load_dcae(tmp_path / "foreign.safetensors")
    data = converted["dcae"].read_bytes()
    (tmp_path / "cut.safetensors").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        convert_checkpoint(tmp_path / "cut.safetensors", tmp_path / "never.pt")
    assert not (tmp_path / "never.pt").exists()


def test_an_lstm_finds_its_converted_dcae_beside_it(trained, converted, tmp_path):
    """The LSTM records `DCAE.pt`; committed beside it as `DCAE.safetensors`, that is the one it runs with."""
    raw = read_payload(converted["lstm"])
    raw["dcae"]["path"] = str(tmp_path / "gone" / "DCAE.pt")  # recorded where it no longer is
    write_payload(tmp_path / "LSTM.safetensors", raw)
    (tmp_path / "DCAE.safetensors").write_bytes(converted["dcae"].read_bytes())
    assert recorded_dcae(tmp_path / "LSTM.safetensors", raw["dcae"]["path"]) == tmp_path / "DCAE.safetensors"
    predictor = load_predictor(tmp_path / "LSTM.safetensors")
    assert predictor.dcae.fingerprint == converted["fingerprints"]["dcae"]


def test_the_conversion_tool(trained, tmp_path, capsys):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "tools" / "convert_checkpoint.py"
    spec = importlib.util.spec_from_file_location("convert_checkpoint", path)
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    src = tmp_path / "DCAE.pt"
    src.write_bytes(trained["dcae"].checkpoint.read_bytes())
    assert tool.main([str(src)]) == 0
    fingerprint = load_dcae(src).fingerprint
    assert f"fingerprint {fingerprint}" in capsys.readouterr().out
    assert load_dcae(tmp_path / "DCAE.safetensors").fingerprint == fingerprint
    assert tool.main([str(tmp_path / "none.pt"), str(tmp_path / "x.safetensors")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_a_command_naming_the_pt_of_a_converted_checkpoint_is_told_the_new_name(converted):
    from learners.episodes.errors import MissingFileError

    with pytest.raises(MissingFileError, match=r"DCAE.pt does not exist, but .*DCAE.safetensors does.*pass"):
        load_dcae(converted["dir"] / "DCAE.pt")
