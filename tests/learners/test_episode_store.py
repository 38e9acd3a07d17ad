"""Recording: frames -> arrays, the episode store (atomic shards, consolidation, resume, concurrency)."""

from __future__ import annotations

import json
import multiprocessing
import os
import signal

import h5py
import numpy as np
import pytest

from learners.episodes.digest import seal
from learners.episodes.spec import EpisodeAttrs, make_env_args
from learners.episodes.store import EpisodeStore, FrameBuffer, actions_from_joint_pos

ENV = make_env_args(rate_hz=10.0, collection="test")


def synthetic_episode(T: int = 12, seed: int = 0):
    """Arrays with the documented dtypes/shapes; depth has no-reading zeros."""
    rng = np.random.default_rng(seed)
    depth = rng.uniform(1.4, 1.7, size=(T, 130, 130)).astype(np.float32)
    depth[:, :5, :5] = 0.0
    joint_pos = rng.normal(size=(T, 6)).astype(np.float32)
    obs = {
        "rgb": rng.integers(0, 256, size=(T, 130, 130, 3), dtype=np.uint8),
        "depth": depth,
        "joint_pos": joint_pos,
        "master_joint_pos": (joint_pos + 0.01).astype(np.float32),
        "ft": rng.normal(size=(T, 6)).astype(np.float32),
    }
    return obs, actions_from_joint_pos(joint_pos)


def attrs_for(key: str, seed: int = 0, **over) -> dict:
    attrs = dict(bowl="yellow", volume="high", position="s3", bowl_xy=(0.53, 0.052), seed=seed, key=key,
                 source="scripted", success=True, grains_scooped=40 + seed)
    attrs.update(over)
    return attrs


def put_episode(store: EpisodeStore, key: str, seed: int, T: int = 12) -> bool:
    obs, actions = synthetic_episode(T, seed)
    return store.put(key, obs, actions, attrs_for(key, seed))


def assert_same_episode(episode, key: str, seed: int, T: int = 12) -> None:
    obs, actions = synthetic_episode(T, seed)
    for name, arr in obs.items():
        assert episode.obs[name].dtype == arr.dtype
        np.testing.assert_array_equal(episode.obs[name], arr)
    np.testing.assert_array_equal(episode.actions, actions)
    assert episode.attrs == EpisodeAttrs.from_mapping(attrs_for(key, seed))


# --- FrameBuffer -----------------------------------------------------------------------------------

def test_frame_buffer_stacks_frames_and_actions_are_the_next_pose():
    obs, _ = synthetic_episode(5)
    buf = FrameBuffer(rate_hz=10.0)
    for t in range(5):
        buf.add(obs["rgb"][t], obs["depth"][t].astype(np.float64), obs["joint_pos"][t].tolist(),
                obs["master_joint_pos"][t], obs["ft"][t])
    got, actions = buf.to_episode()
    assert len(buf) == 5
    for name in obs:
        np.testing.assert_array_equal(got[name], obs[name])
        assert got[name].dtype == obs[name].dtype
    assert actions.shape == (5, 6) and actions.dtype == np.float32
    np.testing.assert_array_equal(actions[:-1], obs["joint_pos"][1:])
    np.testing.assert_array_equal(actions[-1], obs["joint_pos"][-1])


def test_frame_buffer_records_at_its_rate_without_catch_up_bursts():
    buf = FrameBuffer(rate_hz=10.0)
    frame = (np.zeros((130, 130, 3), np.uint8), np.zeros((130, 130)), np.zeros(6), np.zeros(6), np.zeros(6))
    steps = [k for k in range(240 * 2) if buf.due(k / 240) and buf.add(*frame, t=k / 240) is None]
    assert len(steps) == 20 and np.all(np.diff(steps) == 24)  # 10 Hz at a 240 Hz control loop
    buf.clear()
    buf.add(*frame, t=0.0)
    buf.add(*frame, t=0.35)  # late: slots 0.1-0.3 were missed
    assert not buf.due(0.39) and buf.due(0.4)


@pytest.mark.parametrize("field, value, message", [
    ("rgb", np.zeros((130, 130, 3), np.float32), "uint8"),
    ("depth", np.zeros((130, 131)), "shape"),
    ("joint_pos", np.array([0, 0, 0, 0, 0, np.nan]), "non-finite"),
    ("depth", -np.ones((130, 130)), "negative"),
])
def test_frame_buffer_rejects_bad_frames_naming_the_field(field, value, message):
    frame = dict(rgb=np.zeros((130, 130, 3), np.uint8), depth=np.zeros((130, 130)), joint_pos=np.zeros(6),
                 master_joint_pos=np.zeros(6), ft=np.zeros(6))
    frame[field] = value
    with pytest.raises(ValueError, match=message) as err:
        FrameBuffer().add(**frame)
    assert field in str(err.value)
    with pytest.raises(ValueError, match="no frames"):
        FrameBuffer().to_episode()


# --- round trip ------------------------------------------------------------------------------------

def test_an_episode_round_trips_through_hdf5_exactly(tmp_path):
    path = tmp_path / "demos.h5"
    store = EpisodeStore(path, ENV)
    trajectory = {"t": np.linspace(0, 2, 7), "q": np.ones((7, 6)), "qd": np.zeros((7, 6)), "qdd": np.zeros((7, 6))}
    obs, actions = synthetic_episode(12, seed=3)
    attrs = attrs_for("exp2/s3/yellow/high/03", 3, source="planner", success=False, position="grid_2_7",
                      operator="alice")
    assert store.put("exp2/s3/yellow/high/03", obs, actions, attrs, trajectory=trajectory)
    assert store.has("exp2/s3/yellow/high/03") and store.keys() == ["exp2/s3/yellow/high/03"]
    assert store.consolidate() == 1

    with h5py.File(path, "r") as f:
        assert int(f["data"].attrs["total"]) == 12
        env = json.loads(f["data"].attrs["env_args"])
        assert env == {**ENV, "env_name": "ScoopCell", "format_version": 1}
        demo = f["data/demo_0"]
        for name, arr in obs.items():
            assert demo["obs"][name].dtype == arr.dtype
            np.testing.assert_array_equal(demo["obs"][name][()], arr)
        np.testing.assert_array_equal(demo["actions"][()], actions)
        assert demo["obs/rgb"].chunks == (1, 130, 130, 3) and demo["obs/rgb"].compression == "gzip"
        assert demo["obs/depth"].chunks == (1, 130, 130) and demo["obs/depth"].compression == "gzip"
        a = demo.attrs
        assert (a["num_samples"], a["bowl"], a["volume"], a["position"], a["seed"], a["key"], a["source"]) == (
            12, "yellow", "high", "grid_2_7", 3, "exp2/s3/yellow/high/03", "planner")
        assert a["bowl_xy"].dtype == np.float64 and tuple(a["bowl_xy"]) == (0.53, 0.052)
        assert a["success"] == np.False_ and isinstance(a["success"], np.bool_)
        assert a["grains_scooped"] == 43 and a["operator"] == "alice"
        for name, arr in trajectory.items():
            np.testing.assert_array_equal(demo["trajectory"][name][()], arr)

    reopened = EpisodeStore(path)  # env_args read back from the file
    episode = reopened.get("exp2/s3/yellow/high/03")
    assert episode.attrs == EpisodeAttrs.from_mapping(attrs)
    np.testing.assert_array_equal(episode.trajectory["q"], trajectory["q"])
    np.testing.assert_array_equal(episode.obs["depth"], obs["depth"])


def test_consolidation_orders_episodes_by_key_with_numbers_as_numbers(tmp_path):
    store = EpisodeStore(tmp_path / "demos.h5", ENV)
    keys = ["exp2/s10/green/low/00", "exp2/s2/yellow/high/01", "exp2/s2/yellow/high/00", "exp1/s1/a/9"]
    for i, key in enumerate(keys):
        put_episode(store, key, seed=i, T=5 + i)
    assert store.consolidate() == 4
    with h5py.File(tmp_path / "demos.h5", "r") as f:
        stored = [f["data"][f"demo_{i}"].attrs["key"] for i in range(4)]
        assert int(f["data"].attrs["total"]) == 5 + 6 + 7 + 8
    assert stored == ["exp1/s1/a/9", "exp2/s2/yellow/high/00", "exp2/s2/yellow/high/01", "exp2/s10/green/low/00"]
    assert store.keys() == stored


def test_putting_a_key_again_is_a_no_op_and_a_collision_is_an_error(tmp_path):
    store = EpisodeStore(tmp_path / "demos.h5", ENV)
    assert put_episode(store, "k/1", seed=1)
    assert not put_episode(store, "k/1", seed=1)  # a resumed run re-doing a finished episode
    obs, actions = synthetic_episode()
    with pytest.raises(ValueError, match=r"'k/1' is already recorded with different attributes \(seed: stored 1"):
        store.put("k/1", obs, actions, attrs_for("k/1", seed=2))
    with pytest.raises(ValueError, match="attrs\\['key'\\] is 'other'"):
        store.put("k/2", obs, actions, attrs_for("other"))


@pytest.mark.parametrize("change, message", [
    (lambda o, a, at: at.update(bowl="red"), "attribute 'bowl' is 'red'"),
    (lambda o, a, at: at.pop("success"), "attribute 'success' is missing"),
    (lambda o, a, at: o.update(depth=o["depth"][:, :, :129]), r"obs/depth: shape \(12, 130, 129\)"),
    (lambda o, a, at: o.update(ft=o["ft"][:-1]), "T differs"),
    (lambda o, a, at: o.update(rgb=o["rgb"].astype(np.int16)), "obs/rgb: dtype int16"),
    (lambda o, a, at: o.pop("master_joint_pos"), "obs/master_joint_pos: missing"),
])
def test_put_rejects_bad_episodes_naming_the_field(tmp_path, change, message):
    store = EpisodeStore(tmp_path / "demos.h5", ENV)
    obs, actions = synthetic_episode()
    attrs = attrs_for("k")
    change(obs, actions, attrs)
    with pytest.raises(ValueError, match=message):
        store.put("k", obs, actions, attrs)
    assert not store.has("k")


def test_clear_errors_for_bad_paths_and_foreign_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist: create it first"):
        EpisodeStore(tmp_path / "missing" / "demos.h5", ENV)
    (tmp_path / "notes.h5").write_text("not hdf5")
    with pytest.raises(ValueError, match="not an HDF5 file"):
        EpisodeStore(tmp_path / "notes.h5", ENV)
    with h5py.File(tmp_path / "other.h5", "w") as f:
        f["x"] = 1
    with pytest.raises(ValueError, match="not an episode file"):
        EpisodeStore(tmp_path / "other.h5", ENV)
    with pytest.raises(ValueError, match="is a folder"):
        EpisodeStore(tmp_path, ENV)
    store = EpisodeStore(tmp_path / "demos.h5", ENV)
    put_episode(store, "a", 0)
    store.consolidate()
    with pytest.raises(ValueError, match="other env_args"):
        EpisodeStore(tmp_path / "demos.h5", make_env_args(rate_hz=20.0))
    with pytest.raises(ValueError, match="nothing to consolidate"):
        EpisodeStore(tmp_path / "empty.h5", ENV).consolidate()
    with pytest.raises(ValueError, match="JSON-serialisable"):
        EpisodeStore(tmp_path / "x.h5", {"camera": object()})


def test_a_truncated_consolidated_file_is_named_as_such(tmp_path):
    path = tmp_path / "demos.h5"
    store = EpisodeStore(path, ENV)
    put_episode(store, "a", 0)
    store.consolidate(remove_parts=True)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="truncated or corrupt"):
        EpisodeStore(path, ENV)


# --- resume ----------------------------------------------------------------------------------------

def test_resume_from_the_consolidated_file_when_the_parts_are_gone(tmp_path):
    path = tmp_path / "demos.h5"
    store = EpisodeStore(path, ENV)
    for i in range(3):
        put_episode(store, f"e/{i}", i)
    store.consolidate(remove_parts=True)
    assert not store.parts_dir.exists()

    resumed = EpisodeStore(path, ENV)
    assert resumed.keys() == ["e/0", "e/1", "e/2"] and resumed.has("e/1")
    assert not put_episode(resumed, "e/1", 1)  # already in the file: nothing written
    assert not resumed.parts_dir.exists()
    for i in range(3, 5):
        assert put_episode(resumed, f"e/{i}", i)
    assert resumed.consolidate() == 5
    final = EpisodeStore(path)
    for i in range(5):
        assert_same_episode(final.get(f"e/{i}"), f"e/{i}", i)


def test_a_store_sees_another_process_consolidating_and_removing_the_parts(tmp_path):
    path = tmp_path / "demos.h5"
    worker, other = EpisodeStore(path, ENV), EpisodeStore(path, ENV)
    put_episode(worker, "a", 0)
    other.consolidate(remove_parts=True)  # "a" moves from its shard into the file
    assert worker.has("a") and worker.keys() == ["a"]
    assert not put_episode(worker, "a", 0)
    assert_same_episode(worker.get("a"), "a", 0)


def test_extra_attributes_round_trip(tmp_path):
    store = EpisodeStore(tmp_path / "demos.h5", ENV)
    obs, actions = synthetic_episode()
    store.put("k", obs, actions, attrs_for("k", operator="bob", speed_scale=np.float32(0.5), gains=(1, 2)))
    store.consolidate(remove_parts=True)
    attrs = EpisodeStore(tmp_path / "demos.h5").get("k").attrs
    assert attrs.extra == {"operator": "bob", "speed_scale": 0.5, "gains": (1, 2)}
    assert not store.put("k", obs, actions, attrs_for("k", operator="bob", speed_scale=0.5, gains=(1, 2)))


def test_masks_survive_reconsolidation_with_the_new_demo_names(tmp_path):
    path = tmp_path / "demos.h5"
    store = EpisodeStore(path, ENV)
    put_episode(store, "b", 1)
    put_episode(store, "c", 2)
    store.consolidate(remove_parts=True)
    with h5py.File(path, "a") as f:
        f["mask/valid"] = np.array([b"demo_1"])  # "c"
    seal(path)  # edited on purpose: seal it again
    put_episode(store, "a", 0)  # sorts first: "c" becomes demo_2
    store.consolidate()
    with h5py.File(path, "r") as f:
        assert list(f["mask/valid"][()]) == [b"demo_2"] and f["data/demo_2"].attrs["key"] == "c"


def _collect(path: str, keys: list[str], kill_at: str | None = None) -> None:
    """A collection worker: records every key not yet stored; with `kill_at`, it SIGKILLs itself after
    writing that episode's temporary shard and before renaming it (the worst moment to die)."""
    import learners.episodes.store as recording

    if kill_at is not None:
        real_fsync = recording._fsync_file

        def fsync_then_die(p):
            real_fsync(p)
            if kill_at.replace("/", "%2F") in p.name:
                os.kill(os.getpid(), signal.SIGKILL)

        recording._fsync_file = fsync_then_die
    store = recording.EpisodeStore(path, ENV)
    for key in keys:
        if not store.has(key):
            put_episode(store, key, seed=int(key.rsplit("/", 1)[1]))


def _spawn(target, *args) -> int:
    proc = multiprocessing.get_context("spawn").Process(target=target, args=args)
    proc.start()
    proc.join(timeout=120)
    return proc.exitcode


def test_a_killed_collection_resumes_with_nothing_lost_or_corrupted(tmp_path):
    path = tmp_path / "demos.h5"
    keys = [f"exp1/s1/yellow/high/{i:02d}" for i in range(6)]
    assert _spawn(_collect, str(path), keys, keys[3]) == -signal.SIGKILL
    store = EpisodeStore(path, ENV)
    assert store.keys() == keys[:3]  # the half-written fourth episode is not there
    leftovers = [p for p in store.parts_dir.iterdir() if p.name.endswith(".tmp")]
    assert len(leftovers) == 1

    assert _spawn(_collect, str(path), keys) == 0  # rerun the same collection
    assert store.keys() == keys
    assert store.consolidate() == 6
    assert not [p for p in store.parts_dir.iterdir() if p.name.endswith(".tmp")]  # the dead writer's temp
    from learners.episodes.inspect import validate

    assert validate(path).ok
    for i, key in enumerate(keys):
        assert_same_episode(store.get(key), key, i)


def _consolidate_and_die(path: str) -> None:
    import learners.episodes.store as recording

    real_fsync = recording._fsync_file

    def fsync_then_die(p):
        real_fsync(p)
        if p.name.endswith(".tmp") and not p.name.startswith("."):
            os.kill(os.getpid(), signal.SIGKILL)

    recording._fsync_file = fsync_then_die
    recording.EpisodeStore(path, ENV).consolidate(remove_parts=True)


def test_a_killed_consolidation_leaves_the_previous_file_intact(tmp_path):
    path = tmp_path / "demos.h5"
    store = EpisodeStore(path, ENV)
    put_episode(store, "k/0", 0)
    store.consolidate(remove_parts=True)
    put_episode(store, "k/1", 1)
    assert _spawn(_consolidate_and_die, str(path)) == -signal.SIGKILL
    assert list(tmp_path.glob("demos.h5.*.tmp"))
    resumed = EpisodeStore(path, ENV)  # the old file is still whole; the new shard is still there
    assert resumed.keys() == ["k/0", "k/1"]
    assert resumed.consolidate() == 2
    assert not list(tmp_path.glob("demos.h5.*.tmp"))
    for i in range(2):
        assert_same_episode(resumed.get(f"k/{i}"), f"k/{i}", i)


def _worker(path: str, worker: int, n: int) -> None:
    from learners.episodes.store import EpisodeStore as Store

    store = Store(path, ENV)
    for i in range(n):
        put_episode(store, f"w{worker}/{i}", seed=10 * worker + i, T=4)


def test_two_processes_put_concurrently_then_consolidate_gives_every_episode(tmp_path):
    path = str(tmp_path / "demos.h5")
    ctx = multiprocessing.get_context("spawn")
    procs = [ctx.Process(target=_worker, args=(path, w, 5)) for w in range(2)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(timeout=120)
    assert [p.exitcode for p in procs] == [0, 0]
    store = EpisodeStore(path, ENV)
    assert store.consolidate() == 10
    with h5py.File(path, "r") as f:
        assert int(f["data"].attrs["total"]) == 40
        keys = sorted(f["data"][d].attrs["key"] for d in f["data"])
    assert keys == sorted(f"w{w}/{i}" for w in range(2) for i in range(5))
    for w in range(2):
        for i in range(5):
            assert_same_episode(store.get(f"w{w}/{i}"), f"w{w}/{i}", 10 * w + i, T=4)
