"""Ray, the optional parallel backend of plan-dataset and compare: a pool of actors fed jobs as they finish."""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator

from workbench.errors import UserError


def import_ray():
    """The `ray` module, or one line naming the extra to install."""
    try:
        import ray
    except ImportError:
        raise UserError("--backend ray needs Ray, an optional extra: pip install 'scoop-workbench[ray]' "
                        "(or use --backend local)") from None
    return ray


def actor_results(worker_class: type, init_args: tuple, jobs: Iterable, workers: int, close: bool = False) -> Iterator:
    """`worker_class(*init_args).run(job)` for every job, on `workers` Ray actors (each built once), yielded as
    they finish. Uses the cluster named by RAY_ADDRESS when set (its nodes must share the output folder),
    else a local instance, shut down after. `close`: call each actor's `close()` once its jobs are done."""
    ray = import_ray()
    queue = list(jobs)
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=None if os.environ.get("RAY_ADDRESS") else workers, include_dashboard=False,
                 log_to_driver=False, configure_logging=False)
    try:
        actor_class = ray.remote(num_cpus=1)(worker_class)
        actors = [actor_class.remote(*init_args) for _ in range(min(workers, len(queue)))]
        pending = {}
        for actor in actors:
            pending[actor.run.remote(queue.pop(0))] = actor
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            actor = pending.pop(ready[0])
            yield ray.get(ready[0])
            if queue:
                pending[actor.run.remote(queue.pop(0))] = actor
        if close:
            for actor in actors:
                ray.get(actor.close.remote())
    finally:
        if started:
            ray.shutdown()
