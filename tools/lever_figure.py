"""The closed-loop levers' screening as a picture: success with its Wilson interval, one bar per screened LSTM.

    python tools/lever_figure.py    # docs/results/execution/levers/*/results.json -> levers.png there

The figures are the committed comparisons' own cases (docs/results/execution/levers/README.md names each folder's
training flags); nothing is typed here but the labels.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from workbench.eval.stats import wilson_interval  # noqa: E402

LEVERS = ROOT / "docs" / "results" / "execution" / "levers"
# folder -> label, in the order of docs/learners.md's table
LABELS = {
    "inc": "increments", "incph": "increments + clock", "ph": "clock", "ph_s1": "clock (training seed 1)",
    "phf": "clock + force in/out", "phfo": "clock + force predicted", "incphfo": "increments + clock + force pred.",
    "demo_ph": "demo data: clock", "demo_incph": "demo data: increments + clock",
    "demo_incphfo": "demo data: incr. + clock + force pred.", "demo_phfo": "demo data: clock + force predicted",
    "demo_phfo20": "demo data: clock + force pred. (seeds 200000+)",
    "ch5": "action chunks of 5", "phch5": "clock + action chunks of 5",
    "ss5": "scheduled sampling 0.5", "phss5": "clock + scheduled sampling 0.5",
    "demo_new_phfo": "demo data (a6ed382): clock + force pred.",
    "demo_phfoss": "demo data (a6ed382): clock + force pred. + sched. sampling",
}


def main() -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = []
    for name, label in LABELS.items():
        cases = json.loads((LEVERS / name / "results.json").read_text())["cases"]
        k, n = sum(bool(c["success"]) for c in cases), len(cases)
        lo, hi = wilson_interval(k, n)
        rows.append((f"{label} ({k}/{n})", k / n, lo, hi))
    fig, ax = plt.subplots(figsize=(9, 0.42 * len(rows) + 1.2))
    y = range(len(rows))[::-1]
    rates = [r[1] for r in rows]
    ax.barh(list(y), rates, color=["#3a7" if r >= 0.9 else "#c84" for r in rates])
    ax.errorbar(rates, list(y), xerr=[[r[1] - r[2] for r in rows], [r[3] - r[1] for r in rows]], fmt="none",
                ecolor="k", capsize=3)
    ax.set_yticks(list(y), [r[0] for r in rows])
    ax.set_xlim(0, 1)
    ax.axvline(0.9, color="grey", ls=":", lw=1)
    ax.set_xlabel("learned success, Wilson 95 % (screening seeds)")
    ax.set_title("LSTM levers, bilateral executor\n(paper-scale data at s1/s4; demo data at s1)", fontsize=10)
    fig.tight_layout()
    out = LEVERS / "levers.png"
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
