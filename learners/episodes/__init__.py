"""The episode contract: numpy + h5py only, the leaf both `learners` and `workbench` read and write through.

    spec     names, dtypes, shapes and attribute values of docs/episode_format.md (`EpisodeAttrs`), generic
             `env_args`, `actions_from_joint_pos`
    read     the one reader: open a file, demo_N order, natural key order, strict attributes, arrays
    frames   `FrameBuffer`: one episode's frames at a fixed rate
    writer   `write_episode`: the datasets of one demo_N group
    store    the one writer of files: atomic shards, consolidation, resume (`EpisodeStore`)
    digest   the whole-file seal (HDF5 user block) and the per-field episode digests
    child    run a check in a forked child with a time limit (libhdf5 can hang on a damaged heap)
    inspect  the checker behind `workbench dataset validate`
    summary  the summary behind `workbench dataset info`
    errors   `UserError`, `MissingFileError`
    force    `LowPass`: the contact force's 5 Hz low-pass (the protective stop, the reflected force, the
             `force` signal and the videos share it; it defines `obs/reflected_force`)

It imports only the standard library, numpy and h5py (tests/test_import_boundaries.py): the conversion
between `env_args` and the cell's configuration lives on the workbench side (`workbench.data.env_args`).
"""
