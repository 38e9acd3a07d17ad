"""`workbench export lerobot`: HDF5 episode files -> a LeRobot dataset (v3.0 layout, docs/interop.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

from workbench.cli.help import examples


def format_commands(sub: argparse._SubParsersAction, name: str, help: str, description: str,
                    example: str) -> argparse._SubParsersAction:
    """`workbench export|import FORMAT ...`: the command `name` and its subparsers, one per format."""
    p = sub.add_parser(name, help=help, description=description, **examples(example))
    return p.add_subparsers(dest="format", metavar="FORMAT", required=True)


def register(sub: argparse._SubParsersAction) -> None:
    formats = format_commands(sub, "export", "write episode files in another tool's format (a LeRobot dataset)",
                              "Write HDF5 episode files in another tool's format (docs/interop.md).",
                              "workbench export lerobot runs/demo/demos.h5 --out runs/demo_lerobot")
    le = formats.add_parser(
        "lerobot", help="a LeRobot dataset, v3.0 layout (parquet + H.264 video)",
        description="Write the episodes of IN.h5 (in order, several files one after another) as one LeRobot "
                    "dataset in LeRobot's v3.0 layout: meta/info.json, meta/stats.json, meta/tasks.parquet, "
                    "meta/episodes/, data/ (joints, actions, master joints, wrist wrench, depth as 16-bit PNG, "
                    "the episode's bowl / volume / position / success) and videos/observation.images.kinect/ "
                    "(the RGB crops, H.264 yuv420p). Every input is validated first. Written to a temporary "
                    "folder and renamed, so an interrupted export leaves nothing behind.",
        **examples("workbench export lerobot runs/demo/demos.h5 --out runs/demo_lerobot",
                   "workbench export lerobot runs/demo/demos.h5 --out runs/demo_lerobot_train --no-depth",
                   "# for lerobot-train (ACT, Diffusion Policy: neither reads depth)",
                   "workbench export lerobot runs/dev/exp1.h5 runs/dev/exp2.h5 --out runs/lerobot --overwrite",
                   "workbench import lerobot runs/demo_lerobot --out runs/demo_back.h5",
                   "# and back"))
    le.add_argument("inputs", type=Path, nargs="+", metavar="IN.h5", help="HDF5 episode files")
    le.add_argument("--out", type=Path, required=True, metavar="DIR", help="the dataset folder to write")
    le.add_argument("--fps", type=int, metavar="N",
                    help="frames per second (default: the recording rate of the first file, 10 Hz)")
    le.add_argument("--video-scale", type=int, default=2, metavar="K",
                    help="store the RGB crops K times enlarged (nearest-neighbour) so that yuv420p's half-resolution "
                         "colour keeps every crop pixel (default: 2, 44-45 dB PSNR; 1: 130x130, ~34.5 dB)")
    le.add_argument("--no-depth", dest="depth", action="store_false",
                    help="leave the depth maps out (observation.depth): LeRobot 0.4.4's loader decodes every column "
                         "of the frames an action chunk queries, so with depth a LeRobot training spends most of its "
                         "time loading (ACT, 100 steps on CPU: 25 min with depth, 4 min without; docs/interop.md); "
                         "an import of such an export has no depth reading")
    le.add_argument("--overwrite", action="store_true", help="replace a non-empty --out folder")
    le.set_defaults(func=run_lerobot)


def _mb(path: Path) -> str:
    return f"{path.stat().st_size / 1e6:.1f} MB"


def run_lerobot(args: argparse.Namespace) -> int:
    from workbench.cli.paths import input_file, number, output_dir
    from workbench.interop.lerobot_export import export_lerobot
    from workbench.interop.lerobot_format import check_out_dir
    from workbench.text import plural

    for path in args.inputs:
        input_file(path, "IN.h5", "record episodes with `workbench collect` or `workbench teleop`")
    number(args.fps, "--fps", above=0)
    check_out_dir(args.out, args.overwrite)
    output_dir(args.out.parent, "--out")  # the dataset is staged beside DIR and renamed: its folder must take writes
    result = export_lerobot(args.inputs, args.out, fps=args.fps, overwrite=args.overwrite,
                            video_scale=args.video_scale, depth=args.depth)
    print(f"wrote {result.out}: LeRobot v3.0 dataset, {plural(result.episodes, 'episode')}, "
          f"{plural(result.frames, 'frame')} [{result.seconds:.1f} s]")
    for rel in result.files:
        print(f"  {rel} ({_mb(result.out / rel)})")
    return 0
