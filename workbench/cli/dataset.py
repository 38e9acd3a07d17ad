"""`workbench dataset info|validate|preview|consolidate`: look at and check episode files."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from workbench.cli import arg_types
from workbench.cli.help import examples
from workbench.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("dataset", help="summarise, validate, preview, play or consolidate an HDF5 episode file",
                       description="Tools for the HDF5 episode files that teleop, collect and plan-dataset write "
                                   "(docs/episode_format.md).",
                       **examples("workbench dataset info runs/demo/demos.h5",
                                  "workbench dataset video runs/demo/demos.h5 --episode 0 --out runs/ep0.mp4"))
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True)

    info = actions.add_parser("info", help="episodes, frames, sources, positions, success, file size",
                              description="Summarise an episode file from its attributes (fast: images are not read).",
                              **examples("workbench dataset info runs/demo/demos.h5",
                                         "workbench dataset info runs/demo/planned.h5 --json"))
    info.add_argument("path", type=Path, metavar="PATH", help="episode file (.h5)")
    info.add_argument("--json", action="store_true", help="print the summary as JSON")
    info.set_defaults(func=run_info)

    val = actions.add_parser("validate", help="check the layout; name the episode and field at fault",
                             description="Check every documented key, dtype, shape and attribute. Exit status 0 "
                                         "when valid, 1 when not (including a truncated or corrupt file).",
                             **examples("workbench dataset validate runs/demo/demos.h5"))
    val.add_argument("path", type=Path, metavar="PATH", help="episode file (.h5)")
    val.add_argument("--max-problems", type=int, default=20, metavar="N", help="problems to list (default: 20)")
    val.set_defaults(func=run_validate)

    pre = actions.add_parser("preview", help="contact sheet of one episode (RGB, depth, joint angles) as PNG",
                             description="A row of RGB crops and a row of colour-mapped depth at evenly spaced "
                                         "frames, and the 6 joint angles over time (a planner file's frames are "
                                         "poses sampled along the planned scoop, labelled as poses).",
                             **examples("workbench dataset preview runs/demo/demos.h5 --episode 2 --out runs/ep2.png"))
    pre.add_argument("path", type=Path, metavar="PATH", help="episode file (.h5)")
    pre.add_argument("--episode", type=int, default=0, metavar="N", help="episode demo_N (default: 0)")
    pre.add_argument("--out", type=Path, required=True, metavar="PNG", help="where to write the contact sheet")
    pre.add_argument("--frames", type=int, default=8, metavar="K", help="frames to show (default: 8)")
    pre.set_defaults(func=run_preview)

    vid = actions.add_parser("video", help="play one recorded episode as an mp4 (Kinect crops and wrist force)",
                             description="Write the RGB and depth crops of one episode side by side with its "
                                         "wrist force (5 Hz low-pass, the protective stop's filter), frame by "
                                         "frame, at the recording rate (a planner file's poses at 2 frames/s).",
                             **examples("workbench dataset video runs/demo/demos.h5 --episode 0 --out runs/ep0.mp4"))
    vid.add_argument("path", type=Path, metavar="PATH", help="episode file (.h5)")
    vid.add_argument("--episode", type=int, default=0, metavar="N", help="episode demo_N (default: 0)")
    vid.add_argument("--out", type=Path, required=True, metavar="EP.mp4", help="the video to write")
    vid.add_argument("--fps", type=float, metavar="F",
                     help="frames per second (default: the recording rate; 2 for a planner file's poses)")
    vid.add_argument("--scale", type=int, default=2, metavar="K", help="crop enlargement (default: 2)")
    vid.set_defaults(func=run_video)

    con = actions.add_parser("consolidate", help="(re)build PATH from its PATH.parts/ shards",
                             description="Rebuild the single episode file from the per-episode shards that a "
                                         "killed or parallel collection left in PATH.parts/ (and the episodes "
                                         "already in PATH).",
                             **examples("workbench dataset consolidate runs/demo/demos.h5 --remove-parts"))
    con.add_argument("path", type=Path, metavar="PATH", help="episode file (.h5)")
    con.add_argument("--remove-parts", action="store_true", help="delete the shards once they are in PATH")
    con.set_defaults(func=run_consolidate)

    spl = actions.add_parser("split", help="write robomimic's /mask/train and /mask/valid (a held-out set)",
                             description="Hold out a fraction of the episodes as robomimic's split_train_val.py "
                                         "does: /mask/valid and /mask/train, arrays of episode names. Training "
                                         "(`workbench train`) then holds out /mask/valid instead of drawing its "
                                         "own; robomimic's tools read them as the filter keys 'train' and 'valid'.",
                             **examples("workbench dataset split runs/demo/demos.h5 --valid 0.25 --seed 0"))
    spl.add_argument("path", type=Path, metavar="PATH", help="episode file (.h5), rewritten atomically")
    spl.add_argument("--valid", type=float, default=0.1, metavar="F",
                     help="fraction of the episodes to hold out (default: 0.1; at least one)")
    spl.add_argument("--seed", type=arg_types.seed, default=0, help="seed of the draw (default: 0)")
    spl.set_defaults(func=run_split)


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


def run_video(args: argparse.Namespace) -> int:
    from learners.episodes.read import first_line
    from workbench.cli.paths import input_file, number, output_file
    from workbench.viz.episode_video import episode_video

    input_file(args.path, "PATH", "record episodes with `workbench collect` or `workbench teleop`")
    if args.out.suffix.lower() != ".mp4":
        raise UserError(f"--out {args.out}: write the video as .mp4 (e.g. {args.out.with_suffix('.mp4')})")
    output_file(args.out, "--out", "episode.mp4")
    number(args.fps, "--fps", above=0)
    number(args.scale, "--scale", at_least=1, at_most=8)
    try:
        out, frames, fps = episode_video(args.path, args.episode, args.out, fps=args.fps, scale=args.scale)
    except IndexError as err:
        raise UserError(str(err)) from None
    except OSError as err:
        if err.filename is not None:
            raise
        raise UserError(f"{args.path}: episode {args.episode} cannot be read ({first_line(err)}): the file is "
                        f"damaged; `workbench dataset validate {args.path}` names what") from None
    print(f"wrote {out} ({frames} frames at {fps:g} frames/s, {frames / fps:.1f} s)")
    return 0


def run_consolidate(args: argparse.Namespace) -> int:
    from learners.episodes.store import EpisodeStore
    from workbench.text import plural

    store = EpisodeStore(args.path)
    n = store.consolidate(remove_parts=args.remove_parts)
    print(f"wrote {args.path}: {plural(n, 'episode')}" + (f" (removed {store.parts_dir})" if args.remove_parts
                                                          and not store.parts_dir.exists() else ""))
    return 0


def run_split(args: argparse.Namespace) -> int:
    from learners.episodes.masks import split_masks, write_masks
    from learners.episodes.read import demo_names, open_episode_file
    from workbench.cli.paths import input_file, number

    input_file(args.path, "PATH", "record episodes with `workbench collect` or `workbench teleop`")
    number(args.valid, "--valid", at_least=0, at_most=0.99)
    with open_episode_file(args.path) as f:
        names = demo_names(f["data"])
    masks = split_masks(names, args.valid, args.seed)
    write_masks(args.path, masks)
    print(f"wrote {args.path}: mask/train {len(masks['train'])} episodes, mask/valid {len(masks['valid'])} "
          f"({', '.join(masks['valid']) or 'none'})")
    return 0
