"""`workbench run`: execute one scoop with the learned, planner or hybrid policy."""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from workbench.cli.cell_options import add_cell_options, cell_config_from_args
from workbench.cli.help import examples
from workbench.cli.learner_options import add_learner, check_learner
from workbench.cli.paths import input_file, number, output_file, require_display
from workbench.cli.safety_options import add_executor, add_force_limit, safety_from_args
from workbench.errors import UserError
from workbench.execution.build import POLICIES
from workbench.execution.gate import GATED_POLICIES, GATES
from workbench.execution.learned import DEFAULT_HORIZON_S
from workbench.execution.loop import LoopConfig
from workbench.execution.replay import REPLAY_SIGNALS

_IMPORTED = time.monotonic()


def seconds_since_start() -> float:
    """Wall seconds since this process started (Linux's /proc), else since this module was imported."""
    try:
        start_ticks = int(Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19])
        uptime = float(Path("/proc/uptime").read_text().split()[0])
        return max(0.0, uptime - start_ticks / os.sysconf("SC_CLK_TCK"))
    except (OSError, ValueError, IndexError):
        return time.monotonic() - _IMPORTED


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="execute a scoop with the learned, planner or hybrid policy; print the outcome",
                       description="Sense -> predict -> act in real time; print success, grains, duration, ticks "
                                   "under each policy and the switches; write a JSON log.",
                       **examples("workbench run --policy planner --position s4 --record runs/run_p4/p4.mp4",
                                  "workbench run --policy hybrid --lstm runs/demo/lstm.pt --position s4 "
                                  "--log runs/h4.json",
                                  "workbench run --policy learned --lstm runs/demo/lstm.pt --bowl-xy 0.52,0.03",
                                  "workbench run --policy replay --data runs/demo/demos.h5 --episode 0",
                                  "workbench run --policy lerobot --pretrained runs/lerobot/act_demo_s1 --position s1"
                                  "   # in LeRobot's environment (docs/interop.md)"))
    p.add_argument("--policy", choices=(*POLICIES, "replay"), required=True,
                   help="learned (DCAE + LSTM), planner (perceive, plan, follow), hybrid (learned while "
                        "confident, then the planner), retarget (a demonstrated scoop moved to the bowl), lerobot (a "
                        "LeRobot policy, ACT or Diffusion Policy: --pretrained), or replay "
                        "(a recorded episode's motion, open loop: "
                        "--data, --episode)")
    p.add_argument("--pretrained", type=Path, metavar="DIR",
                   help="lerobot: the LeRobot policy (a lerobot-train output folder or its "
                        "checkpoints/<step>/pretrained_model), trained on `workbench export lerobot` output")
    p.add_argument("--data", type=Path, metavar="DEMOS.h5", help="replay: the episode file")
    p.add_argument("--episode", metavar="N|KEY",
                   help="replay: the episode (N of demo_N, or its key); it runs in its own world (bowl, volume, "
                        "position, seed), except for cell options given other than their defaults")
    p.add_argument("--replay-joints", choices=REPLAY_SIGNALS, default=REPLAY_SIGNALS[0],
                   help="replay: the recorded joints to play (default %(default)s, the slave's)")
    p.add_argument("--gate", choices=GATES, default=None,
                   help="what hands the hybrid over to the planner: confidence (the learned signals; the default), "
                        "placement (the bowl > 2 cm from every demonstration), both, payload (neither), or risk (the "
                        "learned risk model beside the LSTM, `workbench eval risk`); force and protective stops hand "
                        "over in every mode, and an empty spoon at the learned scoop's "
                        "end (weighed on the wrist F/T) is scooped again by the planner")
    p.add_argument("--dcae", type=Path, help="DCAE checkpoint (default: the one the LSTM was trained with)")
    p.add_argument("--lstm", type=Path, help="LSTM checkpoint (learned and hybrid)")
    p.add_argument("--record", type=Path, metavar="RUN.mp4", help="write a video of the run")
    p.add_argument("--log", type=Path, metavar="RUN.json", help="JSON log (default: next to --record, or run.json)")
    p.add_argument("--gui", action="store_true", help="watch in the PyBullet window")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (it goes to stderr)")
    p.add_argument("--tick-hz", type=float, default=LoopConfig.tick_hz,
                   help="control loop rate (default %(default)g Hz)")
    p.add_argument("--policy-hz", type=float, default=LoopConfig.policy_hz,
                   help="prediction rate (default %(default)g Hz, the data's)")
    p.add_argument("--max-seconds", type=float, default=LoopConfig.max_seconds,
                   help="longest run (default %(default)g s)")
    p.add_argument("--horizon", type=float, default=DEFAULT_HORIZON_S,
                   help="seconds the learned policy runs (default %(default)g)")
    add_force_limit(p)
    add_learner(p)
    add_executor(p)
    add_cell_options(p, free_placement=True)
    p.set_defaults(func=run)


def _replayed(args: argparse.Namespace):
    """The recorded motion and its world, with the cell options given other than their defaults on top."""
    from dataclasses import replace

    from workbench.execution.replay import load_recorded_motion
    from workbench.sim.cell import CellConfig

    if args.data is None or args.episode is None:
        raise UserError("the replay policy needs --data DEMOS.h5 and --episode N (see `workbench dataset info`)")
    input_file(args.data, "--data", "record one with `workbench collect` or `workbench teleop`")
    motion = load_recorded_motion(args.data, args.episode, args.replay_joints)
    given = cell_config_from_args(args)
    changed = {k: getattr(given, k) for k in ("bowl", "volume", "seed", "renderer")
               if getattr(args, k) != getattr(CellConfig, k)}
    if args.position or args.grid_cell or getattr(args, "bowl_xy", None):
        changed.update(position=given.position, grid_cell=given.grid_cell, bowl_xy=given.bowl_xy)
    return motion, replace(motion.cell_config, **changed) if changed else motion.cell_config


def run(args: argparse.Namespace) -> int:
    if args.policy == "replay":
        motion, config = _replayed(args)
    else:
        if args.data is not None or args.episode is not None:
            raise UserError(f"--data and --episode are for the replay policy, not {args.policy}: leave them out")
        motion, config = None, cell_config_from_args(args)
    for flag in ("--tick-hz", "--policy-hz", "--max-seconds"):
        number(getattr(args, flag[2:].replace("-", "_")), flag, above=0)
    number(args.horizon, "--horizon", at_least=0)
    safety = safety_from_args(args)
    if args.gate is not None and args.policy not in GATED_POLICIES:
        raise UserError(f"--gate applies to the hybrid policy, not to {args.policy}: leave it out")
    if args.pretrained is not None and args.policy != "lerobot":
        raise UserError(f"--pretrained is for the lerobot policy, not {args.policy}: leave it out")
    if args.policy == "lerobot":
        if args.pretrained is None:
            raise UserError("the lerobot policy needs --pretrained DIR (train one with `lerobot-train` on "
                            "`workbench export lerobot` output; docs/interop.md)")
        if args.lstm is not None or args.dcae is not None:
            raise UserError("--lstm and --dcae are for the learned and hybrid policies, not lerobot: leave them out")
    elif args.policy not in ("planner", "replay") and args.lstm is None:
        raise UserError(f"the {args.policy} policy needs --lstm LSTM.pt (train one with `workbench train lstm`)")
    for name in ("dcae", "lstm"):
        input_file(getattr(args, name), f"--{name}", f"train it with `workbench train {name}`")
    check_learner(args.learner, args.lstm)
    if args.gui:
        require_display("run --gui", "drop --gui (the run is headless by default; --record VIDEO.mp4 films it)")
    if args.record is not None:
        output_file(args.record, "--record", "run.mp4")
    log_path = output_file(args.log or (args.record.with_suffix(".json") if args.record else Path("run.json")),
                           "--log", "run.json")
    from workbench.execution.build import make_policy
    from workbench.execution.loop import run_episode
    from workbench.progress import SimTimeBar
    from workbench.sim.cell import ScoopCell
    from workbench.text import plural, xy_m
    from workbench.viz.cell_video import RunVideo

    loop = LoopConfig(tick_hz=args.tick_hz, policy_hz=args.policy_hz, max_seconds=args.max_seconds,
                      safety=safety, executor=args.executor)
    with ScoopCell(config, gui=args.gui) as cell:
        settle_s = cell.sim_time
        if motion is not None:
            from workbench.execution.replay import ReplayPolicy

            policy = ReplayPolicy(motion, period_s=1.0 / args.policy_hz)
        else:
            from workbench.data.lerobot_names import task_of

            policy = make_policy(args.policy, cell.camera, args.dcae, args.lstm, horizon_s=args.horizon,
                                 gate=args.gate, pretrained=args.pretrained, task=task_of(config.bowl, config.volume))
        video = RunVideo(args.record, caption=f"{args.policy} {config.position_name}") if args.record else None
        bar = SimTimeBar(f"{args.policy} at {config.position_name}" + (" (recording)" if video else ""),
                         args.max_seconds, disable=args.no_progress)
        hooks = [lambda _cell, t, _action: bar.update_to(t)] + ([video.on_tick] if video else [])
        try:
            result = run_episode(cell, policy, loop, hooks=hooks)
        finally:
            bar.close()
            policy.close()
            if video is not None:
                video.close()
        result.info["bowl_xy_true"] = list(cell.bowl_xy)
        if motion is not None:
            result.info["replay"] = {"data": str(args.data), "episode": motion.name, "key": motion.key,
                                     "joints": motion.signal, "recorded_grains": motion.grains_scooped,
                                     "recorded_success": motion.success}
        if "estimate" in result.info:
            est = result.info["estimate"]["xy"]
            result.info["perception_error_m"] = float(((est[0] - cell.bowl_xy[0]) ** 2
                                                       + (est[1] - cell.bowl_xy[1]) ** 2) ** 0.5)
        simulated = cell.sim_time
    wall = seconds_since_start()
    result.info["real_time"] = {"simulated_s": simulated, "settle_s": settle_s, "loop_s": result.duration,
                                "outcome_s": simulated - settle_s - result.duration, "command_wall_s": wall,
                                "command_factor": simulated / wall, "loop_factor": result.real_time_factor}
    result.save_json(log_path)
    o = result.outcome
    print(f"{'success' if o.success else 'failure'}: {o.in_spoon} grains in the spoon, {o.spilled} spilled; "
          f"{result.duration:.1f} s; ticks {json.dumps(result.ticks_by_policy)}; "
          f"sense-predict-act {result.latency_ms['mean']:.1f} ms mean; real-time factor {result.real_time_factor:.2f}")
    rt = result.info["real_time"]
    print(f"  real time: {rt['command_factor']:.2f}x for the whole command ({simulated:.1f} s simulated: "
          f"settling {settle_s:.1f} s, loop {result.duration:.1f} s, lift and hold {rt['outcome_s']:.1f} s; "
          f"{wall:.1f} s of wall time since the command started); the loop alone {result.real_time_factor:.2f}x")
    sf = result.safety
    print(f"  wrist force: peak {sf['peak_force']:.0f} N, {sf['time_above_limit']:.3f} s above "
          f"{sf['force_limit']:g} N, "
          f"{plural(len(sf['protective_stops']), 'protective stop')}"
          f"{' (ended the run: a failure)' if sf['stopped'] else ''}")
    if "gate" in result.info:
        g = result.info["gate"]
        print(f"  gate: {g['mode']}" + ("" if g["mode"] in ("placement", "payload") else
              f", learned risk above {g['risk_threshold']:.3g}" if g["mode"] == "risk" else
              f", margin {g['margin']:g}x, persistence {g['persistence']}, "
              f"signals {'all' if g['signals'] is None else '+'.join(g['signals'])} (from {g['source']})"))
    if "payload_n" in result.info:
        print(f"  payload weighed at the learned scoop's end: {1000 * result.info['payload_n']:.1f} mN")
    for s in result.switches:
        print(f"  switch at t={s['t']:.1f} s: {s['from_policy']} -> {s['to_policy']}: {s['reason']}")
    if "perception_error_m" in result.info:
        print(f"  perceived bowl {result.info['estimate']['bowl']} at {xy_m(result.info['estimate']['xy'])}, "
              f"error {result.info['perception_error_m'] * 1000:.1f} mm")
    if "failure" in result.info:
        print(f"  planner: {result.info['failure']}")
    if motion is not None:
        print(f"  recorded: {motion.grains_scooped} grains ({'success' if motion.success else 'failure'}), "
              f"{motion.name} ({motion.key}) of {args.data}")
    if video is not None:
        print(f"wrote {args.record}")
    print(f"wrote {log_path}")
    return 0
