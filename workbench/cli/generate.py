"""`workbench generate`: demonstrations at new bowl positions, made from recorded ones (MimicGen-style)."""

from __future__ import annotations

import argparse
from pathlib import Path

from learners.episodes.spec import DEFAULT_RATE_HZ
from workbench.cli import arg_types
from workbench.cli.help import examples
from workbench.cli.parts import add_remove_parts, shards_line
from workbench.cli.paths import csv_list, input_file, number, output_file
from workbench.data.generate_config import BOTH
from workbench.planning.retarget_timing import SLOWDOWN
from workbench.sim.layout import BOWL_NAMES, GRID_SIZE, VOLUMES, grid_cell_name


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "generate", help="demonstrations at new bowl positions: recorded scoops moved there and executed",
        description="For each target position x bowl/volume x repetition: draw a successful demonstration of "
                    "that bowl and volume from --from, retarget its spoon path to the bowl (as the retarget "
                    "policy does), execute it through the bilateral teleoperation controller with the motion "
                    "on the master's handle, and record it as an ordinary episode (source 'generated'); "
                    "successes are kept, failures counted by reason in OUT.report.json. Deterministic by "
                    "--seed; rerun the same command to resume after a kill.",
        **examples("workbench generate --from runs/paper/demos.h5 --grid --exclude grid_3_4,grid_6_6 "
                   "--out runs/generated.h5 --workers 2",
                   "workbench generate --from runs/demo/demos.h5 --positions grid_3_7,xy_0.55_0.05 --repetitions 2 "
                   "--out runs/gen_small.h5"))
    p.add_argument("--from", dest="sources", type=Path, nargs="+", required=True, metavar="DEMOS.h5",
                   help="episode files holding the demonstrations to transform (their successes)")
    p.add_argument("--out", required=True, help="episode file to write, e.g. GENERATED.h5 (shards in OUT.parts/)")
    p.add_argument("--positions", default="",
                   help="comma-separated target positions: s1..s7, grid_I_J, gridNxN_I_J or xy_X_Y (metres)")
    p.add_argument("--grid", action="store_true", help=f"every cell of the {GRID_SIZE}x{GRID_SIZE} grid as well")
    p.add_argument("--exclude", default="", help="comma-separated positions to leave out (held-out cells)")
    p.add_argument("--repetitions", type=int, default=1,
                   help="episodes per position and bowl/volume combination (default: %(default)s)")
    p.add_argument("--bowl", choices=(*BOWL_NAMES, BOTH), default=BOTH, help="bowl (default: %(default)s)")
    p.add_argument("--volume", choices=(*VOLUMES, BOTH), default=BOTH, help="barley volume (default: %(default)s)")
    p.add_argument("--seed", type=arg_types.seed, default=0, help="generation seed (default: %(default)s)")
    p.add_argument("--rate", type=float, default=DEFAULT_RATE_HZ, help="recording rate in Hz (default: %(default)g)")
    p.add_argument("--slowdown", type=float, default=SLOWDOWN, metavar="X",
                   help="play the retargeted scoop X times slower than demonstrated (default: %(default)g, chosen for "
                        "the open-loop retarget policy; 1.25 kept as many in a screening through the bilateral "
                        "controller, 14 %% faster: docs/benchmarks.md)")
    p.add_argument("--workers", type=int, default=1, help="parallel worker processes (default: 1)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local processes, or Ray (the optional extra scoop-workbench[ray])")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_remove_parts(p)
    p.set_defaults(func=run)


def target_positions(args: argparse.Namespace) -> tuple[str, ...]:
    """--positions, then the grid's cells with --grid, less --exclude, each once in that order."""
    from workbench.errors import UserError

    listed = csv_list(args.positions, "--positions", "grid_3_7,xy_0.55_0.05") if args.positions else []
    if args.grid:
        listed += [grid_cell_name(i, j) for i in range(GRID_SIZE) for j in range(GRID_SIZE)]
    excluded = set(csv_list(args.exclude, "--exclude", "grid_3_4")) if args.exclude else set()
    positions = tuple(dict.fromkeys(p for p in listed if p not in excluded))
    if not positions:
        raise UserError("no target position: give --positions (e.g. grid_3_7,xy_0.55_0.05) or --grid")
    return positions


def run(args: argparse.Namespace) -> int:
    import os

    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"):  # before numpy is imported: one thread
        os.environ.setdefault(name, "1")
    import time

    from workbench.data.generate import run_generate
    from workbench.data.generate_config import GenerateConfig
    from workbench.provenance import append_session, git_state, sidecar
    from workbench.text import plural

    for path in args.sources:
        input_file(path, "--from", "give an episode file of demonstrations (`workbench collect`, `workbench teleop`)")
    number(args.rate, "--rate", above=0)
    output_file(args.out, "--out", "GENERATED.h5")
    config = GenerateConfig(sources=tuple(str(p) for p in args.sources), out=args.out,
                            positions=target_positions(args), repetitions=args.repetitions, bowl=args.bowl,
                            volume=args.volume, seed=args.seed, rate_hz=args.rate, slowdown=args.slowdown)
    print(f"{plural(len(config.tasks()), 'demonstration')} to generate at {plural(len(config.positions), 'position')} "
          f"-> {args.out} ({plural(args.workers, 'worker')})")
    started, code = time.perf_counter(), git_state()
    report = run_generate(config, workers=args.workers, backend=args.backend, progress=not args.no_progress,
                          remove_parts=args.remove_parts)
    # Each session's command, commit and time beside the file (a resumed generation keeps the earlier ones).
    append_session(Path(args.out).parent, time.perf_counter() - started, code, file=sidecar(args.out),
                   workers=args.workers, backend=args.backend, attempted=report["attempted"], kept=report["kept"])
    rejected = ", ".join(f"{reason} {n}" for reason, n in report["rejected"].items()) or "none"
    print(f"kept {report['kept']} of {report['attempted']} ({plural(report.get('episodes_in_file', 0), 'episode')} in "
          f"{args.out}); rejected: {rejected}")
    print("kept by bowl/volume: " + ", ".join(f"{k} {v}" for k, v in report["by_scene"].items()))
    print(f"this run: {report['seconds_this_run']:.0f} s, {report['seconds_per_attempt_this_run']:.1f} s per "
          f"attempt; report: {args.out}.report.json (and .report.png), sessions: {sidecar(args.out)}")
    note = shards_line(args.out, args.remove_parts)
    if note:
        print(note)
    return 0
