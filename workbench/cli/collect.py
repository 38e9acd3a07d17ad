"""`workbench collect`: the paper's demonstration sets, recorded by the scripted operator."""

from __future__ import annotations

import argparse
from pathlib import Path

from learners.episodes.spec import DEFAULT_RATE_HZ
from workbench.cli import arg_types
from workbench.cli.help import examples
from workbench.cli.parts import add_remove_parts, shards_line
from workbench.cli.paths import csv_list, number, output_file


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("collect", help="record the paper's demonstration sets (experiment 1: 20, 2: 140) headless",
                       description="Record experiment 1 (20 demonstrations at s1, 5 per bowl x volume) or "
                                   "experiment 2 (140: 20 at each of s1..s7) with the scripted operator. "
                                   "Resumable: rerun the same command after an interruption.",
                       **examples("workbench collect --experiment 1 --out runs/dev/exp1.h5 --workers 2 --repetitions 2",
                                  "workbench collect --experiment 2 --positions s1,s4 --out runs/exp2_s1s4.h5"))
    p.add_argument("--experiment", type=int, choices=(1, 2), required=True,
                   help="1: the paper's demonstrations at s1 (5 per bowl x volume); 2: at each of s1..s7")
    p.add_argument("--out", type=Path, required=True, help="HDF5 episode file to write (DEMOS.h5)")
    p.add_argument("--workers", type=int, default=1,
                   help="parallel recording processes, at most one per free CPU core (default: 1)")
    p.add_argument("--positions", help="comma-separated subset of positions, e.g. s1,s4")
    p.add_argument("--repetitions", type=int, default=5, help="demonstrations per bowl x volume (default: 5)")
    p.add_argument("--rate", type=float, default=DEFAULT_RATE_HZ, help="recording rate in Hz (default: %(default)g)")
    p.add_argument("--seed", type=arg_types.seed, default=0, help="base seed of the collection (default: 0)")
    add_remove_parts(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from workbench.data.collection import collect, collection_report_path, experiment_plan
    from workbench.resume import read_report
    from workbench.text import plural

    positions = csv_list(args.positions, "--positions", "s1,s4") if args.positions is not None else None
    number(args.rate, "--rate", above=0)
    output_file(args.out, "--out", "DEMOS.h5")
    plan = experiment_plan(args.experiment, base_seed=args.seed, positions=positions, repetitions=args.repetitions)
    print(f"experiment {args.experiment}: {plural(len(plan), 'demonstration')} -> {args.out} "
          f"({plural(args.workers, 'worker')})")
    summary = collect(plan, args.out, workers=args.workers, rate_hz=args.rate, progress=tqdm,
                      remove_parts=args.remove_parts)
    print(summary.format())
    report = collection_report_path(args.out)
    peaks = read_report(report).get("peak_force")
    if peaks:
        print(f"peak contact force over every physics step: largest {peaks['largest']:.1f} N, median "
              f"{peaks['median']:.1f} N over {plural(peaks['episodes'], 'demonstration')} ({report})")
    print(f"wrote {args.out}")
    note = shards_line(args.out, args.remove_parts)
    if note:
        print(note)
    return 0
