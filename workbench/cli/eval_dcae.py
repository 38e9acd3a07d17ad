"""`workbench eval dcae`: reconstructions and linear probes of a DCAE's features on episode files."""

from __future__ import annotations

import argparse
from pathlib import Path

from workbench.cli.help import examples


def register(actions: argparse._SubParsersAction) -> None:
    p = actions.add_parser(
        "dcae", help="PSNR, linear probes (bowl position, spoon tip) and reconstruction figures of a DCAE",
        description="Measure whether a DCAE's features encode the scene: reconstruction PSNR on crops of episodes "
                    "it did not train on, a linear probe from its features to the bowl's position fit on some bowl "
                    "positions and tested on the others, the same to the spoon tip's pixel in the crop, and a "
                    "Fig.-7-style figure of originals against reconstructions. Writes DIR/dcae_eval.json, "
                    "DIR/reconstructions.png and DIR/probe.png.",
        **examples("workbench eval dcae --dcae runs/demo/dcae.pt --data runs/demo/planned.h5 runs/demo/demos.h5 "
                   "--out runs/demo/eval",
                   "# bowl positions the DCAE never saw: a 4x4 grid lies between the demo's 6x6",
                   "workbench plan-dataset --out runs/p4/planned.h5 --grid 4 --poses 12 --rotations 1 --bowl both "
                   "--volume both",
                   "workbench eval dcae --dcae runs/demo/dcae.pt --data runs/p4/planned.h5 --out runs/demo/eval_p4"))
    p.add_argument("--dcae", type=Path, required=True, metavar="MODEL.pt",
                   help="DCAE checkpoint (workbench train dcae)")
    p.add_argument("--data", type=Path, nargs="+", required=True, metavar="FILE.h5",
                   help="episode files with crops at two or more bowl positions (e.g. a plan-dataset file)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="folder for dcae_eval.json and the figures")
    p.add_argument("--folds", type=int, default=4, metavar="K",
                   help="probe folds over bowl positions (default: 4; at most the number of positions)")
    p.add_argument("--no-tip-probe", action="store_true", help="skip the spoon tip probe and the spoon's PSNR (they "
                   "replay every frame's joints through forward kinematics)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from workbench.cli.paths import input_file, number, output_dir
    from workbench.eval.dcae import evaluate_dcae_checkpoint, format_result

    input_file(args.dcae, "--dcae", "a DCAE checkpoint written by workbench train dcae")
    for path in args.data:
        input_file(path, "--data", "an episode file written by collect, teleop or plan-dataset")
    number(args.folds, "--folds", at_least=2)
    out = output_dir(args.out)
    result = evaluate_dcae_checkpoint(args.dcae, args.data, out, folds=args.folds, tip_probe=not args.no_tip_probe)
    print(format_result(result))
    print(f"wrote {out / 'dcae_eval.json'}, {out / 'reconstructions.png'}, {out / 'probe.png'}")
    return 0
