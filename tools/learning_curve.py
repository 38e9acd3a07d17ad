"""Success and grains of a policy over held-out positions against the number of generated demonstrations.

    python tools/learning_curve.py --point 0:runs/grid/heldout_s1s7 --point 280:runs/grid/heldout_grid280 \
        --policy learned --out docs/results/grid_lstm/learning_curve.png

Each ``--point N:DIR`` is a `workbench compare` folder (its results.json) whose LSTM was trained on s1..s7 plus N
generated demonstrations; every point should hold the same positions and seeds (the tool says when they differ).
Writes the picture and, beside it, ``.json`` with the figures; the planner's success and grains, where a folder
has them, are drawn as the reference the issue's goals compare with.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def summarise(results: dict, policy: str) -> dict | None:
    """The policy's figures over all positions, as the comparison's report computed them (`summary`, `goals`),
    and the cases they cover; None when the folder has no run of it."""
    totals = (results.get("summary", {}).get(policy) or {}).get("all")
    if totals is None:
        return None
    return {"successes": totals["successes"], "runs": totals["trials"], "rate": totals["success_rate"],
            "wilson95": totals["success_ci95"],
            "grains_per_success": results.get("goals", {}).get(policy, {}).get("grains_per_success"),
            "protective_stops": totals["protective_stops"], "peak_force": totals["peak_force"],
            "cases": sorted((c["position"], c["seed"]) for c in results["cases"] if c["policy"] == policy)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--point", action="append", required=True, metavar="N:DIR",
                        help="generated demonstrations in the LSTM's data : its compare folder")
    parser.add_argument("--policy", default="learned")
    parser.add_argument("--out", type=Path, required=True, help="the picture (PNG); the figures go to .json")
    args = parser.parse_args()
    points = []
    for text in args.point:
        count, _, folder = text.partition(":")
        if not count.isdigit() or not folder:
            parser.error(f"--point {text!r}: write N:DIR, e.g. 280:runs/grid/heldout_grid280")
        path = Path(folder) / "results.json"
        if not path.is_file():
            parser.error(f"--point {text!r}: {path} does not exist (run `workbench compare --out {folder}` first)")
        results = json.loads(path.read_text())
        learned = summarise(results, args.policy)
        if learned is None:
            parser.error(f"--point {text!r}: {path} has no {args.policy} runs")
        points.append({"generated": int(count), "folder": folder, args.policy: learned,
                       "planner": summarise(results, "planner")})
    points.sort(key=lambda p: p["generated"])
    same = all(p[args.policy]["cases"] == points[0][args.policy]["cases"] for p in points)
    if not same:
        print("note: the points hold different positions or seeds; the curve compares unlike sets", file=sys.stderr)
    for p in points:
        s = p[args.policy]
        grains = "-" if s["grains_per_success"] is None else f"{s['grains_per_success']:.1f}"
        print(f"{p['generated']:>5} generated: {s['successes']}/{s['runs']} = {100 * s['rate']:.0f} % "
              f"({100 * s['wilson95'][0]:.0f}-{100 * s['wilson95'][1]:.0f} %), {grains} grains a success, "
              f"{s['protective_stops']} protective stops, peak {s['peak_force']:.1f} N")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(9, 3.6), layout="constrained")
    xs = [p["generated"] for p in points]
    rates = [100 * p[args.policy]["rate"] for p in points]
    err = [[r - 100 * p[args.policy]["wilson95"][0] for r, p in zip(rates, points, strict=True)],
           [100 * p[args.policy]["wilson95"][1] - r for r, p in zip(rates, points, strict=True)]]
    left.errorbar(xs, rates, yerr=err, marker="o", capsize=4, label=f"{args.policy} (Wilson 95 %)")
    right.plot(xs, [p[args.policy]["grains_per_success"] or 0 for p in points], marker="o", label=args.policy)
    planners = [p["planner"] for p in points if p["planner"]]
    if planners:
        rate = 100 * sum(s["successes"] for s in planners) / sum(s["runs"] for s in planners)
        left.axhline(rate, color="0.5", ls="--", label="planner")
        grains = [s["grains_per_success"] for s in planners if s["grains_per_success"]]
        if grains:
            right.axhline(sum(grains) / len(grains), color="0.5", ls="--", label="planner")
    left.set(xlabel="generated demonstrations in the LSTM's data", ylabel="success at held-out positions (%)",
             ylim=(0, 105))
    right.set(xlabel="generated demonstrations in the LSTM's data", ylabel="grains per successful scoop")
    right.set_ylim(bottom=0)
    for ax in (left, right):
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.savefig(args.out, dpi=120)
    for p in points:
        del p[args.policy]["cases"]
        if p["planner"]:
            del p["planner"]["cases"]
    args.out.with_suffix(".json").write_text(json.dumps({"policy": args.policy, "same_cases": same,
                                                         "points": points}, indent=1))
    print(f"wrote {args.out} and {args.out.with_suffix('.json')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
