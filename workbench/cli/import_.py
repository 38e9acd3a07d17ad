"""`workbench import lerobot`: a LeRobot dataset (v3.0 layout) -> an HDF5 episode file (docs/interop.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

from workbench.cli.export import format_commands
from workbench.cli.help import examples


def register(sub: argparse._SubParsersAction) -> None:
    formats = format_commands(sub, "import", "read another tool's dataset into an episode file (a LeRobot dataset)",
                              "Read another tool's dataset into an HDF5 episode file (docs/interop.md).",
                              "workbench import lerobot runs/demo_lerobot --out runs/demo_back.h5")
    le = formats.add_parser(
        "lerobot", help="a LeRobot dataset, v3.0 layout",
        description="Read a LeRobot v3.0 dataset into the episode format: ours (`workbench export lerobot`: "
                    "joints, actions, forces and attributes exactly, images within video compression) or one "
                    "recorded elsewhere with observation.state of 6 joints, an action of 6 and a camera "
                    "(observation.images.*), which is centre-cropped to a square and resized to the 130x130 crop. "
                    "What a foreign dataset lacks (depth, the wrist wrench, the master, the bowl) is filled in "
                    "as docs/interop.md says, so the file trains the DCAE + LSTM.",
        **examples("workbench import lerobot runs/demo_lerobot --out runs/demo_back.h5",
                   "workbench import lerobot ~/datasets/my_ur5 --camera observation.images.top --out runs/ur5.h5",
                   "workbench train dcae --data runs/ur5.h5 --out runs/ur5_dcae.pt"))
    le.add_argument("dataset", type=Path, metavar="DIR", help="the dataset folder (with meta/info.json)")
    le.add_argument("--out", type=Path, required=True, metavar="OUT.h5", help="the episode file to write")
    le.add_argument("--camera", metavar="KEY",
                    help="the camera feature (default: observation.images.kinect, else the first camera)")
    le.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    le.set_defaults(func=run_lerobot)


def run_lerobot(args: argparse.Namespace) -> int:
    from workbench.cli.paths import output_file
    from workbench.interop.lerobot_import import check_out_file, import_lerobot
    from workbench.text import plural

    check_out_file(args.out, args.overwrite)
    output_file(args.out, "--out", "imported.h5")
    result = import_lerobot(args.dataset, args.out, overwrite=args.overwrite, camera=args.camera)
    shape = "x".join(str(n) for n in result.camera_shape[:2])
    resized = "" if result.camera_shape[:2] == (130, 130) else f", {shape} resized to 130x130"
    print(f"wrote {result.out}: {plural(result.episodes, 'episode')}, {plural(result.frames, 'frame')} "
          f"(camera {result.camera}{resized}) [{result.seconds:.1f} s]")
    if result.foreign:
        print("note: a dataset recorded elsewhere: no depth (0 = no reading), no wrist wrench (zeros) or master "
              "unless it has them, default bowl attributes; docs/interop.md lists them")
    return 0
