"""`workbench eval risk`: train the learned risk signal (ThriftyDAgger's risk) on an LSTM's own rollouts."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from workbench.cli.help import examples
from workbench.cli.paths import input_file, output_dir
from workbench.errors import UserError


def register(actions: argparse._SubParsersAction) -> None:
    p = actions.add_parser(
        "risk", help="train the learned risk signal (P(the scoop fails)) on the LSTM's recorded rollouts",
        description="Fit a model of P(this learned scoop fails | what it has sensed so far) (learners.risk: the "
                    "learner's signals, the contact force and the spoon tip, tick by tick) on `eval confidence` "
                    "rollouts of the LSTM (--rollouts; its form chosen by cross-validation grouped by position), "
                    "and calibrate its hand-over threshold on other positions' rollouts (--validation: a high "
                    "quantile of the succeeding runs' risk). Writes DIR/risk.json, DIR/risk.md and "
                    "DIR/provenance.json; --save also writes LSTM.risk.json beside the checkpoint, which `eval "
                    "confidence` then scores as the signal `risk` and the hybrid-risk policy hands over on. Keep "
                    "both sets of positions out of any comparison you report.",
        **examples("workbench eval confidence --lstm runs/lstm.pt --positions grid_0_1,grid_2_4 --grid-step 0 "
                   "--trials 4 --out runs/rollouts",
                   "workbench eval confidence --lstm runs/lstm.pt --positions xy_0.48_-0.03,xy_0.53_0.08 "
                   "--grid-step 0 --trials 4 --out runs/rollouts_val",
                   "workbench eval risk --lstm runs/lstm.pt --rollouts runs/rollouts --validation runs/rollouts_val "
                   "--out runs/risk --save"))
    p.add_argument("--lstm", type=Path, required=True, help="LSTM checkpoint the rollouts ran")
    p.add_argument("--rollouts", type=Path, nargs="+", required=True,
                   help="`workbench eval confidence` folders to fit on")
    p.add_argument("--validation", type=Path, required=True,
                   help="an `eval confidence` folder at other positions, for the threshold")
    p.add_argument("--seed", type=int, default=0, help="seed of the folds and the fit (default: 0)")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--save", action="store_true", help="write the model beside the LSTM (LSTM.risk.json)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from workbench.eval.evaluation import checkpoint_fingerprints
    from workbench.eval.risk import markdown, train_risk
    from workbench.execution.learned import DEFAULT_HORIZON_S
    from workbench.execution.risk_file import risk_path
    from workbench.provenance import append_session, git_state
    from workbench.resume import write_report

    input_file(args.lstm, "--lstm", "train it with `workbench train lstm`")
    for folder in [*args.rollouts, args.validation]:
        if not folder.is_dir():
            raise UserError(f"{folder} is not a folder: record rollouts with "
                            f"`workbench eval confidence --out {folder}`")
    out = output_dir(args.out)
    started, code = time.perf_counter(), git_state()
    fingerprint = checkpoint_fingerprints(None, args.lstm)["lstm"]

    def show(candidate: dict) -> None:
        print(f"  hidden {candidate['hidden']}, L2 {candidate['l2']:g}: cross-validated AUROC "
              f"{candidate['cv_auroc']:.3f}", flush=True)

    print(f"fitting the risk model on {', '.join(map(str, args.rollouts))} (cross-validation over "
          f"the candidate forms):", flush=True)
    model, report = train_risk(args.lstm, args.rollouts, args.validation, fingerprint, DEFAULT_HORIZON_S,
                               seed=args.seed, progress=show)
    write_report(out / "risk.json", {**report, "model": model.to_dict()})
    (out / "risk.md").write_text(markdown(report))
    append_session(out, time.perf_counter() - started, code, runs=report["training"]["runs"])
    v = report["validation"]
    auc = "no AUROC (one outcome only)" if v["auroc"] is None else f"AUROC {v['auroc']:.3f}"
    print(f"chosen: hidden {report['chosen']['hidden']}, L2 {report['chosen']['l2']:g}; threshold "
          f"{model.threshold:.3g}; validation ({v['runs']} runs, {v['failed']} failed): {auc}")
    if args.save:
        path = risk_path(args.lstm)
        write_report(path, model.to_dict())
        print(f"saved {path}: `workbench eval confidence` scores it, `--policies hybrid-risk` hands over on it")
    print(f"wrote {out / 'risk.md'}")
    return 0
