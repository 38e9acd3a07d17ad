"""Draw the grid LSTM's held-out and validation positions (issue 30), reproducibly from seeds.

    python tools/draw_held_out.py --out DIR        # writes held_out_cells.txt, held_out_xy.txt, validation_xy.txt

- held-out grid cells: ``--cells`` (30) of the 10x10 grid's 100, drawn without replacement by
  ``numpy.random.default_rng(30)``: no demonstration is generated there (`workbench generate --exclude`);
- held-out placements: ``--placements`` (5) free bowl positions ``xy_X_Y`` (mm resolution) uniform over the grid's
  extent less 1 cm, each at least 6 mm from every 10x10 and 4x4 cell centre and from s1..s7 (so it is on no grid
  and no named position), by ``default_rng(31)``;
- validation placements: ``--validation`` (16) positions the same way by ``default_rng(32)``, each at least 1 cm
  from every held-out cell and placement: the gate is chosen there (`workbench eval gate --positions`), never on
  a position it is judged at.

Each file is one comma-separated line, ready for ``--exclude $(cat FILE)`` or ``--positions``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from workbench.sim.layout import GRID_SIZE, NAMED_POSITIONS, grid_cell_name, grid_cell_xy, position_xy  # noqa: E402


def held_out_cells(count: int, seed: int = 30) -> list[str]:
    picks = sorted(int(k) for k in np.random.default_rng(seed).choice(GRID_SIZE * GRID_SIZE, count, replace=False))
    return [grid_cell_name(k // GRID_SIZE, k % GRID_SIZE) for k in picks]


def placements(count: int, seed: int, avoid: np.ndarray, distance: float) -> list[str]:
    rng, out = np.random.default_rng(seed), []
    while len(out) < count:
        x, y = round(rng.uniform(0.41, 0.59), 3), round(rng.uniform(-0.09, 0.09), 3)
        if np.min(np.hypot(avoid[:, 0] - x, avoid[:, 1] - y)) >= distance:
            out.append(f"xy_{x}_{y}")
    return out


def _xy(names: list[str]) -> np.ndarray:
    return np.array([position_xy(n) for n in names])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--cells", type=int, default=30)
    parser.add_argument("--placements", type=int, default=5)
    parser.add_argument("--validation", type=int, default=16)
    args = parser.parse_args()
    cells = held_out_cells(args.cells)
    centres = np.array([grid_cell_xy(i, j) for i in range(GRID_SIZE) for j in range(GRID_SIZE)]
                       + [grid_cell_xy(i, j, 4) for i in range(4) for j in range(4)] + list(NAMED_POSITIONS.values()))
    held_xy = placements(args.placements, 31, centres, 0.006)
    validation = placements(args.validation, 32, _xy(cells + held_xy), 0.01)
    args.out.mkdir(parents=True, exist_ok=True)
    for name, items in (("held_out_cells", cells), ("held_out_xy", held_xy), ("validation_xy", validation)):
        (args.out / f"{name}.txt").write_text(",".join(items) + "\n")
        print(f"{name}: {','.join(items)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
