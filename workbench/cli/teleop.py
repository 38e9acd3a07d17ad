"""`workbench teleop`: drive the master with a keyboard, a SpaceMouse or the scripted operator.

The options, checked before anything is built; the session is `workbench.data.recording`."""

from __future__ import annotations

import argparse
from pathlib import Path

from learners.episodes.spec import DEFAULT_RATE_HZ
from workbench.cli.cell_options import add_cell_options, cell_config_from_args
from workbench.cli.help import examples
from workbench.cli.parts import add_remove_parts, shards_line
from workbench.cli.paths import input_file, number, output_file, require_display
from workbench.cli.safety_options import add_force_limit, safety_from_args
from workbench.data.recording import DEVICES, PEOPLE, TeleopSettings, record_teleop
from workbench.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("teleop", help="bilateral teleoperation: record demonstrations (keyboard, SpaceMouse, scripted)",
                       description="Teleoperate the slave through the master with force feedback and record "
                                   "each demonstration (Kinect crops + joint angles) to HDF5.",
                       **examples("workbench teleop --device scripted --out runs/tele/demos.h5 --record "
                                  "runs/tele/demo.mp4 --position s3",
                                  "workbench teleop --device keyboard --volume low --out runs/tele/mine.h5 "
                                  "--device-log runs/tele/mine.json   # a window, real time; keys: the window's text",
                                  "xvfb-run -a workbench teleop --device keyboard --out runs/tele/x.h5   # a virtual "
                                  "display (docs/teleoperation.md)",
                                  "workbench teleop --device keyboard --force 8 --out runs/tele/mine.h5   # 18 cm/s "
                                  "per held key",
                                  "workbench teleop --device replay --replay runs/tele/log.json --out runs/tele/r.h5"))
    p.add_argument("--device", choices=DEVICES, default="scripted", help="master input (default: scripted)")
    p.add_argument("--replay", type=Path, metavar="LOG.json", help="device log to replay (--device replay)")
    p.add_argument("--out", type=Path, required=True, help="HDF5 episode file (appended to; resumable)")
    p.add_argument("--episodes", type=int, default=1, help="demonstrations to record (default: 1)")
    view = p.add_mutually_exclusive_group()
    view.add_argument("--headless", action="store_true", help="no window (the default for scripted and replay)")
    view.add_argument("--gui", action="store_true", help="PyBullet window (the default for keyboard and spacemouse)")
    p.add_argument("--record", type=Path, metavar="VIDEO.mp4", help="write a video of each demonstration")
    p.add_argument("--device-log", type=Path, metavar="LOG.json", help="save the device commands for --replay")
    p.add_argument("--rate", type=float, default=DEFAULT_RATE_HZ, help="recording rate in Hz (default: %(default)g)")
    p.add_argument("--max-seconds", type=float, default=60.0, help="longest demonstration (default: 60 s)")
    add_remove_parts(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar while recording (it goes to stderr)")
    add_force_limit(p)
    p.add_argument("--force", type=float,
                   help="keyboard: newtons per held key; SpaceMouse: at full deflection; 0.5-15 N (default: "
                        "4 N keyboard, 10 N SpaceMouse). Free speed = force / 45 N s/m: 4 N -> 9 cm/s; SHIFT "
                        "pushes 3x (at most 15 N). Translation turns the spoon < 2 deg over the whole range")
    p.add_argument("--hud-file", type=Path, metavar="HUD.txt",
                   help="also write the window's status text (time, reflected force, real-time factor, where the "
                        "spoon is) to this file every frame, for scripts and screen readers")
    p.add_argument("--no-pacing", action="store_true",
                   help="keyboard/SpaceMouse: run as fast as the physics allows instead of real time "
                        "(scripted and replay are never paced)")
    add_cell_options(p, free_placement=True)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.episodes < 1:
        raise UserError(f"--episodes must be at least 1 (got {args.episodes})")
    if args.device == "replay" and args.replay is None:
        raise UserError("--device replay needs --replay LOG.json (a log written by --device-log)")
    people = args.device in PEOPLE
    gui = args.gui or (people and not args.headless)
    if args.device == "keyboard" and not gui:
        raise UserError("the keyboard is read from the PyBullet window: drop --headless, or use --device scripted")
    number(args.rate, "--rate", above=0)
    number(args.max_seconds, "--max-seconds", at_least=1.0 / args.rate)  # at least one recorded frame
    safety = safety_from_args(args)
    number(args.force, "--force", above=0)
    if args.force is not None and people:
        from workbench.teleop.devices import KeyboardDevice

        lo, hi = KeyboardDevice.FORCE_RANGE
        if not lo <= args.force <= hi:
            raise UserError(f"--force {args.force:g} is outside {lo:g}-{hi:g} N: above {hi:g} N a held key reaches "
                            "the workspace's edge within a second and the spoon starts to turn")
    input_file(args.replay, "--replay", "record one with --device-log LOG.json")
    cell = cell_config_from_args(args)
    if gui:
        instead = {"keyboard": "use --device scripted (headless)",
                   "spacemouse": "add --headless, or use --device scripted"}.get(args.device, "drop --gui")
        require_display(f"teleop {'--device ' + args.device if people else '--gui'}", instead)
    if args.device == "spacemouse":  # before the window takes its ~20 s to open
        from workbench.teleop.spacemouse import import_hid

        import_hid()
    output_file(args.out, "--out", "demos.h5")
    for flag, path, example in (("--record", args.record, "demo.mp4"), ("--device-log", args.device_log, "log.json"),
                                ("--hud-file", args.hud_file, "hud.txt")):
        if path is not None:
            output_file(path, flag, example)

    from workbench.text import plural

    episodes = record_teleop(TeleopSettings(
        device=args.device, out=args.out, cell=cell, safety=safety, episodes=args.episodes, gui=gui,
        rate_hz=args.rate, max_seconds=args.max_seconds, force=args.force, replay=args.replay, record=args.record,
        device_log=args.device_log, hud_file=args.hud_file, pacing=not args.no_pacing,
        progress=not args.no_progress, remove_parts=args.remove_parts))
    print(f"wrote {args.out} ({plural(episodes, 'episode')})")
    note = shards_line(args.out, args.remove_parts)
    if note:
        print(note)
    return 0
