"""The cell options shared by every command that builds a cell (scene, teleop, run, ...)."""

from __future__ import annotations

import argparse

from workbench.cli import arg_types
from workbench.sim.cell import CellConfig
from workbench.sim.layout import BOWL_NAMES, NAMED_POSITIONS, VOLUMES


def _xy(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not of the form X,Y in metres (e.g. 0.45,-0.05)") from None
    return x, y


def add_cell_options(parser: argparse.ArgumentParser, free_placement: bool = False) -> None:
    group = parser.add_argument_group("cell")
    group.add_argument("--bowl", choices=BOWL_NAMES, default=CellConfig.bowl, help="bowl (default: %(default)s)")
    group.add_argument("--volume", choices=VOLUMES, default=CellConfig.volume,
                       help="barley volume (default: %(default)s)")
    where = group.add_mutually_exclusive_group()
    where.add_argument("--position", choices=list(NAMED_POSITIONS), help="named bowl position (default: s1)")
    where.add_argument("--grid-cell", metavar="I,J", help="bowl at cell I,J of the 10x10 grid (0-based)")
    if free_placement:
        where.add_argument("--bowl-xy", metavar="X,Y", type=_xy, help="bowl anywhere on the table (metres)")
    group.add_argument("--seed", type=arg_types.seed, default=CellConfig.seed,
                       help="seed for grains, noise and operators (default: %(default)s)")
    group.add_argument("--renderer", choices=("auto", "egl", "tiny"), default=CellConfig.renderer,
                       help="camera renderer (default: auto = EGL on a GPU, TinyRenderer on the CPU)")


def cell_config_from_args(args: argparse.Namespace):
    """A validated CellConfig from the parsed options (ValueError with the fix on bad input)."""
    from workbench.sim.cell import CellConfig
    from workbench.sim.layout import parse_grid_cell

    grid = parse_grid_cell(args.grid_cell) if getattr(args, "grid_cell", None) else None
    return CellConfig(bowl=args.bowl, volume=args.volume, position=args.position, grid_cell=grid,
                      bowl_xy=getattr(args, "bowl_xy", None), seed=args.seed, renderer=args.renderer)
