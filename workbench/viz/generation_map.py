"""The picture of a `workbench generate` report: where demonstrations were kept and rejected.

One panel over the 10x10 grid: each attempted cell coloured by the share of its attempts that were kept, with
"kept/attempted" written in it; cells never attempted (held out, or not asked for) stay grey; free placements
(``xy_X_Y``) are squares on the same scale and the named positions (s1..s7, where the recorded sources usually
are) open circles. The title gives the totals and the rejections by reason."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np

from workbench.sim.layout import GRID_SIZE, GRID_X, GRID_Y, NAMED_POSITIONS, grid_cell_xy, parse_grid_name, position_xy

UNTESTED = "0.92"


def _counts(attempts: dict[str, dict]) -> dict[str, list[int]]:
    """{position: [kept, attempted]}."""
    out: dict[str, list[int]] = defaultdict(lambda: [0, 0])
    for a in attempts.values():
        out[a["position"]][0] += a["status"] == "kept"
        out[a["position"]][1] += 1
    return out


def generation_figure(report: dict):
    """The figure for a generate report (its ``attempts``); None when nothing was attempted."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    counts = _counts(report.get("attempts", {}))
    if not counts:
        return None
    cmap = plt.get_cmap("RdYlGn")
    fig, ax = plt.subplots(figsize=(6.2, 5.6), layout="constrained")
    grid = np.full((GRID_SIZE, GRID_SIZE), np.nan)
    for position, (kept, tried) in counts.items():
        cell = parse_grid_name(position)
        if cell is not None and cell[2] == GRID_SIZE:
            i, j, _ = cell
            grid[i, j] = kept / tried
            x, y = grid_cell_xy(i, j)
            ax.annotate(f"{kept}/{tried}", (x, y), ha="center", va="center", fontsize=6)
        else:
            x, y = position_xy(position)
            ax.scatter([x], [y], s=70, marker="s", color=cmap(kept / tried), edgecolors="black", linewidths=0.8)
            ax.annotate(f"{kept}/{tried}", (x, y), textcoords="offset points", xytext=(5, 4), fontsize=6)
    im = ax.imshow(grid.T, origin="lower", vmin=0, vmax=1, cmap=cmap,
                   extent=(*GRID_X, *GRID_Y))  # the cells' outer edges
    for name, (x, y) in NAMED_POSITIONS.items():
        ax.scatter([x], [y], s=40, facecolors="none", edgecolors="black", linewidths=0.8)
        ax.annotate(name, (x, y), textcoords="offset points", xytext=(-12, -10), fontsize=7)
    ax.set_facecolor(UNTESTED)
    ax.set_xlabel("bowl x (m)")
    ax.set_ylabel("bowl y (m)")
    rejected = ", ".join(f"{reason} {n}" for reason, n in report.get("rejected", {}).items()) or "none"
    kept = sum(k for k, _ in counts.values())
    tried = sum(t for _, t in counts.values())
    ax.set_title(f"generated demonstrations: kept {kept} of {tried}\nrejected: {rejected}", fontsize=9)
    fig.colorbar(im, ax=ax, shrink=0.8).set_label("share of the position's attempts kept")
    legend = [Patch(facecolor=UNTESTED, edgecolor="0.6", label="grey cell: not attempted (held out or not asked)"),
              Line2D([], [], marker="o", ls="", ms=7, mfc="none", mec="black", label="named position s1..s7")]
    if any(parse_grid_name(p) is None or parse_grid_name(p)[2] != GRID_SIZE for p in counts):
        legend.append(Line2D([], [], marker="s", ls="", ms=8, mfc=cmap(0.9), mec="black",
                             label="other position (xy_X_Y, s1..s7, another grid)"))
    fig.legend(handles=legend, loc="outside lower center", ncol=2, fontsize=7, frameon=False)
    return fig


def write_generation_map(report: dict, path: Path | str) -> bool:
    """`generation_figure(report)` written to `path`; False (no file) when nothing was attempted."""
    import matplotlib.pyplot as plt

    fig = generation_figure(report)
    if fig is None:
        return False
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return True
