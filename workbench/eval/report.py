"""The comparison's figures and files: summary, report.md, results.json (the heatmap: `workbench.eval.heatmap`).

Per policy and position (and over all positions, "all"):

- success rate with its Wilson 95 % interval (`workbench.eval.stats.wilson_interval`): with 2-20 runs a
  cell, a rate alone says little; the interval says how little;
- grains per scoop: the mean over every run (a failure counts its grains, often 0) and, over the
  successful scoops only, the median and the interquartile range (the spread of what a success scoops);
- learned share (prediction ticks under the learned policy), duration;
- fallbacks: hand-overs to the planner, by reason (`fallback_reasons`: placement, confidence: SIGNAL,
  force, protective stop, other) and the planner's failures to plan;
- peak force (N, the largest over the runs) and protective stops (their total).

Per policy over all positions (`mixing_goals`, `failures`): reach (success against the planner's on the
same cases, and the cases won and lost against it), yield (grains per successful scoop against the learned
policy's at its demonstrated positions), and where it fails (the cells, by cause and by bowl/volume).
"""

from __future__ import annotations

import json
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

from workbench.eval.eval_info import eval_info, write_eval_info
from workbench.eval.heatmap import write_heatmap
from workbench.eval.stats import wilson_interval

REASON_LABELS = {"placement": "placement", "force": "force", "protective_stop": "protective stop",
                 "payload": "empty spoon", "planner_failure": "planner failure", "risk": "risk"}


def switch_reason(switch: dict) -> str:
    """A switch's reason for the report: "placement", "confidence: novelty", "force", "protective stop",
    "empty spoon" (the payload check), "planner failure", "hand back", or "other" (a policy that does not
    classify its switches)."""
    kind = switch.get("kind") or ""
    if kind == "confidence":
        return f"confidence: {switch.get('signal') or '?'}"
    if kind == "hand_back":
        return "hand back"
    return REASON_LABELS.get(kind, "other")


def planner_failed(row: dict) -> bool:
    """Whether the run's planner found no plan (the planner policy's own, or the hybrid's after a hand-over)."""
    return bool(row.get("planner_failure")) or any(s["to_policy"] == "none" for s in row.get("switches", []))


def fallback_reasons(rows: list[dict]) -> dict[str, int]:
    """Hand-overs to the planner by reason (`switch_reason`) over `rows`, and "planner failure": the runs
    whose planner found no plan (the planner policy's own, or the hybrid's after a hand-over)."""
    counts: Counter = Counter()
    for r in rows:
        counts.update(switch_reason(s) for s in r.get("switches", []) if s["to_policy"] == "planner")
        if planner_failed(r):
            counts["planner failure"] += 1
    return dict(sorted(counts.items()))


def failure_cause(row: dict) -> str:
    """Why a failed run failed, for "where each policy fails": "planner failure" (no plan), "protective stop"
    (the scoop pressed past the force limit), "missed" (no grain in the spoon) or "too few grains" (1-4)."""
    if planner_failed(row):
        return "planner failure"
    if row.get("protective_stops", 0):
        return "protective stop"
    return "missed" if row["grains"] == 0 else "too few grains"


def _scene(row: dict) -> str:
    """"yellow/high": the run's bowl and volume ("?" for a row that does not record them)."""
    return f"{row.get('bowl', '?')}/{row.get('volume', '?')}"


def failures(rows: list[dict]) -> dict[str, dict]:
    """{policy: {"causes": {cause: n}, "by_scene": {"bowl/volume": failed / runs}, "cells": [position, ...]}}:
    where and why each policy fails (`failure_cause`); cells in `sort_key` order, each once."""
    out: dict[str, dict] = {}
    for policy in sorted({r["policy"] for r in rows}):
        mine = [r for r in rows if r["policy"] == policy]
        failed = [r for r in mine if not r["success"]]
        scenes = sorted({_scene(r) for r in mine})
        out[policy] = {
            "causes": dict(sorted(Counter(failure_cause(r) for r in failed).items())),
            "by_scene": {sc: [sum(1 for r in failed if _scene(r) == sc), sum(1 for r in mine if _scene(r) == sc)]
                         for sc in scenes},
            "cells": sorted({r["position"] for r in failed}, key=sort_key),
        }
    return out


DEMONSTRATED_WITHIN_M = 0.001  # a compared bowl this close to a demonstrated position counts as "at" it


MIN_YIELD_SUCCESSES = 5  # learned successes at demonstrated positions the yield ratio needs


def mixing_goals(rows: list[dict], demonstrated_xy: list[tuple[float, float]] | None) -> dict[str, dict]:
    """Each policy against the two halves a mix should keep: the planner's reach (its success rate over the
    same cases, and the cases one won and the other lost) and the learned policy's yield (grains per
    successful scoop against the learned policy's at its demonstrated positions, `DEMONSTRATED_WITHIN_M`).

    {policy: {"success_rate", "planner_success_rate", "won_vs_planner", "lost_vs_planner",
    "grains_per_success", "learned_grains_at_demonstrated", "grains_ratio"}}; a figure that cannot be
    computed (no planner rows, fewer than `MIN_YIELD_SUCCESSES` learned successes at a demonstrated position) is
    None.
    """
    by_case = {(r["policy"], r["position"], r["trial"]): r for r in rows}
    near = [r for r in rows if r["policy"] == "learned" and r["success"] and demonstrated_xy and r.get("bowl_xy")
            and min(np.hypot(r["bowl_xy"][0] - x, r["bowl_xy"][1] - y) for x, y in demonstrated_xy)
            <= DEMONSTRATED_WITHIN_M]
    # A yield over fewer learned successes than this is no yardstick (one scoop's grains): no ratio then.
    learned_yield = float(np.mean([r["grains"] for r in near])) if len(near) >= MIN_YIELD_SUCCESSES else None
    out = {}
    for policy in sorted({r["policy"] for r in rows}):
        mine = [r for r in rows if r["policy"] == policy]
        paired = [(r, by_case.get(("planner", r["position"], r["trial"]))) for r in mine]
        paired = [(r, q) for r, q in paired if q is not None]
        won = [r for r in mine if r["success"]]
        per_success = float(np.mean([r["grains"] for r in won])) if won else None
        out[policy] = {
            "success_rate": sum(r["success"] for r in mine) / len(mine),
            "planner_success_rate": (sum(q["success"] for _, q in paired) / len(paired)) if paired else None,
            "won_vs_planner": sum(1 for r, q in paired if r["success"] and not q["success"]),
            "lost_vs_planner": sum(1 for r, q in paired if q["success"] and not r["success"]),
            "grains_per_success": per_success,
            "learned_grains_at_demonstrated": learned_yield,
            "learned_successes_at_demonstrated": len(near),
            "grains_ratio": (per_success / learned_yield) if per_success is not None and learned_yield else None,
        }
    return out


def _figures(rs: list[dict]) -> dict:
    ok = [bool(r["success"]) for r in rs]
    k, n = sum(ok), len(rs)
    won = np.array([r["grains"] for r in rs if r["success"]], dtype=float)
    return {
        "trials": n, "successes": k, "success_rate": k / n, "success_ci95": list(wilson_interval(k, n)),
        "grains": float(np.mean([r["grains"] for r in rs])),  # every run, failures included
        "grains_success_median": float(np.median(won)) if won.size else None,
        "grains_success_iqr": [float(v) for v in np.percentile(won, [25, 75])] if won.size else None,
        "duration": float(np.mean([r["duration"] for r in rs])),
        "learned_share": float(np.mean([r["learned_share"] for r in rs])),
        "fallbacks": int(sum(r["fallbacks"] for r in rs)),
        "fallback_reasons": fallback_reasons(rs),
        # rows written before the protective stop existed have no force figures
        "peak_force": float(max(r.get("peak_force", 0.0) for r in rs)),
        "protective_stops": int(sum(r.get("protective_stops", 0) for r in rs)),
    }


def summarize(rows: list[dict]) -> dict:
    """{policy: {position: figures}} plus an "all" entry per policy (the figures: this module's docstring)."""
    groups: dict = defaultdict(lambda: defaultdict(list))
    for r in rows:
        groups[r["policy"]][r["position"]].append(r)
        groups[r["policy"]]["all"].append(r)
    return {policy: {pos: _figures(rs) for pos, rs in by_pos.items()} for policy, by_pos in groups.items()}


def sort_key(position: str):
    """Named positions, then the 10x10 grid's cells by (i, j), then other positions by name, then "all"."""
    if position == "all":
        return (3, 0, 0, "")
    if position.startswith("grid_"):
        _, i, j = position.split("_")
        return (1, int(i), int(j), "")
    if position[1:].isdigit():
        return (0, int(position[1:]), 0, "")
    return (2, 0, 0, position)


def _grains(s: dict) -> str:
    if s["grains_success_median"] is None:
        return f"{s['grains']:.1f} / –"
    q1, q3 = s["grains_success_iqr"]
    return f"{s['grains']:.1f} / {s['grains_success_median']:g} [{q1:g}–{q3:g}]"


def _reasons(s: dict) -> str:
    return ", ".join(f"{reason} {n}" for reason, n in s["fallback_reasons"].items()) or "–"


def _row(policy: str, pos: str, s: dict) -> str:
    lo, hi = s["success_ci95"]
    name = f"**{pos}**" if pos == "all" else pos
    return (f"| {policy} | {name} | {s['trials']} | {s['successes']}/{s['trials']} = "
            f"{100 * s['success_rate']:.0f} % | {100 * lo:.0f}–{100 * hi:.0f} % | {_grains(s)} | {s['duration']:.1f} "
            f"| {100 * s['learned_share']:.0f} % | {_reasons(s)} | {s['peak_force']:.0f} / {s['protective_stops']} |")


HEADER = ["| policy | position | runs | success | Wilson 95 % | grains: mean (all) / median [IQR] (successes) "
          "| duration s | learned share | fallbacks by reason | peak force N / protective stops |",
          "|---|---|---|---|---|---|---|---|---|---|"]


def _pct_or_dash(x: float | None) -> str:
    return "–" if x is None else f"{100 * x:.0f} %"


def _num_or_dash(x: float | None) -> str:
    return "–" if x is None else f"{x:.1f}"


def _goal_lines(goals: dict[str, dict]) -> list[str]:
    g = next(iter(goals.values()), {})
    n = g.get("learned_successes_at_demonstrated", 0)
    yield_note = (f"{g['learned_grains_at_demonstrated']:.1f} grains, over the learned policy's {n} successful scoops "
                  f"at its demonstrated positions" if g.get("learned_grains_at_demonstrated")
                  else f"the learned policy succeeded {n} time{'' if n == 1 else 's'} at its demonstrated positions, "
                       f"fewer than the {MIN_YIELD_SUCCESSES} a yield ratio needs")
    lines = ["## Reach and yield", "",
             "Each policy against the planner on the same cases (reach) and its grains per successful scoop against "
             f"the learned policy's at its demonstrated positions (yield: {yield_note}).", "",
             "| policy | success | planner's, same cases | won / lost vs planner | grains per successful scoop "
             "| of the learned yield |", "|---|---|---|---|---|---|"]
    for policy, g in goals.items():
        lines.append(f"| {policy} | {_pct_or_dash(g['success_rate'])} | {_pct_or_dash(g['planner_success_rate'])} | "
                     f"{g['won_vs_planner']} / {g['lost_vs_planner']} | {_num_or_dash(g['grains_per_success'])} | "
                     f"{_pct_or_dash(g['grains_ratio'])} |")
    return lines


def _failure_lines(failed: dict[str, dict], max_cells: int = 30) -> list[str]:
    lines = ["## Where each policy fails", "",
             "Causes: planner failure (no plan), protective stop (pressed past the force limit), missed (no grain "
             "in the spoon), too few grains (1-4); failed / runs per bowl and volume; the cells with a failure.", ""]
    for policy, f in failed.items():
        causes = ", ".join(f"{c} {n}" for c, n in f["causes"].items()) or "none"
        scenes = ", ".join(f"{sc} {k}/{n}" for sc, (k, n) in f["by_scene"].items())
        cells = ", ".join(f["cells"][:max_cells]) + (f", … ({len(f['cells'])} cells)" if len(f["cells"]) > max_cells
                                                     else "")
        lines.append(f"- **{policy}**: {causes}; by scene {scenes}" + (f"; at {cells}" if cells else ""))
    return lines


def payload_checks(rows: list[dict]) -> dict[str, dict]:
    """How well each hybrid's payload check (`workbench.execution.payload`) tells the learned scoop's outcome:
    every hybrid run weighed at the learned scoop's end (`payload_n`) paired with the `learned` run of the same
    case (position, trial: the same cell and seed, so the same scoop up to the weighing). {policy: {"weighed",
    "learned_failures", "caught" (of them), "needless" (learned successes sent to the planner), "auroc"}} (the
    AUROC of the weighing for the learned failure, None without both outcomes); {} without learned runs."""
    from workbench.eval.roc import auroc
    from workbench.execution.payload import PayloadCheck

    learned = {(r["position"], r["trial"]): r for r in rows if r["policy"] == "learned"}
    out = {}
    for policy in sorted({r["policy"] for r in rows if "payload_n" in r}):
        pairs = [(r, learned[(r["position"], r["trial"])]) for r in rows
                 if r["policy"] == policy and "payload_n" in r and (r["position"], r["trial"]) in learned]
        if not pairs:
            continue
        logged = pairs[0][0].get("gate", {}).get("payload")  # the check's settings, as the runs logged them
        limits = PayloadCheck(**logged) if logged else PayloadCheck()
        handed = [limits.reason(r["payload_n"]) is not None for r, _ in pairs]
        failed = [not q["success"] for _, q in pairs]
        scores = [limits.failure_score(r["payload_n"]) for r, _ in pairs]
        out[policy] = {"weighed": len(pairs), "learned_failures": sum(failed),
                       "caught": sum(h and f for h, f in zip(handed, failed, strict=True)),
                       "needless": sum(h and not f for h, f in zip(handed, failed, strict=True)),
                       "auroc": auroc(scores, failed) if 0 < sum(failed) < len(failed) else None}
    return out


def _payload_lines(checks: dict[str, dict]) -> list[str]:
    lines = ["## The payload check", "",
             "The hybrid weighs the spoon on the wrist F/T when the learned scoop is over and sends an empty one to "
             "the planner; here against the learned policy's outcome in the same case.", "",
             "| policy | weighed | learned failures | caught | learned successes sent to the planner | AUROC |",
             "|---|---|---|---|---|---|"]
    for policy, c in checks.items():
        shown = "–" if c["auroc"] is None else f"{c['auroc']:.3f}"
        lines.append(f"| {policy} | {c['weighed']} | {c['learned_failures']} | {c['caught']} | {c['needless']} | "
                     f"{shown} |")
    return lines


def gates_used(rows: list[dict]) -> dict[str, dict]:
    """{policy: the gate its runs logged} for the gated policies (one LSTM: the same in every run)."""
    return {r["policy"]: r["gate"] for r in sorted(rows, key=lambda r: r["policy"]) if r.get("gate")}


def write_report(rows: list[dict], out_dir: Path, title: str = "Learned vs hybrid execution",
                 notes: list[str] | tuple[str, ...] = (), eval_s: float | None = None,
                 demonstrated_xy: list[tuple[float, float]] | None = None) -> dict:
    """Write report.md, results.json, eval_info.json and heatmap.png; returns the summary. `notes`: lines for the
    report's top; `eval_s`: the evaluation's wall time for eval_info (`workbench.eval.eval_info`);
    `demonstrated_xy`: the LSTM's demonstrated bowl positions, for the learned yield in `mixing_goals`."""

    out_dir = Path(out_dir)
    summary = summarize(rows)
    gates = gates_used(rows)
    info = eval_info(rows, eval_s)
    goals = mixing_goals(rows, demonstrated_xy)
    failed = failures(rows)
    payload = payload_checks(rows)
    (out_dir / "results.json").write_text(json.dumps({"summary": summary, "gates": gates, "notes": list(notes),
                                                      "goals": goals, "failures": failed, "payload": payload,
                                                      "demonstrated_xy": [list(xy) for xy in demonstrated_xy or []],
                                                      "eval_info": info,
                                                      # each case's stamp stays in its cases/ file: results.json
                                                      # is the committed record, a third of the size without them
                                                      "cases": [{k: v for k, v in r.items() if k != "stamp"}
                                                                for r in rows]}, indent=1))
    write_eval_info(out_dir, info)
    lines = [f"# {title}", "", f"{len(rows)} scoops. Success: at least 5 grains in the spoon after lifting "
             "5 cm and holding 1 s; its Wilson 95 % interval beside it. Grains: the mean over every run, then the "
             "median and interquartile range over the successful ones. Learned share: prediction ticks under the "
             "learned policy. Fallbacks: hand-overs to the planner by reason, and plans that failed. Peak force: "
             "the slave's filtered wrist force (N), the largest over the runs; protective stops: their total "
             "(docs/execution.md).", ""]
    lines += [f"- {note}" for note in notes] + ([""] if notes else [])
    if gates:
        lines += ["Gates (`workbench.execution.gate`):", ""]
        for policy, g in gates.items():
            watched = "every learned signal" if g.get("signals") is None else " + ".join(g["signals"])
            detail = ("placement rule only" if g["mode"] == "placement" else
                      "no learned-signal or placement gate" if g["mode"] == "payload" else
                      f"the learned risk model, threshold {g.get('risk_threshold', float('nan')):.3g} "
                      f"(`workbench eval risk`)" if g["mode"] == "risk" else
                      f"margin {g['margin']:g}x, persistence {g['persistence']}, watching {watched} "
                      f"(from {g['source']})" + ("; and the placement rule" if g["mode"] == "both" else ""))
            checked = "; the payload check at the learned scoop's end" if g.get("payload") else ""
            lines.append(f"- {policy}: {g['mode']}: {detail}; force and protective-stop hand-overs in every mode"
                         f"{checked}")
        lines.append("")
    lines += ["## All positions", "", *HEADER]
    lines += [_row(policy, "all", summary[policy]["all"]) for policy in sorted(summary)]
    lines += ["", *_goal_lines(goals), "", *_failure_lines(failed)]
    if payload:
        lines += ["", *_payload_lines(payload)]
    lines += ["", "## Per position", "", *HEADER]
    for policy in sorted(summary):
        lines += [_row(policy, pos, summary[policy][pos]) for pos in sorted(summary[policy], key=sort_key)
                  if pos != "all"]
    errors = [r["perception_error_m"] for r in rows if "perception_error_m" in r]
    if errors:
        lines += ["", f"Perception (planner takes): mean bowl error {1000 * np.mean(errors):.1f} mm, "
                      f"max {1000 * np.max(errors):.1f} mm over {len(errors)} estimates."]
    switches = [(r["policy"], r["position"], r["trial"], s) for r in rows for s in r.get("switches", [])]
    if switches:
        lines += ["", "## Switches", ""]
        lines += [f"- {p} at {pos} (trial {k}): t={s['t']:.1f} s {s['from_policy']} -> {s['to_policy']}: {s['reason']}"
                  for p, pos, k, s in switches[:50]]
        if len(switches) > 50:
            lines.append(f"- … and {len(switches) - 50} more (results.json has every one)")
    if write_heatmap(rows, out_dir / "heatmap.png"):
        lines += ["", "![success over the grid, one panel per policy](heatmap.png)"]
    if write_heatmap(rows, out_dir / "grains_heatmap.png", metric="grains"):
        lines += ["", "![grains per scoop over the grid, one panel per policy](grains_heatmap.png)"]
    (out_dir / "report.md").write_text("\n".join(lines) + "\n")
    return summary
