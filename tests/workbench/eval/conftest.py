"""Shared fixtures of the evaluation tests."""

from __future__ import annotations

from pathlib import Path

import pytest


def _write_stub_checkpoint(path: Path, kind: str, value: float, dcae_fingerprint: str = "0" * 64,
                           provenance: dict | None = None) -> str:
    """A minimal valid checkpoint envelope (no model: stubbed runs never build one); returns its fingerprint."""
    import torch

    from learners.checkpoint import FORMAT, state_fingerprint

    state = {"w": torch.full((3,), value)}
    payload = {"format": FORMAT, "format_version": 1, "kind": kind, "config": {}, "state_dict": state,
               "fingerprint": state_fingerprint(state), "normalisation": {}, "calibration": {},
               "provenance": dict(provenance or {}), "training": {}, "versions": {}}
    if kind == "lstm":
        payload["dcae"] = {"path": "DCAE.pt", "fingerprint": dcae_fingerprint}
    torch.save(payload, path)
    return payload["fingerprint"]


@pytest.fixture
def stub_checkpoint():
    """`stub_checkpoint(path, kind, value, dcae_fingerprint=..., provenance=None) -> fingerprint`."""
    return _write_stub_checkpoint
