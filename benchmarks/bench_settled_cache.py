"""The settled-barley cache (workbench/sim/settled_cache.py, issue 33): what a cell and an env reset cost with
it, and whether the simulation after it is the one without it.

Baselines, measured in the same run: building the cell with the cache off (pour + settle, today's path), and
`gymnasium.make("scoop_workbench/Scoop-v0").reset(seed=...)` with the cache off. The cached figures are hits
(the entries were written by a first pass that is timed as the miss). Bit-identity: the same fixed servo
motion (the spoon driven into the barley and dragged across, 480 steps) after a miss, after a hit, and with
the cache off; the figures say whether every step matched and where the cache-off run first differs.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")

ENV_VAR = "WORKBENCH_SETTLED_CACHE"


def _build_s(config, cache) -> float:
    from workbench.sim.cell import ScoopCell

    start = time.perf_counter()
    cell = ScoopCell(config, settled_cache=cache)
    elapsed = time.perf_counter() - start
    cell.close()
    return elapsed


def _reset_s(seeds, cache: str) -> list[float]:
    import gymnasium

    import workbench  # noqa: F401  (registers the env)

    previous = os.environ.get(ENV_VAR)
    os.environ[ENV_VAR] = cache
    try:
        env = gymnasium.make("scoop_workbench/Scoop-v0")
        times = []
        for s in seeds:
            start = time.perf_counter()
            env.reset(seed=s)
            times.append(time.perf_counter() - start)
        env.close()
    finally:
        if previous is None:
            os.environ.pop(ENV_VAR, None)
        else:
            os.environ[ENV_VAR] = previous
    return times


def _motion(cell, steps: int = 480) -> np.ndarray:
    """Arm states of every step and the grains' poses and velocities at the end, one flat array per step."""
    c, arm = cell.client, cell.slave
    top = cell.grain_positions()[:, 2].max()
    x, y = cell.bowl_xy
    rows = []
    for dx, z in ((-0.03, top + 0.02), (-0.03, top - 0.012), (0.03, top - 0.012)):
        q = c.calculateInverseKinematics(arm.body, arm.tcp_link, [x + dx, y, z], maxNumIterations=200)
        arm.set_target(np.array(q[:6]), max_velocity=0.5)
        for _ in range(steps // 3):
            cell.step(1)
            grains = [(*c.getBasePositionAndOrientation(g)[0], *c.getBaseVelocity(g)[0]) for g in cell.grain_ids]
            rows.append(np.concatenate([arm.get_q(), arm.get_qd(), arm.read_ft(), np.ravel(grains)]))
    return np.array(rows)


def run(quick: bool) -> list[dict]:
    from workbench.sim.cell import CellConfig, ScoopCell

    seeds = [0, 1] if quick else [0, 1, 2, 3, 4]
    figures = []
    with tempfile.TemporaryDirectory() as cache:
        configs = [CellConfig(volume="high", position="s1", seed=s, renderer="tiny") for s in seeds]
        off = [_build_s(c, False) for c in configs]
        miss = [_build_s(c, cache) for c in configs]
        hit = [_build_s(c, cache) for c in configs]
        off_m, miss_m, hit_m = (statistics.median(t) for t in (off, miss, hit))
        size = statistics.median(os.path.getsize(os.path.join(cache, f)) for f in os.listdir(cache))
        figures.append({"figure": "cell construction (yellow, high, s1), settled cache hit", "value": hit_m,
                        "unit": "s", "baseline": off_m, "ratio": off_m / hit_m, "goal": "settling not repeated",
                        "met": hit_m < off_m, "notes": f"median of seeds {seeds}; saved {off_m - hit_m:.2f} s a cell "
                                                       f"(cache off {min(off):.2f}-{max(off):.2f} s); an entry "
                                                       f"{size / 1e6:.2f} MB"})
        figures.append({"figure": "cell construction, settled cache miss (settle + write + restore)", "value": miss_m,
                        "unit": "s", "baseline": off_m, "ratio": off_m / miss_m, "goal": "close to the cache off",
                        "met": miss_m < 1.5 * off_m})
        reset_seeds = [10 + s for s in seeds]
        reset_off = _reset_s(reset_seeds, "off")[1:]
        _reset_s(reset_seeds, cache)  # fills the entries
        reset_hit = _reset_s(reset_seeds, cache)[1:]
        r_off, r_hit = statistics.median(reset_off), statistics.median(reset_hit)
        figures.append({"figure": "Scoop-v0 reset after the first, settled cache hit", "value": r_hit, "unit": "s",
                        "baseline": r_off, "ratio": r_off / r_hit, "goal": "<= 1 s (issue 33)", "met": r_hit <= 1.0,
                        "notes": "default env (yellow, high, s1), median over seeds; baseline: the cache off"})

        config = CellConfig(volume="low", position="s1", seed=1, renderer="tiny")
        with tempfile.TemporaryDirectory() as fresh_cache:
            with ScoopCell(config, settled_cache=fresh_cache) as cell:
                after_miss = _motion(cell)
            with ScoopCell(config, settled_cache=fresh_cache) as cell:
                after_hit = _motion(cell)
        with ScoopCell(config, settled_cache=False) as cell:
            cache_off = _motion(cell)
        same = bool(np.array_equal(after_miss, after_hit))
        differ = np.flatnonzero((cache_off != after_hit).any(axis=1))
        first = int(differ[0]) if len(differ) else len(cache_off)
        figures.append({"figure": "fixed spoon motion after a cache hit, steps bit-identical to the miss",
                        "value": len(after_hit) if same else 0, "unit": "steps", "goal": f"all {len(after_hit)}",
                        "met": same})
        grain_gap = float(np.abs(cache_off[first:, 18::6] - after_hit[first:, 18::6]).max()) if len(differ) else 0.0
        figures.append({"figure": "the same motion with the cache off: steps bit-identical to the cached run",
                        "value": first, "unit": "steps", "goal": f"all {len(cache_off)} (why not: settled_cache.py)",
                        "met": first == len(cache_off),
                        "notes": f"largest grain x difference after that {grain_gap:.3g} m; the cache is off by "
                                 "default"})
    return figures
