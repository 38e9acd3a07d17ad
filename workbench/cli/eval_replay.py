"""`workbench eval replay`: replay every successful recorded episode in its own world, open loop."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from workbench.cli.help import examples
from workbench.cli.paths import input_file, output_dir
from workbench.cli.safety_options import add_executor
from workbench.execution.loop import LoopConfig
from workbench.execution.replay import REPLAY_SIGNALS


def register(actions: argparse._SubParsersAction) -> None:
    p = actions.add_parser(
        "replay", help="replay recorded successful demonstrations through the executor: do they succeed again?",
        description="Play every successful episode of the files open loop (`run --policy replay`) in the world it "
                    "was recorded in, through the execution path every policy takes; report success (Wilson 95 %%), "
                    "grains against the recording, peak force and protective stops. Writes OUT/report.md, "
                    "results.json, replay.png and provenance.json (command, commit, machine). Resumable: finished "
                    "episodes are kept.",
        **examples("workbench eval replay --data runs/demo/demos.h5 --out runs/replay --workers 2",
                   "workbench eval replay --data runs/paper/demos.h5 --executor servo --out runs/replay_servo"))
    p.add_argument("--data", type=Path, nargs="+", required=True, metavar="DEMOS.h5", help="episode files")
    p.add_argument("--joints", choices=REPLAY_SIGNALS, default=REPLAY_SIGNALS[0],
                   help="the recorded joints to play (default %(default)s, the slave's)")
    add_executor(p)
    p.add_argument("--tick-hz", type=float, default=LoopConfig.tick_hz,
                   help="control ticks per second (default %(default)g; the servo executor steps its target at it)")
    p.add_argument("--workers", type=int, default=1, help="parallel processes (default: 1)")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from workbench.eval.replay import replay_episodes, write_report
    from workbench.provenance import PROVENANCE, append_session, command_line, git_state

    for path in args.data:
        input_file(path, "--data", "record demonstrations with `workbench collect`")
    out = output_dir(args.out, "--out")
    started, code = time.perf_counter(), git_state()
    rows = replay_episodes(args.data, out, executor=args.executor, tick_hz=args.tick_hz, joints=args.joints,
                           workers=args.workers, progress=tqdm)
    append_session(out, time.perf_counter() - started, code, workers=args.workers, episodes=len(rows))
    for path in [*write_report(rows, out, command_line()), out / PROVENANCE]:
        print(f"wrote {path}")
    print((out / "report.md").read_text())
    return 0
