"""`workbench demo`: the end-to-end job on a small default (the README's first command)."""

from __future__ import annotations

import argparse
from pathlib import Path

from workbench.cli import arg_types
from workbench.cli.help import examples


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="end to end: demonstrate, plan, train, compare learned vs hybrid, videos",
                       description="Collect a few scripted demonstrations, plan a small augmentation set, train a "
                                   "small DCAE and LSTM, compare learned against hybrid execution, write the report, "
                                   "figures and videos. Resumable: a rerun reuses every finished step.",
                       **examples("workbench demo --out runs/demo",
                                  "workbench demo --out runs/demo_seed1 --seed 1 --workers 1"))
    p.add_argument("--out", type=Path, required=True, help="output folder (its README.md indexes what it holds)")
    p.add_argument("--seed", type=arg_types.seed, default=0,
                   help="seed of the demonstrations, the planned set, training and the runs (default: 0)")
    p.add_argument("--workers", type=int, default=2,
                   help="parallel processes for recording, planning and the runs (default: 2, one per core here)")
    p.add_argument("--device", default="auto", help="training device: auto, cpu, cuda")
    p.add_argument("--gate", choices=("confidence", "placement", "both"), default="confidence",
                   help="the hybrid's hand-over: the learned signals (default), the placement rule, or both")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from workbench.cli.paths import output_dir, torch_device
    from workbench.eval.demo import run_demo

    torch_device(args.device)
    output_dir(args.out)
    index = run_demo(args.out, seed=args.seed, workers=args.workers, device=args.device, gate=args.gate)
    print(index.read_text())
    return 0
