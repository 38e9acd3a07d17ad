"""The comparison's heatmaps: success rate (`heatmap.png`) or grains per scoop (`grains_heatmap.png`) over the
10x10 grid and at the named positions, one panel per policy (a gated policy's name carries its gate:
`hybrid`, `hybrid-placement`, `hybrid-both`)."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np

from workbench.sim.layout import GRID_SIZE, NAMED_POSITIONS, grid_cell_xy, position_xy

PANELS_PER_ROW = 3
UNTESTED = "0.92"  # a grid cell that was not run stays this grey, not a colour of the scale


def _title(policy: str) -> str:
    from workbench.execution.gate import split_policy

    base, gate = split_policy(policy)
    return f"{base} ({gate} gate)" if gate else policy


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # files only: no window, whatever the display
    import matplotlib.pyplot as plt

    return plt


def write_heatmap(rows: list[dict], path: Path, metric: str = "success") -> bool:
    """`heatmap_figure(rows, metric)` written to `path`; False (no file) when there are no rows."""
    plt = _pyplot()
    fig = heatmap_figure(rows, metric)
    if fig is None:
        return False
    fig.savefig(path, dpi=110, bbox_inches="tight")  # the colour bar's label is wider than the figure
    plt.close(fig)
    return True


def heatmap_figure(rows: list[dict], metric: str = "success"):
    """Success rate (`metric` "success") or mean grains per scoop, failures' grains included ("grains"), over
    the 10x10 grid (and the named positions as markers), one panel per policy, in name order, up to
    `PANELS_PER_ROW` a row (None when there are no rows).

    Every mark is explained on the figure: a legend for the named positions' circles (success: filled green
    for success in at least half the trials, red for less; grains: filled in the cell colour scale, the value
    written beside the name; hollow: not run) and for the grey grid cells (not run), and a labelled colour
    bar; free placements (``xy_X_Y``) are squares coloured on the cells' scale. Another grid's cells are in the
    report only."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    if metric not in ("success", "grains"):
        raise ValueError(f"metric must be success or grains, not {metric!r}")
    plt = _pyplot()
    policies = sorted({r["policy"] for r in rows})
    if not policies:
        return None
    vmax = max(1.0, max(float(r["grains"]) for r in rows)) if metric == "grains" else 1.0
    cmap = plt.get_cmap("RdYlGn" if metric == "success" else "viridis")
    ncols = min(PANELS_PER_ROW, len(policies))
    nrows = -(-len(policies) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.8 * ncols, 4 * nrows + 0.6), squeeze=False,
                             layout="constrained")
    x0, y0 = grid_cell_xy(0, 0)
    x1, y1 = grid_cell_xy(GRID_SIZE - 1, GRID_SIZE - 1)
    half = (x1 - x0) / (GRID_SIZE - 1) / 2
    for ax, policy in zip(axes.ravel(), policies, strict=False):
        mine = [r for r in rows if r["policy"] == policy]
        grid = np.full((GRID_SIZE, GRID_SIZE), np.nan)
        counts = defaultdict(list)
        for r in mine:
            if r["position"].startswith("grid_"):
                counts[r["position"]].append(float(r[metric]))
        for pos, values in counts.items():
            _, i, j = pos.split("_")
            grid[int(i), int(j)] = np.mean(values)
        im = ax.imshow(grid.T, origin="lower", vmin=0, vmax=vmax, cmap=cmap,
                       extent=(x0 - half, x1 + half, y0 - half, y1 + half))
        for name, (x, y) in NAMED_POSITIONS.items():
            values = [float(r[metric]) for r in mine if r["position"] == name]
            if not values:
                color = "none"
            elif metric == "success":
                color = "green" if np.mean(values) >= 0.5 else "red"
            else:
                color = cmap(np.mean(values) / vmax)
            ax.scatter([x], [y], s=90, color=color, edgecolors="black")
            # On the grains scale a circle's fill can match the cells under it: its value is written beside it.
            label = f"{name}: {np.mean(values):.0f}" if metric == "grains" and values else name
            ax.annotate(label, (x, y), textcoords="offset points", xytext=(6, 4), fontsize=8)
        for (x, y), values in _placements(mine, metric).items():  # free placements (xy_X_Y): squares
            color = cmap(np.mean(values) / vmax)
            ax.scatter([x], [y], s=60, marker="s", color=color, edgecolors="black", linewidths=0.8)
        ax.set_facecolor(UNTESTED)
        wins = sum(bool(r["success"]) for r in mine)
        ax.set_title(f"{_title(policy)}: {wins}/{len(mine)} succeeded" if metric == "success" else
                     f"{_title(policy)}: {np.mean([r['grains'] for r in mine]):.1f} grains a scoop", fontsize=10)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    for ax in axes.ravel()[len(policies):]:
        ax.set_visible(False)
    cbar = fig.colorbar(im, ax=axes.ravel().tolist(), shrink=0.8)
    if metric == "success":
        cbar.set_label("grid cell: share of its runs that succeeded")
        marks = (("green", "named position: success in >= half its runs"), ("red", "named position: success in < half"),
                 ("none", "named position: not run"))
    else:
        cbar.set_label("grains in the spoon per scoop, mean over the cell's runs (failures included)")
        marks = ((cmap(0.6), "named position: its mean, on the same scale and written beside it"),
                 ("none", "named position: not run"))
    legend = [Line2D([], [], marker="o", ls="", ms=9, mfc=c, mec="black", label=label) for c, label in marks]
    if any(r["position"].startswith("xy_") for r in rows):
        legend.append(Line2D([], [], marker="s", ls="", ms=8, mfc=cmap(0.9), mec="black",
                             label="free placement (xy_X_Y): its mean, on the cells' scale"))
    legend.append(Patch(facecolor=UNTESTED, edgecolor="0.6", label="grey grid cell: not run"))
    fig.legend(handles=legend, loc="outside lower center", ncol=2, fontsize=8, frameon=False)
    return fig


def _placements(rows: list[dict], metric: str) -> dict[tuple[float, float], list[float]]:
    """{(x, y): the metric's values} of the rows at free placements (``xy_X_Y``)."""
    out: dict[tuple[float, float], list[float]] = defaultdict(list)
    for r in rows:
        if r["position"].startswith("xy_"):
            out[position_xy(r["position"])].append(float(r[metric]))
    return out
