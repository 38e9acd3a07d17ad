"""Does the LSTM act? Train one LSTM-RNN variant and run the learned policy alone at s1 in closed loop.

    python benchmarks/lstm_closed_loop.py --demos runs/demo/demos.h5 --dcae runs/demo/dcae.pt \
        --iterations 3000 --noise 0.05 --train-seed 0 --case-seeds 0,10 --out runs/lstm_cl [--jsonl LOG]

Trains the main LSTM only (``--ensemble 1``: the members do not act) on the ``A1r_s1`` selection of
``--demos`` with the DCAE ``--dcae``, then for each case seed s runs ``learned`` at s1 once per bowl /
volume combination k (seed s + k), through ``workbench.eval.evaluation.run_cases`` as ``compare`` does,
and appends one JSON line (the variant, every case's grains, success, protective stops and peak force)
to ``--jsonl``. Slow: ~1 min of training and ~30 s per case on the 2-core machine. docs/learners.md
("Does the LSTM act?") quotes the log it wrote; ``--table LOG`` prints that table.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def run(args: argparse.Namespace) -> dict:
    from learners.configs import CalibrationConfig, LSTMConfig, LSTMTrainConfig
    from learners.experiments import parse_experiment
    from learners.jobs import train_lstm_job
    from workbench.eval.evaluation import COMBINATIONS, Case, run_cases

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    name = f"i{args.iterations}_n{args.noise:g}_s{args.train_seed}"
    lstm = out / f"{name}.pt"
    if not lstm.exists():
        train_lstm_job([args.demos], parse_experiment("A1r_s1").lstm_filters(), args.dcae, lstm,
                       model_config=LSTMConfig(input_noise_std=args.noise),
                       train_config=LSTMTrainConfig(iterations=args.iterations, seed=args.train_seed, device="cpu",
                                                    threads=1, ensemble=1, progress=False),
                       calibration=CalibrationConfig(), selection="A1r_s1")
    cases = [Case("learned", "s1", k, bowl, volume, seed=s + k)
             for s in args.case_seeds for k, (bowl, volume) in enumerate(COMBINATIONS)]
    rows = run_cases(cases, out / name, None, lstm, workers=args.workers)
    record = {"demos": str(args.demos), "dcae": str(args.dcae), "iterations": args.iterations, "noise": args.noise,
              "train_seed": args.train_seed, "case_seeds": args.case_seeds,
              "cases": [{k: r[k] for k in ("bowl", "volume", "seed", "success", "grains", "protective_stops",
                                           "peak_force")} for r in rows]}
    if args.jsonl:
        with open(args.jsonl, "a") as f:
            f.write(json.dumps(record) + "\n")
    return record


def table(path: str) -> str:
    lines = ["| demos | iterations | noise | training seed | success at s1 | grains per case |",
             "|---|---|---|---|---|---|"]
    for line in Path(path).read_text().splitlines():
        r = json.loads(line)
        cases = r["cases"]
        wins = sum(c["success"] for c in cases)
        grains = ", ".join(str(c["grains"]) for c in cases)
        lines.append(f"| {r.get('label', Path(r['demos']).name)} | {r['iterations']} | {r['noise']:g} | "
                     f"{r['train_seed']} | {wins}/{len(cases)} | {grains} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--table", metavar="LOG", help="print the table of a log and stop")
    parser.add_argument("--demos")
    parser.add_argument("--dcae")
    parser.add_argument("--iterations", type=int, default=3000)
    parser.add_argument("--noise", type=float, default=0.05)
    parser.add_argument("--train-seed", type=int, default=0)
    parser.add_argument("--case-seeds", type=lambda s: [int(x) for x in s.split(",")], default=[0, 10])
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--out", default="runs/lstm_closed_loop")
    parser.add_argument("--jsonl")
    args = parser.parse_args(argv)
    if args.table:
        print(table(args.table))
        return 0
    if not (args.demos and args.dcae):
        parser.error("--demos and --dcae are needed (or --table LOG)")
    record = run(args)
    print(json.dumps(record))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
