"""Digests that make a damaged episode file an error instead of wrong numbers (docs/episode_format.md, "Integrity").

Two layers, both written by the one writer (`learners.episodes.store`):

- **The seal**: SHA-256 of the whole file after its 512-byte HDF5 user block, written into that user block
  when the file is complete. HDF5 ignores a user block, so every tool reads the file as before; our readers
  check the seal before HDF5 parses a byte, so a flipped byte anywhere — attributes, chunk index, heaps,
  data — is one clear error, and a damaged structure can never reach libhdf5 (which loops forever on some
  damaged heaps). Checked once per process per (file, inode, mtime, size).
- **Episode digests**: the attribute `digest` of each `demo_N` holds SHA-256 (128 bits, hex) of every
  dataset's dtype, shape and bytes and of the other attributes (canonical JSON). They name the episode
  and the field at fault, and they still protect an episode whose file was edited (and so lost its seal).

Files written before the digests existed carry neither: `validate` warns, readers read them as before.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

DIGEST_ATTR = "digest"
USERBLOCK = 512  # bytes; HDF5's smallest user block
_MAGIC = b"SCOOP-EPISODES-SEAL/1 sha256="
_HEX = 32  # 128 bits per field: ample against corruption (this is no defence against forgery)
_verified: set[tuple[str, int, int, int]] = set()


def array_digest(value: Any) -> str:
    """Digest of one array: its dtype, shape and C-order bytes (the values as read back, not as stored)."""
    arr = np.ascontiguousarray(value)
    h = hashlib.sha256(f"{arr.dtype.str}{arr.shape}".encode())
    h.update(arr.data if arr.size else b"")
    return h.hexdigest()[:_HEX]


def _canonical(value: Any) -> Any:
    if isinstance(value, bytes):
        return ["bytes", value.hex()]
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "SOU":
            return ["array", value.dtype.kind, [_canonical(v) for v in value.ravel().tolist()]]
        return ["array", value.dtype.str, list(value.shape), value.ravel().tolist()]
    if isinstance(value, np.generic):
        return [value.dtype.str, _canonical(value.item())]
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    return ["repr", repr(value)]


def attrs_digests(attrs: Mapping[str, Any]) -> dict[str, str]:
    """{"attrs/<name>": digest} of an episode's attributes (all but `digest`) as h5py reads them back: type
    and value in canonical JSON, one per attribute so that `validate` can name the one that changed."""
    out = {}
    for name, value in attrs.items():
        if name != DIGEST_ATTR:
            text = json.dumps(_canonical(value), separators=(",", ":"), allow_nan=True)
            out[f"attrs/{name}"] = hashlib.sha256(text.encode()).hexdigest()[:_HEX]
    return out


def attrs_mismatches(attrs: Mapping[str, Any]) -> list[str] | None:
    """The attributes ("attrs/<name>") that differ from the episode's digest; None when it has no digest.
    A damaged digest attribute is reported as ["digest"]."""
    if DIGEST_ATTR not in attrs:
        return None
    try:
        stored = {k: v for k, v in decode(attrs[DIGEST_ATTR]).items() if k.startswith("attrs/")}
    except ValueError:
        return [DIGEST_ATTR]
    return mismatches(stored, attrs_digests(attrs))


def encode(fields: Mapping[str, str]) -> str:
    """The `digest` attribute's text: {"sha256": {"attrs/bowl": hex, ..., "obs/rgb": hex, ...}}."""
    return json.dumps({"sha256": dict(sorted(fields.items()))}, separators=(",", ":"))


def decode(value: Any) -> dict[str, str]:
    """Field digests from a `digest` attribute. Raises ValueError when it is damaged."""
    if isinstance(value, np.ndarray) and value.shape == ():
        value = value.item()
    if isinstance(value, bytes):
        value = value.decode("utf-8")
    try:
        fields = json.loads(value)["sha256"]
    except (TypeError, KeyError, ValueError) as err:
        raise ValueError(f"the episode's digest attribute is damaged ({type(err).__name__})") from None
    if not isinstance(fields, dict) or not all(isinstance(v, str) and len(v) == _HEX for v in fields.values()):
        raise ValueError("the episode's digest attribute is damaged")
    return fields


def mismatches(stored: Mapping[str, str], computed: Mapping[str, str]) -> list[str]:
    """The fields whose digests differ, or that one side has and the other lacks, in a stable order."""
    return sorted(k for k in set(stored) | set(computed) if stored.get(k) != computed.get(k))


# --- the seal -------------------------------------------------------------------------------------

def _file_hash(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        f.seek(USERBLOCK)
        while block := f.read(1 << 20):
            h.update(block)
    return h.hexdigest()


def _block(hexdigest: str, size: int) -> bytes:
    return (_MAGIC + hexdigest.encode() + f" size={size}\n".encode()).ljust(USERBLOCK, b"\0")


def seal(path: str | os.PathLike) -> None:
    """Write the seal of a closed HDF5 file created with `userblock_size=USERBLOCK`. Call it again after
    editing such a file on purpose (h5py keeps the user block but not its meaning)."""
    path = Path(path)
    block = _block(_file_hash(path), path.stat().st_size)
    with open(path, "r+b") as f:
        f.write(block)


def check_seal(path: str | os.PathLike) -> str | None:
    """None when the file is sealed and its bytes match; "unsealed" when it carries no seal (written before
    seals, or by another tool); else a one-line reason the file is damaged."""
    path = Path(path)
    st = path.stat()
    stamp = (str(path.resolve()), st.st_ino, st.st_mtime_ns, st.st_size)
    if stamp in _verified:
        return None
    with open(path, "rb") as f:
        head = f.read(USERBLOCK)
    if not head.startswith(_MAGIC) or st.st_size <= USERBLOCK:
        return "unsealed"
    stored = head[len(_MAGIC):len(_MAGIC) + 64].decode("ascii", "replace")
    size = head[len(_MAGIC) + 70:].split(b"\n")[0].decode("ascii", "replace")
    if not size.isdigit() or head != _block(stored, int(size)):
        return "its seal (the SHA-256 in its first 512 bytes) is damaged"
    if int(size) != st.st_size:
        return f"truncated or corrupt HDF5 file (it has {st.st_size} of the {size} bytes it was written with)"
    if _file_hash(path) != stored:
        return "its bytes differ from the SHA-256 sealed into it when it was written: the file is corrupt"
    _verified.add(stamp)
    return None


__all__ = ["DIGEST_ATTR", "USERBLOCK", "array_digest", "attrs_digests", "attrs_mismatches", "check_seal", "decode",
           "encode", "mismatches", "seal"]
