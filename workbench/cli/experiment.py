"""`workbench experiment paper`: reproduce the paper's experiments 1-3 and Table I."""

from __future__ import annotations

import argparse
from pathlib import Path

from workbench.cli import arg_types
from workbench.cli.help import examples


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("experiment", help="reproduce the paper's experiments 1-3 and Table I (+ a hybrid row set)",
                       description="Collect demonstrations, plan the augmentation images, train the DCAEs and "
                                   "LSTMs of Table I's columns, run trials at s1 and s4, write DIR/table.md. "
                                   "Resumable: rerun the same command after an interruption.",
                       **examples("workbench experiment paper --scale small --out runs/paper_small",
                                  "workbench experiment paper --scale paper --out runs/paper --device cuda"))
    p.add_argument("which", choices=("paper",), help="the experiment set (the paper's)")
    p.add_argument("--scale", choices=("small", "paper"), default="small",
                   help="small: 28 demonstrations, 3x3 grid, short training; paper: the paper's sizes")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--seed", type=arg_types.seed, default=0,
                   help="seed of every collection, training and trial (default: 0; a rerun must use the same)")
    p.add_argument("--workers", type=int, default=2,
                   help="parallel processes for recording, planning and trials (default: 2)")
    p.add_argument("--device", default="auto", help="training device: auto (CUDA when present), cpu, cuda")
    p.add_argument("--gate", choices=("confidence", "placement", "both"), default="confidence",
                   help="the hybrid rows' hand-over: the learned signals (default), the placement rule, or both")
    p.add_argument("--force", action="store_true",
                   help="force-aware LSTMs (`train lstm --force`: the contact force in input and output) in place "
                        "of the paper's; its own --out folder")
    p.add_argument("--phase", action="store_true",
                   help="LSTMs with a clock (`train lstm --phase`: the steps since the scoop began as an input) in "
                        "place of the paper's; with --force both; its own --out folder")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from workbench.cli.paths import output_dir, torch_device
    from workbench.eval.paper import PaperReproduction, Scale

    torch_device(args.device)
    output_dir(args.out)
    scale = replace(Scale.named(args.scale), workers=args.workers)
    table = PaperReproduction(args.out, scale, seed=args.seed, device=args.device, gate=args.gate,
                              force=args.force, phase=args.phase).run()
    print(table.read_text())
    return 0
