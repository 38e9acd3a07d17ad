"""A checkpoint's file: `torch.save`'s zip (`.pt`, what training writes) or safetensors (`.safetensors`).

Both hold the same dict (``learners.checkpoint`` lists its keys) and load without running code: a `.pt` through
``torch.load(weights_only=True)``, a `.safetensors` file because the format holds tensors and a JSON header only.
In a `.safetensors` file every tensor of the dict is one of the file's tensors, named by its place in the dict
(``state_dict/encoder.0.weight``, ``ensemble/state_dict/...``, ``feature_bank/inputs``), and everything else is
JSON in the header's metadata under ``scoop-workbench/learners``, each tensor's place holding
``{"__tensor__": NAME}``. The tensors keep their dtype, shape and bytes, so the weights' fingerprint (stored in
the dict and checked on load) is the same in either file.

Which format a file is in is read from its first bytes, not its name.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import torch

SAFETENSORS = ".safetensors"
METADATA_KEY = "scoop-workbench/learners"
_TENSOR = "__tensor__"


def write_payload(path: str | os.PathLike, payload: dict) -> None:
    """Write ``payload`` to ``path``: safetensors when its name ends in `.safetensors`, else `torch.save`. The
    file appears under its name only when complete (written to a temporary beside it, then renamed)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    try:
        if path.suffix == SAFETENSORS:
            from safetensors.torch import save_file

            tensors: dict[str, torch.Tensor] = {}
            tree = _split(payload, [], tensors)
            save_file(tensors, str(tmp), metadata={METADATA_KEY: json.dumps(tree)})
        else:
            torch.save(payload, tmp)
        os.replace(tmp, path)  # a killed writer never leaves a half checkpoint under the real name
    except BaseException:
        tmp.unlink(missing_ok=True)  # a failed save (the name is a folder, the disk is full) leaves no temporary
        raise


def read_payload(path: str | os.PathLike) -> object:
    """The dict a checkpoint file holds, whichever format it is in (the caller checks what it holds)."""
    if not is_safetensors(path):
        return torch.load(path, map_location="cpu", weights_only=True)
    from safetensors import safe_open

    with safe_open(str(path), framework="pt", device="cpu") as f:
        metadata = f.metadata() or {}
        tensors = {name: f.get_tensor(name) for name in f.keys()}  # noqa: SIM118 (not a dict)
    if METADATA_KEY not in metadata:
        return {"format": None, "safetensors_metadata_keys": sorted(metadata)}  # a foreign safetensors file
    return _join(json.loads(metadata[METADATA_KEY]), tensors)


def is_safetensors(path: str | os.PathLike) -> bool:
    """Whether the file starts as a safetensors file does: an 8-byte little-endian header length that fits the
    file, then the JSON header's ``{`` (a `torch.save` zip starts ``PK``)."""
    p = Path(path)
    with p.open("rb") as f:
        head = f.read(9)
    return len(head) == 9 and head[8:9] == b"{" and int.from_bytes(head[:8], "little") <= p.stat().st_size - 8


def _split(obj, place: list[str], tensors: dict[str, torch.Tensor]):
    """``obj`` with every tensor replaced by ``{"__tensor__": name}``, the tensors collected under those names."""
    if isinstance(obj, torch.Tensor):
        name = "/".join(place) or "tensor"
        while name in tensors:
            name += "'"
        tensors[name] = obj.detach().cpu().contiguous().clone()  # safetensors refuses tensors sharing memory
        return {_TENSOR: name}
    if isinstance(obj, dict):
        return {k: _split(v, [*place, str(k)], tensors) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_split(v, [*place, str(i)], tensors) for i, v in enumerate(obj)]
    return obj


def _join(tree, tensors: dict[str, torch.Tensor]):
    """The inverse of `_split`."""
    if isinstance(tree, dict):
        if set(tree) == {_TENSOR}:
            return tensors[tree[_TENSOR]]
        return {k: _join(v, tensors) for k, v in tree.items()}
    if isinstance(tree, list):
        return [_join(v, tensors) for v in tree]
    return tree
