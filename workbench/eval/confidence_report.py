"""The files of `workbench eval confidence`: confidence.json (atomic), confidence.md and roc.png."""

from __future__ import annotations

from pathlib import Path

from workbench.resume import write_report


def write_json_atomic(path: Path, data: dict) -> None:
    """`data` as JSON at `path`, whole or not at all (`workbench.resume.write_report`)."""
    write_report(path, data)


def _fmt(value, spec: str) -> str:
    return "–" if value is None else format(value, spec)


def markdown_table(report: dict) -> str:
    """confidence.md: one row per signal (the rule last)."""
    t = report["totals"]
    lines = ["# Confidence signals against learned failures", "",
             f"{t['runs']} learned runs ({t['failed']} failed, {t['succeeded']} succeeded) at "
             f"{len(report['positions'])} positions x {report['trials']} trial(s). A signal's value for a run: its "
             f"maximum over the first {report['window_s']:g} s; AUROC: how well it ranks failed runs above "
             "successful ones (0.5: chance). Crossings: runs where it passed its threshold in that window. Lead "
             "time: the miss moment minus the first crossing, over failed runs that crossed (positive: warned "
             f"before the spoon missed the bowl); the miss: the cup down on the rim or beside the bowl "
             f"({t['misses']['rim']} runs), else a failed run's lowest point ({t['misses']['lowest']}).", "",
             "| signal | kind | AUROC | threshold | crossings failed / succeeded | median lead time s (runs) |",
             "|---|---|---|---|---|---|"]
    for s in report["signals"]:
        lead = s["lead_time_s"]
        crossings = (f"{s['crossings_failed']} of {s['failed_runs']} / "
                     f"{s['crossings_succeeded']} of {s['succeeded_runs']}")
        lines.append(f"| {s['name']} | {s['kind']} | {_fmt(s['auroc'], '.2f')} | {_fmt(s['threshold'], '.4g')} | "
                     f"{crossings} | {_fmt(lead['median'], '+.1f')} ({lead['count']}) |")
    return "\n".join(lines) + "\n"


def write_roc_figure(report: dict, path) -> None:
    """roc.png: one ROC curve per signal, the rule dashed, the AUROC in the legend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 4.6), layout="constrained")
    ax.plot([0, 1], [0, 1], color="grey", linestyle=":", linewidth=1, label="chance")
    for s in report["signals"]:
        if s["roc"] is not None:
            ax.plot(s["roc"]["fpr"], s["roc"]["tpr"], linestyle="--" if s["kind"] == "rule" else "-",
                    label=f"{s['name']}{' (rule)' if s['kind'] == 'rule' else ''}: "
                                               f"AUROC {s['auroc']:.2f}")
    t = report["totals"]
    ax.set_title(f"Predicting a failed learned scoop\n({t['failed']} failed / {t['succeeded']} succeeded, "
                 f"max over the first {report['window_s']:g} s)", fontsize=10)
    ax.set_xlabel("false-positive rate (successful runs flagged)")
    ax.set_ylabel("true-positive rate (failed runs flagged)")
    ax.set_xlim(-0.02, 1.02)  # curves along the frame stay visible
    ax.set_ylim(-0.02, 1.02)
    ax.legend(loc="lower right", fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)
