"""Jobs run by one worker object each process builds once: in this process, in spawned processes, or on Ray actors
(`plan-dataset`'s cells, `generate`'s demonstrations)."""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Iterator, Sequence

_WORKER = None  # this process's worker (a pool process builds its own once)


def _init(worker_class: type, init_args: tuple) -> None:
    global _WORKER
    _WORKER = worker_class(*init_args)


def _run(job):
    assert _WORKER is not None, "worker not initialised"
    return _WORKER.run(job)


def worker_results(worker_class: type, init_args: tuple, jobs: Sequence, workers: int,
                   backend: str = "local") -> Iterator:
    """`worker_class(*init_args).run(job)` for every job, yielded as they finish: one worker here (`workers` 1), one
    per spawned process, or one per Ray actor (`backend` "ray": `workbench.raypool.actor_results`). Each worker's
    `close()` is called when its jobs are done (here and on Ray; a pool process's ends with the process)."""
    if not jobs:
        return
    if backend == "ray":
        from workbench.raypool import actor_results

        yield from actor_results(worker_class, init_args, jobs, workers, close=True)
        return
    if workers == 1:
        worker = worker_class(*init_args)
        try:
            yield from map(worker.run, jobs)
        finally:
            worker.close()
        return
    # Spawned workers import numpy afresh: one BLAS/OpenMP thread each (2 workers on 2 cores).
    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(name, "1")
    with mp.get_context("spawn").Pool(min(workers, len(jobs)), initializer=_init,
                                      initargs=(worker_class, init_args)) as pool:
        yield from pool.imap_unordered(_run, jobs)
