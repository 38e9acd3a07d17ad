"""Check episode files: a validation that names the episode and field at fault, and `load_episode`.
Backs `workbench dataset validate` (the summary behind `info` is `learners.episodes.summary`, re-exported
here; the contact-sheet preview is `workbench.viz.preview`).

Plain h5py + numpy; no PyBullet.

    print(format_summary(summarize("demos.h5")))
    report = validate("demos.h5")
    if not report.ok:
        print(report.format())
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from learners.episodes.child import in_child
from learners.episodes.digest import DIGEST_ATTR, array_digest, attrs_digests, check_seal, decode, mismatches
from learners.episodes.read import (
    DAMAGE_ERRORS,
    DEMO_RE,
    DatasetError,
    demo_names,
    first_line,
    open_episode_file,
    read_env_args,
    text,
)
from learners.episodes.spec import (
    OBS_SPEC,
    Episode,
    actions_from_joint_pos,
    array_problems,
    attr_problems,
    env_args_problems,
    read_episode,
    show,
    trajectory_problems,
)

# The one reader's pieces, re-exported: `open_dataset` is the name `workbench dataset` has always used.
open_dataset = open_episode_file


from learners.episodes.summary import DatasetSummary, format_summary, summarize  # noqa: E402,F401 - re-exported

# --- validate --------------------------------------------------------------------------------------

@dataclass
class ValidationReport:
    """The outcome of `validate`. `problems` make the file invalid; `warnings` do not."""

    path: str
    episodes: int = 0
    frames: int = 0
    problems: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    def format(self, max_lines: int = 20) -> str:
        """One line when valid or unreadable; else a header and one line per problem."""
        if self.ok:
            episodes = f"{self.episodes} episode{'' if self.episodes == 1 else 's'}"
            head = f"{self.path}: valid ({episodes}, {self.frames} frames)"
            extra = [f"  warning: {w}" for w in self.warnings[:max_lines]]
            return "\n".join([head, *extra])
        if self.episodes == 0 and len(self.problems) == 1:
            return f"{self.path}: invalid: {self.problems[0]}"
        lines = [f"{self.path}: invalid: {len(self.problems)} problem{'s' * (len(self.problems) != 1)}"]
        lines += [f"  {p}" for p in self.problems[:max_lines]]
        if len(self.problems) > max_lines:
            lines.append(f"  ... and {len(self.problems) - max_lines} more")
        lines += [f"  warning: {w}" for w in self.warnings[:max_lines]]
        return "\n".join(lines)


def _check_episode(data: h5py.Group, name: str, report: ValidationReport) -> int:
    """Check one demo group; returns its T (0 when unknown)."""
    group = data[name]
    try:
        key = text(group.attrs.get("key"))
    except OSError:
        key = None
    where = f"{name} [{key}]" if isinstance(key, str) else name
    problems: list[str] = []
    try:
        attrs = {k: group.attrs[k] for k in group.attrs}
    except OSError as err:
        report.problems.append(f"{where}: attributes unreadable ({first_line(err)})")
        attrs = None
    if attrs is not None:
        problems += attr_problems(attrs)
    try:
        obs = group.get("obs", {})
        actions = group.get("actions")
    except (OSError, KeyError) as err:
        report.problems.append(f"{where}: unreadable ({first_line(err)})")
        return 0
    if not isinstance(obs, (h5py.Group, dict)):
        problems.append("obs: not a group")
        obs = {}
    not_datasets = [f"obs/{k}" for k in obs if not isinstance(obs[k], h5py.Dataset)]
    if actions is not None and not isinstance(actions, h5py.Dataset):
        not_datasets.append("actions")
    if not_datasets:
        report.problems += [f"{where}: {p}: not a dataset" for p in not_datasets]
        report.problems += [f"{where}: {p}" for p in problems]
        return 0
    meta = array_problems(obs, actions, check_values=False)
    problems += meta
    T = int(actions.shape[0]) if actions is not None and len(actions.shape) >= 1 else 0
    arrays, unreadable = {}, []
    if not meta:
        for field_name, dset in [*((f"obs/{k}", obs[k]) for k in obs), ("actions", actions)]:
            try:
                arrays[field_name] = dset[()]
            except DAMAGE_ERRORS as err:
                unreadable.append(field_name)
                problems.append(f"{field_name}: unreadable data, the file is corrupt ({first_line(err)})")
        if not unreadable:
            obs_arrays = {k: arrays[f"obs/{k}"] for k in OBS_SPEC}
            problems += array_problems(obs_arrays, arrays["actions"])
            expected = actions_from_joint_pos(obs_arrays["joint_pos"])
            if arrays["actions"].shape == expected.shape and np.isfinite(arrays["actions"]).all():
                err = float(np.abs(arrays["actions"] - expected).max()) if T else 0.0
                if err > 1e-6:
                    report.warnings.append(f"{where}: actions differ from joint_pos[t+1] by up to {err:.3g} rad")
    if attrs is not None and "num_samples" in attrs:
        ns = attrs["num_samples"]
        if not isinstance(ns, (int, np.integer)) or isinstance(ns, (bool, np.bool_)):
            problems.append(f"attribute 'num_samples' is {show(ns)}: expected an integer")
        elif T and int(ns) != T:
            problems.append(f"attribute 'num_samples' is {int(ns)} but the arrays have T = {T}")
    elif attrs is not None:
        problems.append("attribute 'num_samples' is missing")
    if "trajectory" in group:
        try:
            traj = {k: group["trajectory"][k][()] for k in group["trajectory"]}
            problems += trajectory_problems(traj)
            arrays.update({f"trajectory/{k}": v for k, v in traj.items()})
        except DAMAGE_ERRORS as err:
            unreadable.append("trajectory")
            problems.append(f"trajectory: unreadable ({first_line(err)})")
    if attrs is not None and DIGEST_ATTR in attrs:
        problems += _digest_problems(attrs, arrays, skip=set(unreadable) if not meta else None)
    elif attrs is not None:
        report.warnings.append(f"{where}: no digest (written before digests): damage to its values cannot be "
                               f"detected; record it again to add one")
    report.problems += [f"{where}: {p}" for p in problems]
    return T


def _digest_problems(attrs: dict[str, Any], arrays: dict[str, Any], skip: set[str] | None) -> list[str]:
    """The fields that differ from the episode's `digest` (learners.episodes.digest). `skip`: fields already
    reported unreadable; None when the arrays were not read (their layout is wrong), so only attributes count."""
    try:
        stored = decode(attrs[DIGEST_ATTR])
    except ValueError as err:
        return [str(err)]
    computed = {**attrs_digests(attrs), **{k: array_digest(v) for k, v in arrays.items()}}
    out = []
    for name in mismatches(stored, computed):
        if (not name.startswith("attrs/") if skip is None else
                name in skip or name.startswith("trajectory/") and "trajectory" in skip):
            continue
        if name not in computed:
            out.append(f"{name}: listed in the episode's digest but missing from the file (the file is corrupt)")
        elif name not in stored:
            out.append(f"{name}: not in the episode's digest (added after it was written, or the file is corrupt)")
        else:
            out.append(f"{name}: differs from the episode's digest (the file is corrupt)")
    return out


def validate(path: str | os.PathLike, timeout_s: float = 60.0) -> ValidationReport:
    """Check an episode file against docs/episode_format.md.

    Checks: the file opens (a truncated or corrupt file gets one problem saying so); /data has `total`
    (= the sum of T) and `env_args` (JSON, this env, this format version); episodes are demo_0..demo_{N-1}
    with unique keys; in each, every documented attribute with a documented value, `num_samples` = T,
    every obs field and `actions` with its dtype and shape and one T, values finite, depth >= 0, the
    optional trajectory's shapes; /mask lists name existing episodes. Each problem names the episode
    (and its key) and the field. Integrity: the file's seal and every episode's `digest`
    (`learners.episodes.digest`) are recomputed; a difference names the episode and the field (array or
    attribute). Warnings (not problems): actions that are not joint_pos[t+1]; a file without a seal or
    episodes without digests (written before they existed).

    A file whose seal does not match (or that has none) may be damaged where libhdf5 crashes or loops
    forever, so it is checked in a child process (POSIX fork) given `timeout_s` seconds.
    """
    path = Path(path)
    try:
        damage = check_seal(path) if path.is_file() else None
    except OSError:
        damage = None  # unreadable: open_dataset says why
    if damage is None:
        report = _validate(path)
    else:
        report = _isolated(path, timeout_s)
        if damage == "unsealed":
            report.warnings.insert(0, "the file has no seal (written before seals, or by another tool): damage "
                                      "outside the episodes' digests cannot be detected")
        elif not report.problems:  # else the problems found name the damage more precisely
            report.problems.append(damage)
    undigested = [w for w in report.warnings if "no digest (written before digests)" in w]
    if len(undigested) > 1:
        report.warnings = [w for w in report.warnings if w not in undigested]
        report.warnings.append(f"{len(undigested)} episodes have no digest (written before digests; first: "
                               f"{undigested[0].split(':')[0]}): damage to their values cannot be detected")
    return report


def _isolated(path: Path, timeout_s: float) -> ValidationReport:
    """`_validate(path)` in a forked child: a damaged structure that crashes or hangs libhdf5 becomes one
    problem instead of a dead or stuck process."""
    done, value = in_child(lambda: _validate(path, check_seal_first=False), timeout_s)
    return value if done else ValidationReport(path=str(path), problems=[f"the file is corrupt: {value}"])


def _validate(path: Path, check_seal_first: bool = True) -> ValidationReport:
    report = ValidationReport(path=str(path))
    try:
        f = open_dataset(path, check_seal_first=check_seal_first)
    except DatasetError as err:
        report.problems.append(err.reason)
        return report
    try:
        with f:
            _check_file(f, report)
    except DAMAGE_ERRORS as err:  # a damaged structure outside the episodes (e.g. /data's links)
        report.problems.append(f"unreadable, the file is corrupt ({first_line(err)})")
    return report


def _check_file(f: h5py.File, report: ValidationReport) -> None:
    """The checks of `validate` on an open file, adding to `report`."""
    data = f["data"]
    names = demo_names(data)
    report.episodes = len(names)
    others = [n for n in data if n not in names]
    report.problems += [f"data/{n}: not an episode (expected demo_N)" for n in others]
    numbers = sorted(int(DEMO_RE.match(n)[1]) for n in names)
    if numbers != list(range(len(numbers))):
        missing = sorted(set(range(max(numbers, default=-1) + 1)) - set(numbers))
        report.problems.append(f"data: episodes are not numbered demo_0..demo_{len(numbers) - 1} "
                               f"(missing {', '.join(f'demo_{i}' for i in missing[:5])})")
    if "env_args" not in data.attrs:
        report.problems.append("data: attribute 'env_args' is missing")
    else:
        report.problems += [f"data: {p}" for p in env_args_problems(data.attrs["env_args"])]
    keys: dict[str, str] = {}
    total = 0
    for name in names:
        try:
            total += _check_episode(data, name, report)
            key = text(data[name].attrs.get("key")) if "key" in data[name].attrs else None
        except DAMAGE_ERRORS as err:
            report.problems.append(f"{name}: unreadable ({first_line(err)})")
            continue
        if isinstance(key, str):
            if key in keys:
                report.problems.append(f"{name}: key {key!r} is also the key of {keys[key]}")
            keys[key] = name
    report.frames = total
    if "total" not in data.attrs:
        report.problems.append("data: attribute 'total' is missing")
    else:
        stored = data.attrs["total"]
        if not isinstance(stored, (int, np.integer)) or int(stored) != total:
            report.problems.append(f"data: attribute 'total' is {show(stored)} but the episodes hold {total} "
                                   f"frames")
    if "mask" in f:
        for mask_name in f["mask"]:
            listed = [text(n) for n in f["mask"][mask_name][()]]
            unknown = [n for n in listed if n not in names]
            if unknown:
                report.problems.append(f"mask/{mask_name}: names episodes that do not exist ({unknown[:3]})")


# --- preview ---------------------------------------------------------------------------------------

def load_episode(path: str | os.PathLike, episode: int) -> tuple[Episode, dict[str, Any]]:
    """Read `demo_<episode>` into memory; returns (episode, env_args).

    Raises:
        DatasetError: unreadable file, or an episode that is damaged (a failed checksum, values that differ
            from its digest). IndexError: no such episode (saying the valid range).
    """
    with open_dataset(path) as f:
        try:
            names = demo_names(f["data"])
            if not 0 <= episode < len(names) or f"demo_{episode}" not in f["data"]:
                has = f"{len(names)} episode{'' if len(names) == 1 else 's'}"
                raise IndexError(f"episode {episode} is not in {path}: it has {has} (0..{len(names) - 1})")
            return read_episode(f["data"][f"demo_{episode}"]), read_env_args(f["data"])
        except IndexError:
            raise
        except DAMAGE_ERRORS as err:
            raise DatasetError(path, f"demo_{episode} cannot be read, the file is corrupt ({first_line(err)}); "
                                     f"`workbench dataset validate {path}` names the field") from None



__all__ = ["DatasetError", "DatasetSummary", "ValidationReport", "demo_names", "format_summary", "load_episode",
           "open_dataset", "summarize", "validate"]
