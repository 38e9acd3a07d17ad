"""`workbench plan-dataset`: the planned-scoop augmentation dataset over a grid of bowl positions."""

from __future__ import annotations

import argparse
import math

from workbench.cli import arg_types
from workbench.cli.help import examples
from workbench.cli.parts import add_remove_parts, shards_line
from workbench.data.plan_combinations import BOTH
from workbench.data.plan_config import PlanDatasetConfig
from workbench.sim.layout import BOWL_NAMES, VOLUMES

D = PlanDatasetConfig  # the defaults live on the config: class attributes of the frozen dataclass


def _cell(text: str) -> tuple[int, int]:
    try:
        i, j = (int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a grid cell I,J (e.g. 3,7)") from None
    return i, j


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plan-dataset", help="planned scoops over a grid of bowl positions: RGB-D + joints at sampled poses",
        description="For every grid cell: place the bowl, settle the barley, plan a scoop (OMPL + TOPP-RA), "
                    "play it and record Kinect crops with joint angles at POSES instants x ROTATIONS wrist "
                    "angles, in the episode format (source 'planner'), with the planned trajectories. "
                    "Deterministic by --seed; rerun the same command to resume after a kill.",
        **examples("workbench plan-dataset --grid 10 --poses 45 --rotations 3 --out runs/planned.h5 --workers 2",
                   "workbench plan-dataset --grid 4 --poses 10 --bowl both --volume both --out runs/p4.h5",
                   "workbench plan-dataset --grid 10 --cells 3,7 4,7 --out runs/planned.h5   # resume two cells"))
    p.add_argument("--out", required=True, help="episode file to write, e.g. PLANNED.h5 (shards in OUT.parts/)")
    p.add_argument("--grid", type=int, default=D.grid,
                   help="grid size: GRID x GRID bowl positions (default: %(default)s)")
    p.add_argument("--poses", type=int, default=D.poses, help="recorded arm poses per scoop (default: %(default)s)")
    p.add_argument("--rotations", type=int, default=D.rotations,
                   help="wrist rotation angles per pose (default: %(default)s)")
    p.add_argument("--rotation-step", type=float, default=math.degrees(D.rotation_step), metavar="DEG",
                   help="spacing of the wrist rotation angles in degrees: 0, +D, -D, ... (default: %(default)g)")
    p.add_argument("--bowl", choices=(*BOWL_NAMES, BOTH), default=D.bowl,
                   help="bowl; 'both': each cell gets one of the bowl/volume combinations, spread evenly over "
                        "the grid (docs/planning.md; the total stays GRID² x POSES x ROTATIONS) "
                        "(default: %(default)s)")
    p.add_argument("--volume", choices=(*VOLUMES, BOTH), default=D.volume,
                   help="barley volume; 'both' as for --bowl (default: %(default)s)")
    p.add_argument("--seed", type=arg_types.seed, default=D.seed, help="collection seed (default: %(default)s)")
    p.add_argument("--no-vary", action="store_true", help="the default scoop everywhere (no per-cell variation)")
    p.add_argument("--cells", type=_cell, nargs="+", metavar="I,J", help="only these grid cells")
    p.add_argument("--workers", type=int, default=1, help="parallel worker processes (default: 1)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local processes, or Ray (the optional extra scoop-workbench[ray]; RAY_ADDRESS picks "
                        "a cluster, whose nodes must share the output folder)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_remove_parts(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import os

    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"):  # before numpy is imported: one thread
        os.environ.setdefault(name, "1")
    from workbench.cli.paths import number, output_file
    from workbench.data.plan_dataset import run_dataset
    from workbench.text import plural

    number(args.rotation_step, "--rotation-step")
    config = PlanDatasetConfig(out=args.out, grid=args.grid, poses=args.poses, rotations=args.rotations,
                               rotation_step=math.radians(args.rotation_step), bowl=args.bowl, volume=args.volume,
                               seed=args.seed, vary=not args.no_vary,
                               cells=tuple(args.cells) if args.cells else None)
    output_file(args.out, "--out", "PLANNED.h5")
    report = run_dataset(config, workers=args.workers, backend=args.backend, progress=not args.no_progress,
                         remove_parts=args.remove_parts)
    rejected = ", ".join(f"{n} {reason}" for reason, n in sorted(report["rejected_images"].items())) or "none"
    print(f"{report.get('images_in_file', 0)} of {report['nominal_images']} nominal images kept in "
          f"{plural(report.get('episodes', 0), 'episode')} ({args.out}); rejected: {rejected}")
    print(f"cells: {report['cells_ok']} ok, {report['cells_failed']} failed; "
          f"this run: {report['kept_images_this_run']} images in {report['seconds_this_run']:.1f} s; "
          f"report: {args.out}.report.json")
    if len(config.combinations()) > 1:
        print("cells by bowl/volume: " + ", ".join(f"{name} {row['cells_ok']}/{row['cells']} ok"
                                                   for name, row in report["combinations"].items()))
    for position, cell in report["cells"].items():
        if cell["status"] != "ok":
            print(f"  {position}: {cell['status']}: {cell['reason']}")
    note = shards_line(args.out, args.remove_parts)
    if note:
        print(note)
    return 0
