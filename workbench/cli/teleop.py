"""`workbench teleop`: drive the master with a keyboard, a SpaceMouse or the scripted operator."""

from __future__ import annotations

import argparse
from pathlib import Path

from learners.episodes.spec import DEFAULT_RATE_HZ
from workbench.cli.cell_options import add_cell_options, cell_config_from_args
from workbench.cli.help import examples
from workbench.cli.parts import add_remove_parts, shards_line
from workbench.cli.paths import input_file, number, output_file, require_display
from workbench.cli.safety_options import add_force_limit, safety_from_args
from workbench.errors import UserError

DEVICES = ("keyboard", "spacemouse", "scripted", "replay")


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


def _device(args, cell, window):
    from workbench.teleop.devices import KeyboardDevice, ReplayDevice
    from workbench.teleop.scripted import ScriptedOperator

    force = {} if args.force is None else {"force": args.force}  # each device has its own default
    if args.device == "keyboard":
        return KeyboardDevice(event_source=window.keyboard_events, view_axes=window.view_axes, announce=False,
                              **force)
    if args.device == "spacemouse":
        from workbench.teleop.spacemouse import SpaceMouseDevice

        keys = {} if window is None else {"event_source": window.keyboard_events, "view_axes": window.view_axes}
        return SpaceMouseDevice(**force, **keys)
    if args.device == "replay":
        return ReplayDevice(args.replay)
    return ScriptedOperator.for_cell(cell, cell.config.seed)


def _video_path(base: Path, episode: int, episodes: int) -> Path:
    return base if episodes == 1 else base.with_name(f"{base.stem}_{episode:02d}{base.suffix}")


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    if args.episodes < 1:
        raise UserError(f"--episodes must be at least 1 (got {args.episodes})")
    if args.device == "replay" and args.replay is None:
        raise UserError("--device replay needs --replay LOG.json (a log written by --device-log)")
    people = args.device in ("keyboard", "spacemouse")
    gui = args.gui or (people and not args.headless)
    if args.device == "keyboard" and not gui:
        raise UserError("the keyboard is read from the PyBullet window: drop --headless, or use --device scripted")
    number(args.rate, "--rate", above=0)
    number(args.max_seconds, "--max-seconds", at_least=1.0 / args.rate)  # at least one recorded frame
    safety = safety_from_args(args)
    from workbench.teleop.bilateral import BilateralConfig  # imports the simulator: not at --help time

    number(args.force, "--force", above=0)
    if args.force is not None and people:
        from workbench.teleop.devices import KeyboardDevice

        lo, hi = KeyboardDevice.FORCE_RANGE
        if not lo <= args.force <= hi:
            raise UserError(f"--force {args.force:g} is outside {lo:g}-{hi:g} N: above {hi:g} N a held key reaches "
                            "the workspace's edge within a second and the spoon starts to turn")
    input_file(args.replay, "--replay", "record one with --device-log LOG.json")
    base = cell_config_from_args(args)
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

    from learners.episodes.store import EpisodeStore
    from workbench.data.env_args import env_args_from_cell
    from workbench.progress import SimTimeBar
    from workbench.sim.cell import ScoopCell
    from workbench.teleop.devices import DeviceLog
    from workbench.teleop.overlay import TeleopOverlay
    from workbench.teleop.pacing import RealTimePacer
    from workbench.teleop.session import record_demonstration
    from workbench.text import plural
    from workbench.viz.cell_video import DemoVideo

    store = EpisodeStore(args.out, env_args_from_cell(base, rate_hz=args.rate))
    source = {"keyboard": "teleop", "spacemouse": "teleop"}.get(args.device, args.device)  # scripted, replay
    if source == "replay":  # keyed by the log's content: the same log replayed in the same cell is stored once
        from workbench.teleop.devices import ReplayDevice

        log_digest = ReplayDevice(args.replay).digest[:16]
    for k in range(args.episodes):
        config = replace(base, seed=base.seed + k)
        key = f"{source}/{config.position_name}/{config.bowl}/{config.volume}/seed{config.seed}"
        if source == "replay":
            key = f"{key}/log{log_digest}"
        if source != "teleop" and store.has(key):
            print(f"[{k + 1}/{args.episodes}] {key}: already recorded, skipped")
            continue
        window = None
        with ScoopCell(config) as cell:  # the physics: a DIRECT world; people watch a window's copy of it
            try:
                if gui:
                    from workbench.sim.gui import TeleopWindow
                    from workbench.teleop.devices import KeyMap

                    if args.device == "keyboard":
                        print(KeyMap().describe(), flush=True)
                    print("    opening the PyBullet window (~20 s; PyBullet's own key shortcuts are off in it) ...",
                          flush=True)
                    window = TeleopWindow(cell)
                device = _device(args, cell, window)
                hooks = []
                video = None
                if args.record is not None:
                    video = DemoVideo(_video_path(args.record, k, args.episodes), caption=f"{args.device} {key}")
                    hooks.append(video.on_step)
                pacer = None
                if people and not args.no_pacing:
                    pacer = RealTimePacer(log=lambda line: print(f"    {line}", flush=True))
                    dt = config.physics.time_step
                if window is not None:
                    help_lines = device.keymap.describe_lines() if hasattr(device, "keymap") else [
                        "SPACE: emergency stop (hold)    ENTER or X: finish    1/2/3, V: views"]
                    status = [pacer.status] if pacer is not None else []
                    if hasattr(device, "status"):
                        status.append(device.status)
                    hooks.append(TeleopOverlay(window, help_lines, status, hud_file=args.hud_file).on_step)
                if pacer is not None:  # last: sleeps until the wall clock catches up with the physics
                    hooks.append(lambda _cell, _controller, t, pacer=pacer, dt=dt: pacer.pace(t + dt))
                log = DeviceLog(args.device) if args.device_log else None
                print(f"[{k + 1}/{args.episodes}] {key}: recording{' with video' if video else ''}"
                      f"{' in real time' if pacer else ''} ...", flush=True)
                # A person at the keyboard sees the window; a scripted run (30 s with a video) gets a bar.
                bar = SimTimeBar("    recording", args.max_seconds, disable=args.no_progress or people)
                hooks.append(lambda _cell, _controller, t, bar=bar: bar.update_to(t))
                try:
                    demo = record_demonstration(cell, device, record_hz=args.rate, max_seconds=args.max_seconds,
                                                hooks=hooks, device_log=log,
                                                controller_config=BilateralConfig(safety=safety))
                finally:
                    bar.close()
                    if video is not None:
                        video.close()
            finally:
                if window is not None:
                    window.close()
        if pacer is not None:
            demo.notes.append(pacer.summary())
            print(f"    {pacer.summary()}")
        if source == "teleop":
            key = f"{key}/{len(store)}"  # people repeat the same cell: keep every take
        attrs = {"bowl": config.bowl, "volume": config.volume, "position": config.position_name,
                 "bowl_xy": config.resolved_bowl_xy, "seed": config.seed, "source": source,
                 "success": demo.outcome.success, "grains_scooped": demo.outcome.in_spoon}
        store.put(key, demo.obs, demo.actions, attrs)
        o = demo.outcome
        print(f"    {'success' if o.success else 'failure'}: {o.in_spoon} grains in the spoon, {o.spilled} spilled, "
              f"{demo.num_frames} frames over {demo.duration:.1f} s; peak reflected force "
              f"{abs(demo.reflected[:, 2]).max():.1f} N")
        if video is not None:
            print(f"    wrote video {video.path}")
        if log is not None:
            log_path = _video_path(args.device_log, k, args.episodes)
            log.save(log_path)
            print(f"    wrote device log {log_path}")
    store.consolidate(remove_parts=args.remove_parts)
    print(f"wrote {args.out} ({plural(len(store), 'episode')})")
    note = shards_line(args.out, args.remove_parts)
    if note:
        print(note)
    return 0
