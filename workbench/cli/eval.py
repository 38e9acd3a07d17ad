"""`workbench eval dcae|confidence|gate`: measure what the learned half learned.

Each evaluation lives in its own module (`workbench/cli/eval_<name>.py`) exposing `register(actions)`.
"""

from __future__ import annotations

import argparse
import importlib

from workbench.cli.help import examples

EVALUATIONS = ["eval_dcae", "eval_confidence", "eval_gate", "eval_risk", "eval_replay"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("eval", help="evaluate trained models: DCAE features, confidence signals",
                       description="Measure what the learners learned: `eval dcae` (reconstructions and linear "
                                   "probes of the features), `eval confidence` (how well each confidence signal "
                                   "predicts that the learned policy fails), `eval gate` (the hybrid's margin, "
                                   "persistence and signals, chosen on validation positions), `eval risk` (a learned "
                                   "model of P(the scoop fails), fitted on the LSTM's rollouts).",
                       **examples("workbench eval dcae --dcae runs/demo/dcae.pt --data runs/demo/planned.h5 --out "
                                  "runs/demo/eval",
                                  "workbench eval confidence --lstm runs/demo/lstm.pt --out runs/confidence"))
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    for name in EVALUATIONS:
        importlib.import_module(f"workbench.cli.{name}").register(actions)
