"""Writing one episode into an HDF5 group laid out as `data/demo_N` (docs/episode_format.md).

The one place that creates episode datasets: `EpisodeStore` writes its shards with it. Callers validate
first (`EpisodeStore.put` does).
"""

from __future__ import annotations

from collections.abc import Mapping

import h5py
import numpy as np

from learners.episodes.digest import DIGEST_ATTR, array_digest, attrs_digests, encode
from learners.episodes.spec import IMAGE_KEYS, OBS_SPEC, OPTIONAL_OBS_SPEC, TRAJECTORY_SPEC, EpisodeAttrs

# Image compression, measured on Kinect crops of the cell (benchmark figures in docs/episode_format.md):
# gzip 4 gives rgb ~3.6 kB and depth ~7.1 kB per frame (raw: 50.7 kB + 67.6 kB); levels 6 and 9 save
# under 2 % for 3-7x the write time. The byte shuffle filter helps neither: rgb is one byte per sample,
# and the Kinect's quantised float32 depth compresses 2x *worse* with it (14.4 kB), so depth goes without.
GZIP_LEVEL = 4
_SHUFFLE = {"rgb": True, "depth": False}

def write_episode(group: h5py.Group, obs: Mapping[str, np.ndarray], actions: np.ndarray, attrs: EpisodeAttrs,
                  trajectory: Mapping[str, np.ndarray] | None = None) -> None:
    """Write one episode into an empty group (`data/demo_N`). Images are gzip-compressed in one chunk per
    frame (see `GZIP_LEVEL`); the small arrays are stored uncompressed. Every dataset carries HDF5's
    fletcher32 checksum, so a flipped byte anywhere reads as an error (which `dataset validate` reports)
    instead of as a wrong number, and the group's `digest` attribute holds the SHA-256 of every array (hashed
    here, from memory, before compression) and of the other attributes (`learners.episodes.digest`), which
    `validate` and the readers check. The caller has validated the arrays."""
    T = int(actions.shape[0])
    digests = {}
    for name, value in attrs.to_hdf5().items():
        group.attrs[name] = value
    group.attrs["num_samples"] = np.int64(T)
    obs_group = group.create_group("obs")
    present = {**OBS_SPEC, **{k: v for k, v in OPTIONAL_OBS_SPEC.items() if k in obs}}
    for name, (dtype, shape) in present.items():
        data = np.ascontiguousarray(obs[name], dtype=dtype)
        digests[f"obs/{name}"] = array_digest(data)
        if name in IMAGE_KEYS:
            obs_group.create_dataset(name, data=data, chunks=(1, *shape), compression="gzip",
                                     compression_opts=GZIP_LEVEL, shuffle=_SHUFFLE[name], fletcher32=True)
        else:
            obs_group.create_dataset(name, data=data, fletcher32=True)
    actions = np.ascontiguousarray(actions, dtype=np.float32)
    digests["actions"] = array_digest(actions)
    group.create_dataset("actions", data=actions, fletcher32=True)
    if trajectory is not None:
        traj = group.create_group("trajectory")
        for name in TRAJECTORY_SPEC:
            values = np.ascontiguousarray(trajectory[name], dtype=np.float64)
            digests[f"trajectory/{name}"] = array_digest(values)
            traj.create_dataset(name, data=values, fletcher32=True)
    # The attributes as h5py hands them back (str, np.int64, float64 arrays): what a reader will hash.
    digests.update(attrs_digests({k: group.attrs[k] for k in group.attrs}))
    group.attrs[DIGEST_ATTR] = encode(digests)


__all__ = ["GZIP_LEVEL", "write_episode"]
