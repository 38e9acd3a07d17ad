"""Resuming without mixing runs: a *stamp* records everything that determines a finished piece of work.

Every resumable job (compare / eval cases, collect, plan-dataset, experiment paper) stores a stamp with
what it finished and compares it with the stamp the current inputs give before reusing the work; a
difference is refused (or, where the job offers it, rerun) with a message naming the field:

    stored = {"seed": 0, "checkpoints": {"lstm": "3f2a..."}}
    now = {"seed": 5, "checkpoints": {"lstm": "9c1d..."}}
    differences(stored, now)   # ["checkpoints.lstm: was 3f2a..., now 9c1d...", "seed: was 0, now 5"]
"""

from __future__ import annotations

import json
import os
from typing import Any


def normalized(value: Any) -> Any:
    """`value` as JSON gives it back (tuples -> lists, numpy scalars -> numbers), so a stamp read from a
    file compares equal to the stamp it was written from."""
    return json.loads(json.dumps(value, default=lambda v: v.item() if hasattr(v, "item") else str(v)))


def _short(value: Any) -> str:
    text = json.dumps(value)
    if isinstance(value, str) and len(value) == 64:  # a SHA-256 fingerprint: its first 12 digits suffice
        return value[:12]
    return text if len(text) <= 60 else text[:57] + "..."


def differences(stored: Any, now: Any, prefix: str = "") -> list[str]:
    """Each field that differs between two stamps, as "path: was X, now Y" (nested mappings by dotted
    path; a field missing on one side shows as "absent"), sorted by path."""
    stored, now = normalized(stored), normalized(now)
    if isinstance(stored, dict) and isinstance(now, dict):
        out = []
        for key in sorted(set(stored) | set(now)):
            path = f"{prefix}.{key}" if prefix else str(key)
            if key not in stored:
                out.append(f"{path}: was absent, now {_short(now[key])}")
            elif key not in now:
                out.append(f"{path}: was {_short(stored[key])}, now absent")
            else:
                out += differences(stored[key], now[key], path)
        return out
    if stored != now:
        return [f"{prefix or 'value'}: was {_short(stored)}, now {_short(now)}"]
    return []


def describe(diffs: list[str], limit: int = 3) -> str:
    """The first `limit` differences, joined for a one-line message."""
    more = f" (and {len(diffs) - limit} more)" if len(diffs) > limit else ""
    return "; ".join(diffs[:limit]) + more



def write_report(path, report: dict) -> dict:
    """``report`` as JSON at ``path``, whole or not at all (a temporary file of this process, then ``os.replace``:
    parallel writers never see each other's half-written file); returns ``report``."""
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "w") as f:
        json.dump(report, f, indent=1)
    os.replace(tmp, path)
    return report


def read_report(path) -> dict:
    """A job's JSON report as a dict; {} when there is none yet or it is unreadable (a kill while writing it)."""
    try:
        with open(path) as f:
            return json.load(f)
    except (FileNotFoundError, json.JSONDecodeError):
        return {}
