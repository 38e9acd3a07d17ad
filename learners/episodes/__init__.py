"""The episode contract: numpy + h5py only, the leaf both `learners` and `workbench` read and write through.

    spec     names, dtypes, shapes and attribute values of docs/episode_format.md; `env_args`
    store    the one writer: atomic shards, consolidation, resume (`EpisodeStore`, `FrameBuffer`)
    inspect  the checker and the summary behind `workbench dataset validate|info`

It imports nothing of the workbench (tests/test_import_boundaries.py): the conversion between `env_args`
and the cell's configuration lives on the workbench side.
"""
