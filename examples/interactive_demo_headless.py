"""User story: an interactive (teleoperated) demonstration, recorded headless to video.

The scripted operator drives the master through the same device interface a person uses with the
keyboard or a SpaceMouse; the slave follows and the contact force is fed back. For a person at the
keyboard, run `workbench teleop --device keyboard --gui --out demos.h5` instead.

    python examples/interactive_demo_headless.py runs/example_teleop
"""

from __future__ import annotations

import sys
from pathlib import Path

from learners.episodes.store import EpisodeStore
from workbench.data.env_args import env_args_from_cell
from workbench.sim.cell import CellConfig, ScoopCell
from workbench.teleop.scripted import ScriptedOperator
from workbench.teleop.session import record_demonstration
from workbench.viz.cell_video import DemoVideo

MAX_SECONDS = 30.0  # record_demonstration's default: the operator finishes a scoop in about 10 s


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    config = CellConfig(bowl="green", volume="high", position="s4", seed=11)
    print("recording a scripted demonstration with video (under a minute: rendering the frames is most of it)")
    with ScoopCell(config) as cell:
        # progress_s: a bar over simulated seconds, so the 40 s are not silent
        video = DemoVideo(out / "teleop.mp4", caption="scripted operator, green/high at s4", progress_s=MAX_SECONDS)
        demo = record_demonstration(cell, ScriptedOperator.for_cell(cell, seed=11), hooks=[video.on_step],
                                    max_seconds=MAX_SECONDS)
        video.close()
    store = EpisodeStore(out / "demos.h5", env_args_from_cell(config))
    store.put("example/s4/green/high", demo.obs, demo.actions,
              {"bowl": "green", "volume": "high", "position": "s4", "bowl_xy": config.resolved_bowl_xy,
               "seed": 11, "source": "scripted", "success": demo.outcome.success,
               "grains_scooped": demo.outcome.in_spoon})
    store.consolidate()
    print(f"{demo.outcome.in_spoon} grains scooped ({'success' if demo.outcome.success else 'failure'}), "
          f"{demo.num_frames} frames, peak reflected force {abs(demo.reflected[:, 2]).max():.1f} N")
    print(f"wrote {out / 'teleop.mp4'} and {out / 'demos.h5'}")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "runs/example_teleop"))
