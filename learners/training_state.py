"""An interrupted training run resumes: its state at the end of every epoch, saved beside the checkpoint.

The paper-scale DCAE trains for hours on a CPU (50 epochs over ~24,000 crops); an interruption used to
throw all of it away. `EpochState(path, key)` keeps, after each epoch, the model's and optimiser's
state, the learning-rate schedule, the random generators and the history, written atomically; a rerun
with the same key (the training settings, the model's architecture and a digest of the data) continues
from there and gives the same weights as an uninterrupted run. A state with another key is not used: it
is replaced by the new run's. The file is removed when training completes.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import torch


def data_digest(*arrays: np.ndarray | None, samples: int = 64) -> str:
    """A cheap fingerprint of the training data: shapes, dtypes and an evenly spread sample of rows."""
    h = hashlib.sha256()
    for array in arrays:
        if array is None:
            h.update(b"none")
            continue
        array = np.asarray(array)
        h.update(f"{array.shape}{array.dtype}".encode())
        if len(array):
            rows = np.unique(np.linspace(0, len(array) - 1, num=min(samples, len(array))).round().astype(int))
            h.update(np.ascontiguousarray(array[rows]).tobytes())
    return h.hexdigest()


class EpochState:
    """The resumable state of one training run at `path`, valid for runs with the same `key` (JSON data)."""

    def __init__(self, path: str | os.PathLike, key: dict):
        self.path = Path(path)
        self.key = json.loads(json.dumps(key, sort_keys=True, default=str))

    def load(self, device: torch.device | str = "cpu") -> dict | None:
        """The saved state if it belongs to this run (same key), else None."""
        if not self.path.exists():
            return None
        try:
            state = torch.load(self.path, map_location=device, weights_only=False)
        except Exception:  # a state cut off mid-write by a crash is not worth a traceback: start over
            return None
        return state if isinstance(state, dict) and state.get("key") == self.key else None

    def save(self, state: dict) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(f"{self.path.name}.{os.getpid()}.tmp")
        torch.save({**state, "key": self.key}, tmp)
        os.replace(tmp, self.path)

    def clear(self) -> None:
        self.path.unlink(missing_ok=True)


def rng_states(device: torch.device) -> dict:
    """The global torch generators (dropout draws from them)."""
    states = {"cpu": torch.get_rng_state()}
    if device.type == "cuda":
        states["cuda"] = torch.cuda.get_rng_state(device)
    return states


def restore_rng_states(states: dict, device: torch.device) -> None:
    torch.set_rng_state(states["cpu"].cpu())
    if device.type == "cuda" and "cuda" in states:
        torch.cuda.set_rng_state(states["cuda"].cpu(), device)
