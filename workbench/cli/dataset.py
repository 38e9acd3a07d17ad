"""`workbench dataset info|validate|preview|consolidate`: look at and check episode files."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from workbench.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("dataset", help="summarise, validate, preview or consolidate an HDF5 episode file",
                       description="Tools for the HDF5 episode files that teleop and collect write "
                                   "(docs/episode_format.md).")
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True)

    info = actions.add_parser("info", help="episodes, frames, sources, positions, success, file size",
                              description="Summarise an episode file from its attributes (fast: images are not read).")
    info.add_argument("path", type=Path, metavar="PATH", help="episode file (.h5)")
    info.add_argument("--json", action="store_true", help="print the summary as JSON")
    info.set_defaults(func=run_info)

    val = actions.add_parser("validate", help="check the layout; name the episode and field at fault",
                             description="Check every documented key, dtype, shape and attribute. Exit status 0 "
                                         "when valid, 1 when not (including a truncated or corrupt file).")
    val.add_argument("path", type=Path, metavar="PATH", help="episode file (.h5)")
    val.add_argument("--max-problems", type=int, default=20, metavar="N", help="problems to list (default: 20)")
    val.set_defaults(func=run_validate)

    pre = actions.add_parser("preview", help="contact sheet of one episode (RGB, depth, joint angles) as PNG",
                             description="A row of RGB crops and a row of colour-mapped depth at evenly spaced "
                                         "frames, and the 6 joint angles over time.")
    pre.add_argument("path", type=Path, metavar="PATH", help="episode file (.h5)")
    pre.add_argument("--episode", type=int, default=0, metavar="N", help="episode demo_N (default: 0)")
    pre.add_argument("--out", type=Path, required=True, metavar="PNG", help="where to write the contact sheet")
    pre.add_argument("--frames", type=int, default=8, metavar="K", help="frames to show (default: 8)")
    pre.set_defaults(func=run_preview)

    con = actions.add_parser("consolidate", help="(re)build PATH from its PATH.parts/ shards",
                             description="Rebuild the single episode file from the per-episode shards that a "
                                         "killed or parallel collection left in PATH.parts/ (and the episodes "
                                         "already in PATH).")
    con.add_argument("path", type=Path, metavar="PATH", help="episode file (.h5)")
    con.add_argument("--remove-parts", action="store_true", help="delete the shards once they are in PATH")
    con.set_defaults(func=run_consolidate)


def run_info(args: argparse.Namespace) -> int:
    from learners.episodes.inspect import format_summary, summarize

    summary = summarize(args.path)
    print(json.dumps(summary.to_dict(), indent=2) if args.json else format_summary(summary))
    return 0


def run_validate(args: argparse.Namespace) -> int:
    from learners.episodes.inspect import validate

    report = validate(args.path)
    print(report.format(max_lines=args.max_problems), file=sys.stdout if report.ok else sys.stderr)
    return 0 if report.ok else 1


PREVIEW_FORMATS = (".png", ".pdf", ".svg", ".jpg", ".jpeg")


def run_preview(args: argparse.Namespace) -> int:
    from learners.episodes.read import first_line
    from workbench.cli.paths import output_file
    from workbench.viz.preview import preview

    out = args.out if args.out.suffix or args.out.is_dir() else args.out.with_suffix(".png")  # as matplotlib
    if out.suffix.lower() not in PREVIEW_FORMATS and not out.is_dir():
        raise UserError(f"--out {out}: write the contact sheet as {', '.join(PREVIEW_FORMATS)} (e.g. preview.png)")
    output_file(out, "--out", "preview.png")
    if args.frames < 1:
        raise UserError(f"--frames must be at least 1 (got {args.frames})")
    try:
        out = preview(args.path, args.episode, out, n_frames=args.frames)
    except IndexError as err:
        raise UserError(str(err)) from None
    except OSError as err:
        if err.filename is not None:  # the file system naming a path (writing the PNG): not the episode's fault
            raise
        # h5py reading the episode: a failed checksum or a damaged chunk (it names no file).
        raise UserError(f"{args.path}: episode {args.episode} cannot be read ({first_line(err)}): the file is "
                        f"damaged; `workbench dataset validate {args.path}` names what") from None
    print(f"wrote {out}")
    return 0


def run_consolidate(args: argparse.Namespace) -> int:
    from learners.episodes.store import EpisodeStore

    store = EpisodeStore(args.path)
    n = store.consolidate(remove_parts=args.remove_parts)
    print(f"wrote {args.path}: {n} episodes" + (f" (removed {store.parts_dir})" if args.remove_parts
                                               and not store.parts_dir.exists() else ""))
    return 0
