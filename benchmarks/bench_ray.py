"""Scale-out (issue 33): `compare --backend ray` and `generate --backend ray` on a local Ray instance of 2 worker
processes against `--workers 2` (spawned processes), the whole commands, the same cases, in the same run.

Figures: each command's wall time both ways (the ratio is Ray's overhead on one machine: its start-up and actor
calls), whether the results are the same bit for bit (compare's case files without their wall-clock fields;
generate's episodes), and the per-scoop cost a cluster would divide: a scoop's worker-seconds, from which the
full-grid comparison (107 positions x 3 seeds x 4 policies = 1,284 scoops) on N cores is estimated.

Needs Ray (`pip install 'scoop-workbench[ray]'`); the compare figures need the committed grid LSTM
(docs/results/grid_lstm/models/), the generate ones runs/paper_phase/demos.h5 (`WORKBENCH_BENCH_DEMOS`).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_generate import same_episodes  # benchmarks/ is on the path: `python benchmarks/run.py`

ROOT = Path(__file__).resolve().parents[1]
LSTM = ROOT / "docs/results/grid_lstm/models/lstm_A1-A7r_grid280_phase.safetensors"
DEMOS = Path(os.environ.get("WORKBENCH_BENCH_DEMOS", ROOT / "runs/paper_phase/demos.h5"))
WALL_CLOCK = ("latency_ms", "real_time_factor")  # a case's own timing: differs between any two runs
FULL_GRID_SCOOPS = 107 * 3 * 4


def _cli(*args: str) -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "workbench.cli", *args], check=True, cwd=ROOT,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   env={**os.environ, "OMP_NUM_THREADS": "1", "RAY_ADDRESS": ""})
    return time.perf_counter() - start


def _cases(folder: Path) -> dict:
    out = {}
    for path in sorted((folder / "cases").glob("*.json")):
        row = json.loads(path.read_text())
        out[path.name] = {k: v for k, v in row.items() if k not in WALL_CLOCK}
    return out


def _compare(quick: bool) -> list[dict]:
    if not LSTM.exists():
        return [{"figure": "compare --backend ray", "value": None, "notes": f"skipped: no {LSTM}"}]
    positions = "grid_2_2,grid_7_7" if quick else "grid_2_2,grid_7_7,grid_4_5,xy_0.5_0.05"
    runs = {}
    with tempfile.TemporaryDirectory() as tmp:
        for backend in ("local", "ray"):
            out = Path(tmp) / backend
            runs[backend] = _cli("compare", "--policies", "learned,planner", "--lstm", str(LSTM), "--positions",
                                 positions, "--grid-step", "0", "--seeds", "1", "--workers", "2", "--backend",
                                 backend, "--out", str(out))
        local, ray = _cases(Path(tmp) / "local"), _cases(Path(tmp) / "ray")
        same = local == ray
        scoops = len(local)
        work = sum(row.get("duration", 0.0) for row in local.values())
    per_scoop = 2 * runs["local"] / scoops  # worker-seconds a scoop, start-up included
    return [{"figure": f"compare, {scoops} scoops (learned + planner), Ray (2 actors) vs --workers 2",
             "value": round(runs["ray"], 1), "unit": "s", "baseline": round(runs["local"], 1),
             "ratio": round(runs["local"] / runs["ray"], 3), "goal": "the same results bit for bit", "met": same,
             "notes": f"case files equal (but their wall-clock fields): {same}; {per_scoop:.1f} worker-s a scoop "
                      f"with start-up ({work / scoops:.1f} simulated s); the full-grid comparison's "
                      f"{FULL_GRID_SCOOPS} scoops on 100 cores: ~{FULL_GRID_SCOOPS * per_scoop / 100 / 60:.1f} min "
                      f"of scoops, plus each node's start-up"}]


def _generate(quick: bool) -> list[dict]:
    if not DEMOS.exists():
        return [{"figure": "generate --backend ray", "value": None, "notes": f"skipped: no {DEMOS}"}]
    positions = "grid_3_4" if quick else "grid_3_4,grid_7_7"
    runs = {}
    with tempfile.TemporaryDirectory() as tmp:
        for backend in ("local", "ray"):
            runs[backend] = _cli("generate", "--from", str(DEMOS), "--positions", positions, "--workers", "2",
                                 "--backend", backend, "--no-progress", "--out", str(Path(tmp) / f"{backend}.h5"))
        same = same_episodes(Path(tmp) / "local.h5", Path(tmp) / "ray.h5")
    n = 4 * len(positions.split(","))
    return [{"figure": f"generate, {n} demonstrations, Ray (2 actors) vs --workers 2", "value": round(runs["ray"], 1),
             "unit": "s", "baseline": round(runs["local"], 1), "ratio": round(runs["local"] / runs["ray"], 3),
             "goal": "the same episodes bit for bit", "met": same, "notes": f"episodes equal: {same}"}]


def run(quick: bool) -> list[dict]:
    try:
        import ray  # noqa: F401
    except ImportError:
        return [{"figure": "Ray scale-out", "value": None, "notes": "skipped: Ray is not installed "
                 "(pip install 'scoop-workbench[ray]')"}]
    return _compare(quick) + _generate(quick)
