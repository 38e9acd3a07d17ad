"""Self-describing checkpoints and the loaders that check them.

A checkpoint is one dict of plain values and tensors, in a `.pt` file (``torch.save``, loaded with
``weights_only=True``) or a `.safetensors` file (its tensors as the file's, the rest as JSON in its metadata:
``learners.checkpoint_file``); loading either never runs code, and gives the same dict and fingerprint:

    format, format_version   "scoop-workbench/learners", 1
    kind                     "dcae" | "lstm"
    created                  ISO-8601 time
    config                   the model's config (DCAEConfig / LSTMConfig as a dict)
    state_dict, fingerprint  the weights and their SHA-256
    normalisation            DCAE: the ImageNormaliser; LSTM: the MinMaxNormaliser of its inputs
    calibration              the confidence thresholds (learners.confidence.Calibration)
    provenance               the files and episodes trained on, and held out
    training                 hyper-parameters, seed, device, precision, loss history, wall time
    versions                 python, torch, numpy, h5py, learners
    dcae                     LSTM only: the DCAE it was trained on (path, fingerprint, config, normalisation)
    ensemble                 LSTM, optional: the extra members of the ``ensemble`` signal (stacked
                             state_dict, its fingerprint, seeds, bootstrap resamples)
    feature_bank             LSTM, optional: the ``feature_novelty`` signal's bank (inputs, steps,
                             episodes as tensors, k, window, rows, fingerprint)

The optional keys came after format version 1 and leave it unchanged: a checkpoint without them loads
with no members and no bank (those two signals are then off), and an older reader ignores them.

Loaders raise ``CheckpointError`` (a ValueError) naming what does not match and what to do.
``convert_checkpoint`` writes a checkpoint again in the other format (the same dict, checked first).
"""

from __future__ import annotations

import datetime
import hashlib
import os
import platform
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np
import torch

from learners.checkpoint_file import read_payload, write_payload
from learners.confidence import Calibration
from learners.dcae import DCAE, DCAEConfig
from learners.ensemble import stack_states
from learners.episodes.errors import MissingFileError, UserError
from learners.feature_bank import FeatureBank
from learners.image_normaliser import ImageNormaliser
from learners.lstm import LSTMConfig, MinMaxNormaliser, SequenceLSTM
from learners.version import __version__

FORMAT = "scoop-workbench/learners"
FORMAT_VERSION = 1
_REQUIRED = ("kind", "config", "state_dict", "fingerprint", "normalisation", "calibration", "provenance",
             "training", "versions")


class CheckpointError(UserError):
    """A checkpoint that cannot be used: corrupt, of the wrong kind, or not matching its partner."""


def library_versions() -> dict[str, str]:
    return {"python": platform.python_version(), "torch": str(torch.__version__), "numpy": str(np.__version__),
            "h5py": str(h5py.__version__), "learners": str(__version__)}


def plain(obj):
    """``obj`` as plain python values (dict/list/str/int/float/bool/None, tensors kept), so that
    ``torch.load(weights_only=True)`` can read it back."""
    if isinstance(obj, torch.Tensor) or obj is None or isinstance(obj, bool | int | float | str):
        return obj
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return plain(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    return str(obj)


def state_fingerprint(state_dict: dict[str, torch.Tensor]) -> str:
    """SHA-256 over the names, dtypes, shapes and bytes of the weights (independent of the file)."""
    h = hashlib.sha256()
    for name in sorted(state_dict):
        t = state_dict[name].detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


def _payload(kind: str, model: torch.nn.Module, config: dict, normalisation: dict, calibration: Calibration,
             provenance: dict, training: dict) -> dict:
    state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
    return plain({"format": FORMAT, "format_version": FORMAT_VERSION, "kind": kind,
                  "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
                  "config": config, "state_dict": state, "fingerprint": state_fingerprint(state),
                  "normalisation": normalisation, "calibration": calibration.to_dict(), "provenance": provenance,
                  "training": training, "versions": library_versions()})


@dataclass
class LoadedDCAE:
    """A DCAE checkpoint, loaded and checked; ``model`` is in eval mode."""

    path: str
    model: DCAE
    config: DCAEConfig
    normaliser: ImageNormaliser
    calibration: Calibration
    fingerprint: str
    meta: dict = field(default_factory=dict)


@dataclass
class LoadedLSTM:
    """An LSTM checkpoint, loaded and checked; ``model`` is in eval mode."""

    path: str
    model: SequenceLSTM
    config: LSTMConfig
    normaliser: MinMaxNormaliser
    calibration: Calibration
    fingerprint: str
    dcae: dict
    meta: dict = field(default_factory=dict)
    members: tuple[SequenceLSTM, ...] = ()  # the ensemble's extra members (eval mode); () without
    bank: FeatureBank | None = None  # the feature_novelty bank; None without


def save_dcae(path: str | os.PathLike, model: DCAE, normaliser: ImageNormaliser, calibration: Calibration,
              provenance: dict, training: dict) -> str:
    """Write a DCAE checkpoint; returns its weights' fingerprint."""
    payload = _payload("dcae", model, model.config.to_dict(), normaliser.to_dict(), calibration, provenance,
                       training)
    write_payload(path, payload)  # .pt: torch.save, as training writes; .safetensors: safetensors
    return payload["fingerprint"]


def save_lstm(path: str | os.PathLike, model: SequenceLSTM, normaliser: MinMaxNormaliser, calibration: Calibration,
              provenance: dict, training: dict, dcae: LoadedDCAE, members: list[SequenceLSTM] | tuple = (),
              bank: FeatureBank | None = None, ensemble_info: dict | None = None) -> str:
    """Write an LSTM checkpoint that records the DCAE whose features it was trained on.

    Args:
        members: the ensemble's extra members (same config as ``model``); none: no ``ensemble`` signal.
        bank: the ``feature_novelty`` bank; None: no such signal.
        ensemble_info: stored with the members (seeds, resamples).
    """
    payload = _payload("lstm", model, model.config.to_dict(), normaliser.to_dict(), calibration, provenance,
                       training)
    payload["dcae"] = plain({"path": str(Path(dcae.path).resolve()), "fingerprint": dcae.fingerprint,
                             "config": dcae.config.to_dict(), "normalisation": dcae.normaliser.to_dict()})
    if members:
        if any(m.config != model.config for m in members):
            raise UserError("every ensemble member must have the main LSTM's config; train them with it")
        stacked = stack_states(members)
        payload["ensemble"] = plain({**(ensemble_info or {}), "members": len(members), "state_dict": stacked,
                                     "fingerprint": state_fingerprint(stacked)})
    if bank is not None:
        arrays = {k: torch.from_numpy(v.copy()) for k, v in bank.arrays().items()}
        payload["feature_bank"] = plain({**arrays, **bank.params(), "fingerprint": state_fingerprint(arrays)})
    write_payload(path, payload)  # .pt: torch.save, as training writes; .safetensors: safetensors
    return payload["fingerprint"]


def read_checkpoint(path: str | os.PathLike, kind: str) -> dict:
    """The raw checkpoint dict of ``kind`` (``"dcae"`` or ``"lstm"``), with its envelope checked."""
    p = Path(path)
    if p.is_dir():
        raise MissingFileError(f"{kind.upper()} checkpoint {p} is a folder, not a file: give the .pt or .safetensors "
                               f"file inside it")
    if not p.is_file():
        other = p.with_suffix(".pt" if p.suffix == ".safetensors" else ".safetensors")
        if other.is_file():  # a command written before its checkpoint was converted (docs/results/ holds .safetensors)
            raise MissingFileError(f"{kind.upper()} checkpoint {p} does not exist, but {other} does (the same "
                                   f"checkpoint in the other file format): pass {other}")
        raise MissingFileError(f"{kind.upper()} checkpoint {p} does not exist; train one with "
                                f"`workbench train {kind}` (or learners.jobs) and save it as {p}")
    try:
        raw = read_payload(p)
    except Exception as err:  # torch and safetensors raise many types for truncated / foreign files
        raise CheckpointError(f"{p} is not a readable checkpoint (truncated or corrupt: {type(err).__name__}: "
                              f"{str(err).splitlines()[0] if str(err) else ''}); retrain it or copy it again") from err
    if not isinstance(raw, dict) or raw.get("format") != FORMAT:
        raise CheckpointError(f"{p} is not a learners checkpoint (its 'format' is "
                              f"{raw.get('format') if isinstance(raw, dict) else type(raw).__name__!r}, expected "
                              f"{FORMAT!r}); pass a file written by `workbench train {kind}`")
    version = raw.get("format_version")
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise CheckpointError(f"{p} has checkpoint format version {version}, this learners ({__version__}) "
                              f"reads up to {FORMAT_VERSION}; upgrade learners or retrain")
    missing = [k for k in _REQUIRED if k not in raw]
    if missing:
        raise CheckpointError(f"{p} lacks {', '.join(missing)}; it is incomplete, retrain it")
    if raw["kind"] != kind:
        raise CheckpointError(f"{p} is a {str(raw['kind']).upper()} checkpoint, but a {kind.upper()} checkpoint is "
                              f"needed here; pass the {kind.upper()} file (from `workbench train {kind}`)")
    if state_fingerprint(raw["state_dict"]) != raw["fingerprint"]:
        raise CheckpointError(f"{p}: the weights do not match the recorded fingerprint "
                              f"{raw['fingerprint'][:12]}; the file was altered or damaged, retrain or copy it again")
    return raw


def convert_checkpoint(src: str | os.PathLike, dst: str | os.PathLike) -> str:
    """Write checkpoint ``src`` again as ``dst`` (`.safetensors` or `.pt`, by its name): the same dict, checked
    as the loaders check it (envelope, config, every fingerprint) before writing and after reading ``dst`` back.
    Returns the weights' fingerprint, the same in both files.

    Raises:
        MissingFileError, CheckpointError.
    """
    loaders = {"dcae": load_dcae, "lstm": load_lstm}
    try:
        kind = read_payload(src).get("kind")
    except Exception:  # missing, corrupt or foreign: read_checkpoint below says which
        kind = None
    kind = kind if kind in loaders else "dcae"
    raw = read_checkpoint(src, kind)
    loaders[kind](src)
    write_payload(dst, raw)
    again = loaders[kind](dst)
    if again.fingerprint != raw["fingerprint"]:
        raise CheckpointError(f"{dst}: written with fingerprint {again.fingerprint[:12]}, not {src}'s "
                              f"{raw['fingerprint'][:12]}; delete it and convert again")
    return raw["fingerprint"]


def _load_state(p: str, model: torch.nn.Module, state: dict) -> None:
    own = model.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    shapes = [f"{k}: checkpoint {tuple(state[k].shape)} vs config {tuple(own[k].shape)}"
              for k in sorted(set(own) & set(state)) if own[k].shape != state[k].shape]
    if missing or unexpected or shapes:
        detail = "; ".join(filter(None, [f"missing {missing[:4]}" if missing else "",
                                         f"unexpected {unexpected[:4]}" if unexpected else "",
                                         "shape mismatch " + ", ".join(shapes[:4]) if shapes else ""]))
        raise CheckpointError(f"{p}: weights do not fit the recorded config ({detail}); retrain it")
    model.load_state_dict(state)


def _config(p: str, cls, d: dict):
    try:
        return cls.from_dict(d)
    except (TypeError, ValueError) as err:
        raise CheckpointError(f"{p}: its config is invalid for this learners version ({err})") from err


def load_dcae(path: str | os.PathLike, device: str | torch.device = "cpu", modality: str | None = None) -> LoadedDCAE:
    """Load and check a DCAE checkpoint.

    Args:
        modality: when given, the DCAE must be for this modality ("rgb" or "depth").

    Raises:
        FileNotFoundError, CheckpointError.
    """
    raw = read_checkpoint(path, "dcae")
    p = str(path)
    config = _config(p, DCAEConfig, raw["config"])
    if modality is not None and config.modality != modality:
        raise CheckpointError(f"{p} is a {config.modality} DCAE but {modality} crops were asked for; use "
                              f"modality {config.modality!r} or a {modality} DCAE")
    model = DCAE(config)
    _load_state(p, model, raw["state_dict"])
    return LoadedDCAE(p, model.to(device).eval(), config, ImageNormaliser.from_dict(raw["normalisation"]),
                      Calibration.from_dict(raw["calibration"]), raw["fingerprint"], _meta(raw))


def load_lstm(path: str | os.PathLike, device: str | torch.device = "cpu") -> LoadedLSTM:
    """Load and check an LSTM checkpoint (use ``check_pair`` with its DCAE before running both)."""
    raw = read_checkpoint(path, "lstm")
    p = str(path)
    if "dcae" not in raw:
        raise CheckpointError(f"{p} does not record the DCAE it was trained on; retrain it")
    config = _config(p, LSTMConfig, raw["config"])
    model = SequenceLSTM(config)
    _load_state(p, model, raw["state_dict"])
    normaliser = MinMaxNormaliser.from_dict(raw["normalisation"])
    if normaliser.dim != config.input_dim:
        raise CheckpointError(f"{p}: normalisation covers {normaliser.dim} inputs but the LSTM takes "
                              f"{config.input_dim}; the file is inconsistent, retrain it")
    return LoadedLSTM(p, model.to(device).eval(), config, normaliser, Calibration.from_dict(raw["calibration"]),
                      raw["fingerprint"], dict(raw["dcae"]), _meta(raw), _members(p, raw, config, device),
                      _bank(p, raw, config))


def _members(p: str, raw: dict, config: LSTMConfig, device) -> tuple[SequenceLSTM, ...]:
    """The ensemble's extra members, checked like the main weights (absent in older checkpoints: none)."""
    ens = raw.get("ensemble")
    if not ens:
        return ()
    stacked = ens.get("state_dict", {})
    if not stacked or state_fingerprint(stacked) != ens.get("fingerprint"):
        raise CheckpointError(f"{p}: the ensemble members' weights do not match their recorded fingerprint; the "
                              f"file was altered or damaged, retrain or copy it again")
    count = {len(t) for t in stacked.values()}
    if len(count) != 1:
        raise CheckpointError(f"{p}: the ensemble members' tensors disagree on the member count; retrain it")
    members = []
    for k in range(count.pop()):
        member = SequenceLSTM(config)
        _load_state(f"{p} (ensemble member {k + 1})", member, {n: t[k] for n, t in stacked.items()})
        members.append(member.to(device).eval())
    return tuple(members)


def _bank(p: str, raw: dict, config: LSTMConfig) -> FeatureBank | None:
    """The feature_novelty bank (absent in older checkpoints: None)."""
    bank = raw.get("feature_bank")
    if not bank:
        return None
    arrays = {k: bank.get(k) for k in ("inputs", "steps", "episodes")}
    if any(not isinstance(a, torch.Tensor) for a in arrays.values()) or \
            state_fingerprint(arrays) != bank.get("fingerprint"):
        raise CheckpointError(f"{p}: the feature bank does not match its recorded fingerprint; the file was "
                              f"altered or damaged, retrain or copy it again")
    out = FeatureBank.from_arrays({k: a.numpy() for k, a in arrays.items()}, bank)
    if out.dim != config.input_dim:
        raise CheckpointError(f"{p}: the feature bank holds {out.dim}-dimensional inputs but the LSTM takes "
                              f"{config.input_dim}; the file is inconsistent, retrain it")
    return out


def check_pair(dcae: LoadedDCAE, lstm: LoadedLSTM) -> None:
    """Raise ``CheckpointError`` unless ``lstm`` was trained on ``dcae``'s features."""
    if lstm.config.feature_dim != dcae.config.feature_dim:
        raise CheckpointError(f"LSTM {lstm.path} takes {lstm.config.feature_dim} features but DCAE {dcae.path} gives "
                              f"{dcae.config.feature_dim}; pass the DCAE the LSTM was trained with")
    if lstm.dcae.get("fingerprint") != dcae.fingerprint:
        raise CheckpointError(f"LSTM {lstm.path} was trained on DCAE {lstm.dcae.get('fingerprint', '?')[:12]} "
                              f"({lstm.dcae.get('path')}), but DCAE {dcae.path} is {dcae.fingerprint[:12]}; pass the "
                              f"DCAE it was trained with or retrain the LSTM on DCAE {dcae.path}")


def _meta(raw: dict) -> dict:
    return {k: raw.get(k) for k in ("created", "format_version", "provenance", "training", "versions")}
