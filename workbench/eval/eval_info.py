"""Evaluations in the field's conventions: an `eval_info` block like lerobot-eval's `eval_info.json`.

lerobot-eval (lerobot 0.4.4, `lerobot/scripts/lerobot_eval.py`) writes `per_task` / `per_group` / `overall`
aggregates (`pc_success` in percent, `n_episodes`, `eval_s`, `eval_ep_s`) and, per episode, `episode_ix`,
`success` and `seed`. The comparison's rows (`workbench.eval.evaluation.run_cases`: one per policy, position and
seed) map onto that with the policy as the group; added here, because 2-20 runs say little on their own: the
seed list and `pc_success_wilson95`, the Wilson 95 % interval in percent (`workbench.eval.report.wilson_interval`).

    info = eval_info(rows, eval_s=elapsed)          # -> results.json["eval_info"], eval_info.json
    info["per_group"]["hybrid"]["pc_success"]       # 85.0
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from workbench.eval.stats import wilson_interval


def _episode_wall_s(row: dict) -> float | None:
    """The wall seconds one run took: its simulated duration over its real-time factor (None if unknown)."""
    rtf = row.get("real_time_factor")
    if not rtf or row.get("duration") is None:
        return None
    return float(row["duration"]) / float(rtf)


def _aggregate(rows: Sequence[dict]) -> dict[str, Any]:
    k, n = sum(bool(r["success"]) for r in rows), len(rows)
    lo, hi = wilson_interval(k, n)
    seeds = sorted({int(r["seed"]) for r in rows if r.get("seed") is not None})
    return {"n_episodes": n, "n_success": k, "seeds": seeds,
            "pc_success": 100.0 * k / n if n else float("nan"), "pc_success_wilson95": [100.0 * lo, 100.0 * hi]}


def eval_info(rows: Sequence[dict], eval_s: float | None = None, group: str = "policy") -> dict[str, Any]:
    """The eval_info block of evaluation rows (`success`, `seed`, `policy`, `position`, ... each).

    Args:
        rows: the runs, in the order they are reported.
        eval_s: the evaluation's wall time in seconds (the command's); None: the runs' own wall times, summed
            (a resumed evaluation reuses runs, so its elapsed time says little).
        group: the row field that forms `per_group` (lerobot-eval: the task group; here the policy).
    """
    per_episode = [{"episode_ix": i, "success": bool(r["success"]),
                    "seed": None if r.get("seed") is None else int(r["seed"]),  # rows made by hand may lack one
                    **{k: r[k] for k in (group, "position", "trial", "bowl", "volume", "grains", "duration")
                       if k in r}}
                   for i, r in enumerate(rows)]
    groups: dict[str, list[dict]] = {}
    for r in rows:
        groups.setdefault(str(r.get(group)), []).append(r)
    walls = [w for w in map(_episode_wall_s, rows) if w is not None]
    episodes_wall_s = float(sum(walls)) if len(walls) == len(rows) else None
    seconds = eval_s if eval_s is not None else episodes_wall_s
    overall = _aggregate(rows) if rows else {"n_episodes": 0, "seeds": [], "pc_success": float("nan")}
    overall.update(eval_s=seconds, eval_ep_s=None if seconds is None or not rows else seconds / len(rows),
                   episodes_wall_s=episodes_wall_s)
    return {"format": "lerobot-eval eval_info (lerobot 0.4.4) + seeds and Wilson 95 % intervals",
            "per_episode": per_episode, "per_group": {g: _aggregate(rs) for g, rs in sorted(groups.items())},
            "overall": overall}


def write_eval_info(out_dir: str | os.PathLike, info: dict[str, Any]) -> Path:
    """`out_dir/eval_info.json`, atomically (the file lerobot-eval writes)."""
    path = Path(out_dir) / "eval_info.json"
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(info, indent=2))
    os.replace(tmp, path)
    return path


__all__ = ["eval_info", "write_eval_info"]
