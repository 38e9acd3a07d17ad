"""`workbench dataset info`: an episode file summarised from its attributes and shapes (images are not read)."""

from __future__ import annotations

import os
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from learners.episodes.read import (
    DAMAGE_ERRORS,
    DatasetError,
    demo_names,
    first_line,
    natural_key,
    open_episode_file,
    read_attrs,
    read_env_args,
)


@dataclass
class DatasetSummary:
    """What `workbench dataset info` prints. Counts are over episodes; `frames` over all frames."""

    path: str
    file_bytes: int
    episodes: int
    frames: int
    frames_min: int
    frames_max: int
    sources: dict[str, int]
    positions: dict[str, int]
    bowl_volume: dict[str, dict[str, float]]  # "yellow/high" -> {episodes, successes, mean_grains}
    success_rate: float  # NaN without episodes
    mean_grains: float  # NaN without episodes
    env_args: dict[str, Any] = field(default_factory=dict)

    @property
    def bytes_per_frame(self) -> float:
        return self.file_bytes / self.frames if self.frames else float("nan")

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "bytes_per_frame": self.bytes_per_frame}


def _summary_rows(path: Path) -> tuple[list[str], list[int], list[dict[str, Any]], dict[str, Any]]:
    """(demo names, T per episode, attributes per episode, env_args) of a file."""
    with open_episode_file(path) as f:
        data = f["data"]
        names = demo_names(data)
        lengths, rows = [], []
        for name in names:
            try:
                group = data[name]
                # read_attrs checks them against the episode's digest: info never prints a damaged value
                rows.append(vars(read_attrs(group, name)))
                lengths.append(int(group["actions"].shape[0]))
            except DAMAGE_ERRORS as err:
                raise DatasetError(path, f"{name} cannot be summarised ({first_line(err)}); run "
                                         f"`workbench dataset validate {path}` for details") from None
        return names, lengths, rows, read_env_args(data)


def summarize(path: str | os.PathLike) -> DatasetSummary:
    """Summarise an episode file from its attributes and shapes (image data is not read).

    Raises:
        DatasetError: the file cannot be read (see `open_dataset`), or an episode lacks the attributes
            the summary needs (run `validate` for the full list).
    """
    path = Path(path)
    try:
        names, lengths, rows, env = _summary_rows(path)
    except DatasetError:
        raise
    except DAMAGE_ERRORS as err:  # a damaged unsealed file (a sealed one fails to open): one line, no traceback
        raise DatasetError(path, f"cannot be summarised ({first_line(err)}); run `workbench dataset validate "
                                 f"{path}` for details") from None
    sources = Counter(r["source"] for r in rows)
    positions = Counter(r["position"] for r in rows)
    groups: dict[str, list[dict]] = {}
    for r in rows:
        groups.setdefault(f"{r['bowl']}/{r['volume']}", []).append(r)
    bowl_volume = {
        name: {"episodes": len(rs), "successes": sum(bool(r["success"]) for r in rs),
               "mean_grains": float(np.mean([int(r["grains_scooped"]) for r in rs]))}
        for name, rs in sorted(groups.items())
    }
    return DatasetSummary(
        path=str(path), file_bytes=path.stat().st_size, episodes=len(names), frames=int(sum(lengths)),
        frames_min=min(lengths, default=0), frames_max=max(lengths, default=0),
        sources=dict(sorted(sources.items())),
        positions=dict(sorted(positions.items(), key=lambda kv: natural_key(kv[0]))),
        bowl_volume=bowl_volume,
        success_rate=float(np.mean([bool(r["success"]) for r in rows])) if rows else float("nan"),
        mean_grains=float(np.mean([int(r["grains_scooped"]) for r in rows])) if rows else float("nan"),
        env_args=env,
    )


def _size(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB"):
        if n < 1000 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return f"{n:.1f} GB"


def _frames(env: dict[str, Any]) -> str:
    """How the frames were taken: a rate for recordings; for a planner file, poses sampled along each planned
    scoop (its env_args say `frames: "planner poses"`): they are not a timed recording, whatever rate_hz says."""
    if env.get("frames") == "planner poses":
        poses, rotations = env.get("poses"), env.get("rotations")
        n_rot = len(rotations) if isinstance(rotations, list) else rotations
        if isinstance(poses, int) and isinstance(n_rot, int):
            return (f", frames: {poses} poses x {n_rot} wrist rotation{'' if n_rot == 1 else 's'} sampled along "
                    f"each planned scoop (not a timed recording)")
        return ", frames: poses sampled along each planned scoop (not a timed recording)"
    rate = env.get("rate_hz")
    return f", recorded at {rate:g} Hz" if isinstance(rate, (int, float)) and not isinstance(rate, bool) else ""


def format_summary(s: DatasetSummary) -> str:
    """The text `workbench dataset info` prints."""
    mean = s.frames / s.episodes if s.episodes else 0.0
    lines = [
        f"{s.path}: {s.episodes} episode{'' if s.episodes == 1 else 's'}, {s.frames} frames "
        f"({mean:.1f} per episode, min {s.frames_min}, max {s.frames_max})",
        f"file size: {_size(s.file_bytes)} ({_size(s.bytes_per_frame) if s.frames else '-'} per frame)",
    ]
    env = s.env_args
    if env:
        lines.append(f"env: {env.get('env_name', '?')}, format {env.get('format_version', '?')}{_frames(env)}")
    lines.append("sources: " + (", ".join(f"{k} {v}" for k, v in s.sources.items()) or "-"))
    lines.append("positions: " + (", ".join(f"{k} {v}" for k, v in s.positions.items()) or "-"))
    if s.episodes:
        lines.append(f"{'bowl/volume':<14}{'episodes':>9}{'success':>14}{'mean grains':>13}")
        for name, g in s.bowl_volume.items():
            n, ok = int(g["episodes"]), int(g["successes"])
            lines.append(f"{name:<14}{n:>9}{f'{ok} ({100 * ok / n:.0f}%)':>14}{g['mean_grains']:>13.1f}")
        ok = round(s.success_rate * s.episodes)
        lines.append(f"{'all':<14}{s.episodes:>9}{f'{ok} ({100 * s.success_rate:.0f}%)':>14}{s.mean_grains:>13.1f}")
    return "\n".join(lines)


