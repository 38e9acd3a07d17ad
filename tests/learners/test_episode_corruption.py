"""Corruption cannot pass: flip bytes of a small episode file and check every outcome.

Each flipped file must be either "valid and identical" (validate says valid, and every array and attribute
reads back equal to the original) or a clean error (validate lists problems; a reader raises a one-line
UserError) — never a traceback, never a silently changed value. The positions: every metadata byte of the
file (superblock, object headers with the attributes, the chunk B-trees, heaps) and a seeded sample of the
data bytes.

Run as a script to print the counts (also against an older tree: `PYTHONPATH=<tree> python <this file>`).
"""

from __future__ import annotations

import time
from collections import Counter
from inspect import signature
from pathlib import Path

import h5py
import numpy as np

from learners.data import list_episodes
from learners.episodes.inspect import load_episode, summarize, validate
from learners.episodes.spec import make_env_args
from learners.episodes.store import EpisodeStore, actions_from_joint_pos

FRAMES = 3
HEAP_BYTES = 64  # every byte from the global heap's signature on
ATTR_BYTES = 128  # every byte around demo_0's attribute messages
META_SAMPLES = 80  # other metadata bytes (a seeded sample)
DATA_SAMPLES = 40  # data bytes (a seeded sample)
TIMEOUT_S = 0.5  # validate's limit for its child process on a damaged file (a hang on a damaged heap)


def build_file(path: Path) -> Path:
    """Two short episodes (one with a planner trajectory) written by the one writer, consolidated."""
    store = EpisodeStore(path, make_env_args(rate_hz=10.0))
    yy, xx = np.mgrid[0:130, 0:130]
    for n in range(2):
        q = (np.linspace(0, 1, FRAMES)[:, None] * (np.arange(6) + 1) * 0.1 + n).astype(np.float32)
        disk = ((xx - 40 - 20 * n) ** 2 + (yy - 60) ** 2 < 400)
        rgb = np.where(disk[None, :, :, None], np.uint8(200), (xx % 97)[None, :, :, None]).astype(np.uint8)
        rgb = np.repeat(rgb, FRAMES, axis=0)[..., [0, 0, 0]]
        rgb[:, :, :, 1] += np.arange(FRAMES, dtype=np.uint8)[:, None, None] * 10
        depth = np.where(disk, 0.93, 1.0 + yy / 1000).astype(np.float32)[None].repeat(FRAMES, axis=0)
        obs = {"rgb": rgb, "depth": depth, "joint_pos": q, "master_joint_pos": q + 0.01,
               "ft": np.full((FRAMES, 6), 0.5 * n, np.float32)}
        traj = None
        if n == 1:
            t = np.linspace(0, 1, 4)
            traj = {"t": t, "q": np.tile(t[:, None], 6), "qd": np.ones((4, 6)), "qdd": np.zeros((4, 6))}
        store.put(f"fuzz/{n}", obs, actions_from_joint_pos(q),
                  dict(bowl=("yellow", "green")[n], volume="high", position=f"s{n + 1}", bowl_xy=(0.5, 0.1 * n),
                       seed=n, source=("teleop", "planner")[n], success=bool(n), grains_scooped=34 + n), traj)
    store.consolidate(remove_parts=True)
    return path


def _data_ranges(path: Path) -> list[tuple[int, int]]:
    """(start, end) byte ranges of the raw dataset storage (chunks, contiguous blocks); the rest is metadata."""
    ranges = []

    def visit(_name, obj):
        if not isinstance(obj, h5py.Dataset):
            return
        if obj.chunks is None:
            if obj.id.get_offset() is not None:
                ranges.append((obj.id.get_offset(), obj.id.get_offset() + obj.id.get_storage_size()))
        else:
            for i in range(obj.id.get_num_chunks()):
                info = obj.id.get_chunk_info(i)
                ranges.append((info.byte_offset, info.byte_offset + info.size))

    with h5py.File(path, "r") as f:
        f.visititems(visit)
    return sorted(ranges)


def flip_positions(path: Path, seed: int = 0) -> dict[str, list[int]]:
    """Byte positions to flip, by region: every byte of the global heap's start (where HDF5 keeps the string
    attributes: key, bowl, source, env_args, ...) and of demo_0's attribute messages (grains_scooped, seed,
    bowl_xy, ... inline), a seeded sample of the other metadata (superblock, object headers, chunk B-trees,
    local heaps) and a seeded sample of the data (the chunks)."""
    raw = path.read_bytes()
    is_data = np.zeros(len(raw), bool)
    for start, end in _data_ranges(path):
        is_data[start:end] = True
    heap = raw.find(b"GCOL")
    attrs = raw.find(b"grains_scooped")
    regions = {"heap": list(range(heap, heap + HEAP_BYTES)),
               "attributes": list(range(max(attrs - ATTR_BYTES // 2, 0), attrs + ATTR_BYTES // 2))}
    swept = set(regions["heap"]) | set(regions["attributes"])
    rng = np.random.default_rng(seed)
    meta = [p for p in np.flatnonzero(~is_data).tolist() if p not in swept]
    data = np.flatnonzero(is_data)
    regions["metadata"] = sorted(rng.choice(meta, min(META_SAMPLES, len(meta)), replace=False).tolist())
    regions["data"] = sorted(rng.choice(data, min(DATA_SAMPLES, data.size), replace=False).tolist())
    return regions


def _equal(a, b) -> bool:
    if isinstance(a, dict) or isinstance(b, dict):
        return isinstance(a, dict) and isinstance(b, dict) and a.keys() == b.keys() and all(
            _equal(a[k], b[k]) for k in a)
    if isinstance(a, (np.ndarray, np.generic)) or isinstance(b, (np.ndarray, np.generic)):
        a, b = np.asarray(a), np.asarray(b)
        return a.dtype == b.dtype and a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))
    return type(a) is type(b) and a == b


def snapshot(path: Path) -> dict:
    """Everything in the file, read with plain h5py: {object path: attributes and array}."""
    out = {}

    def visit(name, obj):
        entry = {"attrs": {k: obj.attrs[k] for k in obj.attrs}}
        if isinstance(obj, h5py.Dataset):
            entry["array"] = obj[()]
        out[name] = entry

    with h5py.File(path, "r") as f:
        out["/"] = {"attrs": {k: f.attrs[k] for k in f.attrs}}
        f.visititems(visit)
    return out


def readers(path: Path) -> dict:
    """What the readers return: info's summary, the training loader's episode list, preview's episodes."""
    summary = summarize(path).to_dict()
    summary.pop("file_bytes"), summary.pop("bytes_per_frame"), summary.pop("path")
    episodes = [load_episode(path, i) for i in range(summary["episodes"])]
    return {"summary": summary, "list": [{**vars(i), "file": ""} for i in list_episodes([path])],
            "episodes": [({**ep.obs, "actions": ep.actions, **(ep.trajectory or {})}, ep.attrs, env)
                         for ep, env in episodes]}


def _same_readers(a: dict, b: dict) -> bool:
    pairs = zip(a["episodes"], b["episodes"], strict=False)
    return (a["summary"] == b["summary"] and a["list"] == b["list"] and len(a["episodes"]) == len(b["episodes"])
            and all(_equal(x[0], y[0]) and x[1] == y[1] and x[2] == y[2] for x, y in pairs))


def _clean(err: BaseException, clean: tuple[type, ...]) -> bool:
    return isinstance(err, clean) and "\n" not in str(err).strip()


def outcome(path: Path, original: dict, original_readers: dict, clean: tuple[type, ...]) -> str:
    """How a (possibly damaged) file is handled: "valid and identical", "invalid" (problems listed), or a
    failure: "validate crashed", "validate passed a change", "reader crashed", "reader changed a value"."""
    try:
        limited = "timeout_s" in signature(validate).parameters  # the older validate has no limit
        report = validate(path, timeout_s=TIMEOUT_S) if limited else validate(path)
    except Exception as err:  # noqa: BLE001 -- what the fuzz test counts
        return f"validate crashed ({type(err).__name__})"
    if report.ok:
        try:
            same = _equal(snapshot(path), original)
        except Exception:  # noqa: BLE001 -- unreadable with plain h5py: validate should have said so
            same = False
        if not same:
            return "validate passed a change"
    try:
        got = readers(path)
    except Exception as err:  # noqa: BLE001
        if not _clean(err, clean):
            return f"reader crashed ({type(err).__name__})"
    else:
        if not _same_readers(got, original_readers):
            return "reader changed a value"
    return "valid and identical" if report.ok else "invalid"


def fuzz(workdir: Path, clean: tuple[type, ...], judge=outcome) -> tuple[Counter, dict, int]:
    """Flip each chosen byte of a fresh small file (XOR 0xFF), one fresh file name per flip, and count the
    outcomes. Returns: ({(region, outcome): count}, {outcome: its first positions}, file size in bytes)."""
    good = build_file(workdir / "good.h5")
    raw = good.read_bytes()
    original = snapshot(good)
    counts: Counter = Counter()
    examples: dict[str, list] = {}
    for n, (region, pos) in enumerate((r, p) for r, ps in flip_positions(good).items() for p in ps):
        bad = workdir / f"flip{n}.h5"
        if n == 0:
            bad.write_bytes(raw)
            original_readers = readers(bad)  # as read from an undamaged file: the paths differ only
        flipped = bytearray(raw)
        flipped[pos] ^= 0xFF
        bad.write_bytes(bytes(flipped))
        result = judge(bad, original, original_readers, clean)
        counts[(region, result)] += 1
        examples.setdefault(result, []).append(pos)
        bad.unlink()
    return counts, {k: v[:5] for k, v in examples.items()}, len(raw)


FAILURES = ("crashed", "passed a change", "changed a value")


def test_no_flipped_byte_crashes_or_changes_a_value_unnoticed(tmp_path):
    from learners.episodes.errors import UserError

    counts, examples, size = fuzz(tmp_path, (UserError,))
    failures = {k: v for k, v in counts.items() if any(f in k[1] for f in FAILURES)}
    assert not failures, f"{failures}; first positions: {examples}"
    # a sealed file: every flip in these regions is noticed (only the seal's own magic can be flipped harmlessly)
    assert sum(n for (_, result), n in counts.items() if result == "invalid") == sum(counts.values()), counts


def test_a_changed_attribute_is_named_and_never_printed(tmp_path, capsys):
    """grains_scooped 34 -> 2.4e18 (the issue's case): info and preview refuse in one line (exit 2), validate
    names the episode and the attribute (exit 1) — whether the seal is intact or was renewed after the edit."""
    from learners.episodes.digest import seal
    from workbench.cli import main

    path = build_file(tmp_path / "demos.h5")
    with h5py.File(path, "a") as f:
        f["data/demo_0"].attrs["grains_scooped"] = np.int64(2_400_000_000_000_000_000)
    for resealed in (False, True):
        if resealed:
            seal(path)
        for command in (["info", str(path)], ["preview", str(path), "--out", str(tmp_path / "sheet.png")]):
            assert main(["dataset", *command]) == 2
            err = capsys.readouterr().err.strip()
            assert "\n" not in err and "corrupt" in err and "2400000000000000000" not in err, err
        assert main(["dataset", "validate", str(path)]) == 1
        assert "demo_0 [fuzz/0]: attrs/grains_scooped: differs from the episode's digest" in capsys.readouterr().err
    with h5py.File(path, "r") as f:  # a failed checksum in demo_1's joints (the issue: preview tracebacked)
        offset = f["data/demo_1/obs/joint_pos"].id.get_chunk_info(0).byte_offset
    raw = bytearray(path.read_bytes())
    raw[offset + 3] ^= 0xFF
    path.write_bytes(bytes(raw))
    seal(path)
    assert main(["dataset", "preview", str(path), "--episode", "1", "--out", str(tmp_path / "sheet.png")]) == 2
    assert "demo_1 cannot be read, the file is corrupt" in capsys.readouterr().err


def outcome_or_hang(path: Path, original: dict, original_readers: dict, clean: tuple[type, ...],
                    limit_s: float = 5.0) -> str:
    """`outcome` in a forked child (for trees whose validate or readers can hang on a damaged heap)."""
    import os
    import signal

    result = path.with_suffix(".outcome")
    pid = os.fork()
    if pid == 0:
        try:
            result.write_text(outcome(path, original, original_readers, clean))
        finally:
            os._exit(0)
    for _ in range(int(limit_s / 0.01)):
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            text = result.read_text() if result.exists() else "crashed (the process died)"
            result.unlink(missing_ok=True)
            return text
        time.sleep(0.01)
    os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
    return f"hung (> {limit_s:g} s, killed)"


if __name__ == "__main__":
    import tempfile

    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        counts, examples, size = fuzz(Path(tmp), (ValueError,), outcome_or_hang)
    print(f"file {size} bytes, {sum(counts.values())} flips in {time.perf_counter() - start:.1f} s")
    for (region, result), n in sorted(counts.items()):
        print(f"  {region:<9}{result:<40}{n:>5}")
    print("first positions:", examples)
