"""`workbench scene`: build the cell and write what the Kinect sees, or open it in the GUI."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from workbench.cli.cell_options import add_cell_options, cell_config_from_args
from workbench.cli.help import examples
from workbench.cli.paths import output_dir, require_display
from workbench.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("scene", help="build the cell; write the Kinect RGB/depth crops and a third-person view",
                       description="Build the scooping cell headless and write rgb.png, depth.png (colour-mapped), "
                                   "rgbd.npz (raw arrays) and overview.png; or open it in PyBullet's GUI.",
                       **examples("workbench scene --bowl green --position s4 --out runs/scene",
                                  "workbench scene --bowl-xy 0.45,-0.05 --volume low --out runs/scene_xy",
                                  "workbench scene --gui   # needs a display"))
    add_cell_options(p, free_placement=True)
    p.add_argument("--out", type=Path, help="output folder (required unless --gui)")
    p.add_argument("--gui", action="store_true", help="open the PyBullet GUI on the same cell (needs a display)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if not args.gui and args.out is None:
        raise UserError("give --out DIR to write the images, or --gui to open the cell in a window")
    config = cell_config_from_args(args)
    if args.gui:
        require_display("scene --gui", "drop --gui and give --out DIR to write the images instead")
    else:
        output_dir(args.out)
    from workbench.sim.cell import ScoopCell
    from workbench.viz.scene import save_scene_images

    start = time.perf_counter()
    if args.gui:
        from workbench.sim.gui import run_gui_until_closed

        with ScoopCell(config, gui=True) as cell:
            print("PyBullet GUI open: close the window (or Ctrl-C) to quit.")
            run_gui_until_closed(cell)
        return 0
    with ScoopCell(config) as cell:
        paths = save_scene_images(cell, args.out)
        summary = cell.describe()
    print(f"cell: {summary['bowl']} bowl, {summary['volume']} volume ({summary['grains']} grains) at "
          f"{summary['position']} = ({summary['bowl_xy'][0]:.3f}, {summary['bowl_xy'][1]:.3f}) m, "
          f"seed {summary['seed']}, renderer {summary['renderer']}  [{time.perf_counter() - start:.1f} s]")
    for path in paths:
        print(f"wrote {path}")
    return 0
