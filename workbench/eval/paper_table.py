"""Table I of the paper and ours: its cells, how a cell is written, table.md, and the trial rows counted and compared.

A cell is ○ when at least half of its trials succeed (at least 5 grains in the spoon after lift-and-hold),
× otherwise, – where the paper did not test it; ours add the count, the rate and its Wilson 95 % interval.
`workbench.eval.paper.PaperReproduction` runs the trials and writes the table with these.
"""

from __future__ import annotations

from pathlib import Path

from workbench.eval.stats import wilson_interval

COLUMNS = ("A1-A7r_s1", "A1-A7r_s1s4", "A1-A7r_s4", "A1_s1", "A4_s4", "A1A4_s1s4")
ROWS = ("s1", "s4")
# Table I: which (row, column) cells the paper filled in ("-" elsewhere).
TESTED = {("s1", "A1-A7r_s1"), ("s1", "A1-A7r_s1s4"), ("s1", "A1_s1"), ("s1", "A1A4_s1s4"),
          ("s4", "A1-A7r_s1s4"), ("s4", "A1-A7r_s4"), ("s4", "A4_s4"), ("s4", "A1A4_s1s4")}
PAPER_TABLE = {("s1", "A1-A7r_s1"): "○", ("s1", "A1-A7r_s1s4"): "○", ("s1", "A1_s1"): "○",
               ("s1", "A1A4_s1s4"): "×", ("s4", "A1-A7r_s1s4"): "×", ("s4", "A1-A7r_s4"): "×",
               ("s4", "A4_s4"): "○", ("s4", "A1A4_s1s4"): "×"}


def _symbol(success_rate: float) -> str:
    return "○" if success_rate >= 0.5 else "×"


def cell_text(successes: int, trials: int) -> str:
    """``○ 4/5 (80 %, 38-96 %)``: the symbol, the count, the rate and its Wilson 95 % interval."""
    lo, hi = wilson_interval(successes, trials)
    rate = successes / trials
    return f"{_symbol(rate)} {successes}/{trials} ({100 * rate:.0f} %, {100 * lo:.0f}–{100 * hi:.0f} %)"


def format_table(results: dict[tuple[str, str], tuple[int, int] | float], title: str) -> list[str]:
    """Markdown rows of Table I from {(row, column): (successes, trials)}, or a bare symbol per cell from
    {(row, column): 1.0 or 0.0} (the paper's own table, which gives no counts)."""
    lines = [f"| {title} | " + " | ".join(COLUMNS) + " |", "|---|" + "---|" * len(COLUMNS)]
    for row in ROWS:
        cells = []
        for col in COLUMNS:
            value = results.get((row, col))
            if (row, col) not in TESTED:
                cells.append("–")
            elif value is None:
                cells.append("?")
            elif isinstance(value, tuple):
                cells.append(cell_text(*value))
            else:
                cells.append(_symbol(value))
        lines.append(f"| position {row} | " + " | ".join(cells) + " |")
    return lines


ROW_SETS = (("learned", "Learned (DCAE + LSTM-RNN), the paper's method"),
            ("hybrid", "Hybrid (learned, planner fallback when the confidence gate fires)"),
            ("retarget", "Retarget (the demonstrated scoop retargeted to the perceived bowl)"),
            # The retarget policy's name in tables of record made before 2026-12-24.
            ("mixed", "Mixed (the demonstrated scoop retargeted to the perceived bowl)"))


def write_table(counts: dict[str, dict], out: Path, notes: list[str], titles: dict[str, str] | None = None) -> Path:
    """table.md: the paper's Table I, then ours for each policy in ROW_SETS present in ``counts``
    ({policy: {(row, column): (successes, trials)}}); ``titles`` replaces a row set's heading."""
    paper = {k: (1.0 if v == "○" else 0.0) for k, v in PAPER_TABLE.items()}
    lines = ["# Results of scooping using DCAE and LSTM-RNN (Table I, reproduced)", "",
             "Cells: ○ when at least half of the trials succeed (>= 5 grains in the spoon after lifting "
             "5 cm and holding 1 s), × otherwise, – not tested (as in the paper); then successes/trials, the "
             "success rate and its Wilson 95 % interval.", "", "## Paper", "", *format_table(paper, "paper")]
    for policy, title in ROW_SETS:
        title = (titles or {}).get(policy, title)
        if policy in counts:
            lines += ["", f"## {title}", "", *format_table(counts[policy], policy)]
    lines += ["", "## Notes", "", *[f"- {n}" for n in notes], ""]
    out.write_text("\n".join(lines))
    return out


def count_cells(trials: list[dict]) -> dict[str, dict[tuple[str, str], tuple[int, int]]]:
    """{row set: {(row, column): (successes, trials)}} from trial rows."""
    counts: dict[str, dict[tuple[str, str], list[int]]] = {}
    for t in trials:
        cell = counts.setdefault(t["row_set"], {}).setdefault((t["row"], t["column"]), [0, 0])
        cell[0] += int(t["success"])
        cell[1] += 1
    return {k: {cell: (a, b) for cell, (a, b) in v.items()} for k, v in counts.items()}


def failure_notes(trials: list[dict], counts: dict, row_sets: tuple[str, ...] = ("learned",)) -> list[str]:
    """One note per × cell of ``row_sets`` that was tested: what each failed trial measured (bowl/volume, grains,
    peak filtered force, protective stops; a trial row from before the force was recorded gives its grains alone)."""
    notes = []
    for row_set in row_sets:
        for (row, column), (k, n) in sorted(counts.get(row_set, {}).items()):
            if not n or k / n >= 0.5:
                continue
            failed = [t for t in trials if t["row_set"] == row_set and (t["row"], t["column"]) == (row, column)
                      and not t["success"]]
            parts = []
            for t in sorted(failed, key=lambda t: (t["volume"], t["bowl"], t["seed"])):
                force = f", peak {t['peak_force']:.1f} N" if "peak_force" in t else ""
                stops = t.get("protective_stops", 0)
                parts.append(f"{t['bowl']}/{t['volume']} {t['grains']} grains{force}"
                             + (f", {stops} protective stop{'s' if stops > 1 else ''}" if stops else ""))
            low = sum(t["volume"] == "low" for t in failed)
            notes.append(f"why × ({row_set}, {column} at {row}, {k}/{n}), measured: {'; '.join(parts)} "
                         f"({low} of {len(failed)} failures at low volume)")
    return notes


def _trial_key(t: dict) -> tuple:
    return (t["row_set"], t["column"], t["modality"], t["row"], t["seed"])


def trial_differences(reference: list[dict], trials: list[dict]) -> list[str]:
    """What differs between two runs' trial rows (matched by row set, column, modality, row and seed): a
    trial missing from either, or another success or grain count."""
    ref = {_trial_key(t): t for t in reference}
    new = {_trial_key(t): t for t in trials}
    out = [f"{' '.join(map(str, k))}: only in the committed results" for k in sorted(set(ref) - set(new))]
    out += [f"{' '.join(map(str, k))}: not in the committed results" for k in sorted(set(new) - set(ref))]
    for k in sorted(set(ref) & set(new)):
        a, b = ref[k], new[k]
        if (a["success"], a["grains"]) != (b["success"], b["grains"]):
            out.append(f"{' '.join(map(str, k))}: committed {a['grains']} grains "
                       f"({'success' if a['success'] else 'failure'}), now {b['grains']}")
    return out
