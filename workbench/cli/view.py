"""`workbench view`: one episode, a LeRobot dataset's episode or a run log in the Rerun viewer (extra [viewer])."""

from __future__ import annotations

import argparse
from pathlib import Path

from workbench.cli.help import examples


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "view", help="show an episode in the Rerun viewer, or write it as an .rrd file (extra [viewer])",
        description="Log one episode to Rerun: the RGB and depth crops, the joint angles of both arms, the slave's "
                    "wrist force, the reflected force, and the cell's URDFs with the arms posed frame by frame; for "
                    "a run log (`workbench run --log RUN.json`) the slave's targets, the policy in control, its "
                    "confidence and the switches. Without --out it spawns the viewer; --out writes an .rrd file "
                    "(for a headless machine: open it later with `rerun EP.rrd`). Needs rerun-sdk: "
                    "pip install -e '.[viewer]'.",
        **examples("workbench view runs/demo/demos.h5 --episode 0 --out runs/ep0.rrd",
                   "rerun runs/ep0.rrd",
                   "# on a machine with a display",
                   "workbench view runs/demo_lerobot --episode 2",
                   "workbench view runs/demo/learned_s1.json --out runs/learned_s1.rrd"))
    p.add_argument("path", type=Path, metavar="FILE.h5|DIR|RUN.json",
                   help="an episode file, a LeRobot dataset folder or a run log")
    p.add_argument("--episode", type=int, default=0, metavar="N", help="the episode (default: 0)")
    p.add_argument("--out", type=Path, metavar="EP.rrd", help="write an .rrd file instead of spawning the viewer")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from workbench.cli.paths import output_file
    from workbench.errors import UserError
    from workbench.interop.rerun_view import URDF_SINCE, has_urdf_loader, require_rerun, view_episode

    rr = require_rerun()  # the one-line hint before anything else
    if args.out is not None:
        if args.out.suffix.lower() != ".rrd":
            raise UserError(f"--out {args.out}: write the recording as .rrd (e.g. {args.out.with_suffix('.rrd')})")
        output_file(args.out, "--out", "episode.rrd")
    else:  # the viewer is a window: say so at once where there is no display (workbench/cli/paths.py)
        from workbench.cli.paths import require_display

        require_display("workbench view without --out", "write a file with --out EP.rrd and open it with "
                        "`rerun EP.rrd` where there is a display")
    if args.episode < 0:
        raise UserError(f"--episode must be 0 or more (got {args.episode})")
    result = view_episode(args.path, args.episode, args.out)
    version = getattr(rr, "__version__", "unknown")
    if not has_urdf_loader():
        print(f"note: rerun-sdk {version} has no URDF loader (>= {URDF_SINCE}): everything but the cell in 3D")
    if result.out is not None:
        print(f"note: written by rerun-sdk {version}: a viewer of that version opens it, an earlier one may not "
              f"(docs/interop.md, 'Which viewers read a recording')")
        print(f"wrote {result.out} ({result.frames} frames of {result.title}, "
              f"{result.out.stat().st_size / 1e6:.1f} MB): open it with `rerun {result.out}`")
    else:
        print(f"sent {result.frames} frames of {result.title} to the Rerun viewer")
    return 0
