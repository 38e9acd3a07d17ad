"""One settle for every policy of a cell (issue 33): `run_cases` settles a position and seed's cell once and forks
each policy's scoop from it (`workbench.eval.evaluation.run_case_group`), against a cell built and settled for
every scoop (`share_cells=False`, `compare --cell-per-case`), on the same cases in one process, as one of
run_cases' workers.

Cases: the four policies of the full-grid comparison at every fourth grid cell in each direction (9 cells; 2 with
`--quick`), seed trial 0 (so the bowls and volumes take their turns as in the comparison); each cell's cases run both
ways in turn, the order alternating, after one warm-up cell that is not counted. Figures: the scoops' wall time both
ways, whether the rows are the same bit for bit (but their wall-clock fields), and the full-grid comparison's time
at this ratio from its record (78.5 min, docs/results/compare/grid/provenance.json).
Needs the committed grid LSTM (docs/results/grid_lstm/models/).
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

from bench_ray import WALL_CLOCK  # benchmarks/ is on the path: `python benchmarks/run.py`

ROOT = Path(__file__).resolve().parents[1]
LSTM = ROOT / "docs/results/grid_lstm/models/lstm_A1-A7r_grid280_phase.safetensors"
GRID_RECORD = ROOT / "docs/results/compare/grid/provenance.json"
POLICIES = ["learned", "planner", "hybrid", "retarget"]


def _rows(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in row.items() if k not in WALL_CLOCK} for row in rows]


def run(quick: bool) -> list[dict]:
    from workbench.eval import evaluation
    from workbench.eval.evaluation import can_share_cells, grid_positions, make_cases, run_case, run_case_group
    from workbench.execution.loop import LoopConfig

    if not LSTM.exists() or not can_share_cells():
        why = f"no {LSTM}" if not LSTM.exists() else "cells are forked on Linux only"
        return [{"figure": "one settle for every policy of a cell", "value": None, "notes": f"skipped: {why}"}]
    # As one worker of `run_cases`: its settings and policy cache once, then the cases of each cell.
    evaluation._init_worker(None, str(LSTM), LoopConfig(), evaluation.DEFAULT_HORIZON_S)
    positions = ["grid_5_5", *(grid_positions(4)[:2] if quick else grid_positions(4))]  # the first: warm-up
    seconds = {True: 0.0, False: 0.0}
    same, scoops = True, 0
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "cases").mkdir()
        for k, position in enumerate(positions):
            cases = make_cases(POLICIES, [position], 1, base_seed=k)
            got = {}
            for shared in ((True, False) if k % 2 else (False, True)):
                start = time.perf_counter()
                rows = (run_case_group(cases, tmp, [None] * len(cases)) if shared
                        else [run_case(case, tmp) for case in cases])
                if k:
                    seconds[shared] += time.perf_counter() - start
                got[shared] = _rows(rows)
            if k:
                same, scoops = same and got[True] == got[False], scoops + len(cases)
    ratio = seconds[False] / seconds[True]
    record = json.loads(GRID_RECORD.read_text())["sessions"][-1]["seconds"] / 60
    return [{"figure": f"{scoops} scoops ({len(POLICIES)} policies x {len(positions) - 1} grid cells), one settle a "
                       f"cell forked to its policies vs a cell a scoop", "value": round(seconds[True], 1), "unit": "s",
             "baseline": round(seconds[False], 1), "ratio": round(ratio, 3),
             "goal": "the same rows bit for bit, faster", "met": same and ratio > 1,
             "notes": f"rows equal (but their wall-clock fields): {same}; 1 process, as one worker; the full-grid "
                      f"comparison ({record:.1f} min on record) at this ratio: ~{record / ratio:.1f} min"}]
