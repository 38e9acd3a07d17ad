"""The executor's cost: a scripted demonstration replayed open loop through the bilateral executor (the default:
the policy's target pushing the master through the force-reflecting controller every physics step) against the
stiff joint servo (`--executor servo`), in the same run. Figures: the loop's real-time factor under each, and the
grains each replay carried against the recording (the reason the bilateral executor is the default).
"""

from __future__ import annotations

import tempfile
from pathlib import Path


def _record(root: Path, seconds: float):
    import numpy as np

    from workbench.execution.replay import RecordedMotion
    from workbench.sim.cell import CellConfig, ScoopCell
    from workbench.teleop.scripted import ScriptedOperator
    from workbench.teleop.session import record_demonstration

    config = CellConfig(bowl="yellow", volume="high", position="s1", seed=3)
    with ScoopCell(config) as cell:
        demo = record_demonstration(cell, ScriptedOperator.for_cell(cell, 3), max_seconds=seconds)
    return RecordedMotion(np.asarray(demo.obs["joint_pos"], float), 10.0, config, "demo_0", "bench", "scripted",
                          bool(demo.outcome.success), demo.outcome.in_spoon)


def _replay(motion, executor: str) -> tuple[float, int]:
    from workbench.execution.loop import LoopConfig, run_episode
    from workbench.execution.replay import ReplayPolicy
    from workbench.sim.cell import ScoopCell

    with ScoopCell(motion.cell_config) as cell:
        result = run_episode(cell, ReplayPolicy(motion),
                             LoopConfig(executor=executor, max_seconds=motion.duration + 1.0))
    return result.real_time_factor, result.outcome.in_spoon


def run(quick: bool) -> list[dict]:
    with tempfile.TemporaryDirectory() as tmp:
        motion = _record(Path(tmp), 4.0 if quick else 20.0)
    bilateral_rtf, bilateral_grains = _replay(motion, "bilateral")
    servo_rtf, servo_grains = _replay(motion, "servo")
    return [
        {"figure": "replay loop real-time factor, bilateral executor (s1 yellow/high)", "value": bilateral_rtf,
         "unit": "x real time", "baseline": servo_rtf, "ratio": bilateral_rtf / servo_rtf,
         "goal": ">= 0.7x the stiff servo's", "met": bilateral_rtf >= 0.7 * servo_rtf,
         "notes": "baseline: the same replay through the stiff joint servo at 30 Hz ticks"},
        {"figure": "grains replayed, bilateral executor", "value": float(bilateral_grains), "unit": "grains",
         "baseline": float(servo_grains), "ratio": bilateral_grains / max(servo_grains, 1),
         "goal": "within 20 % of the recording", "met": abs(bilateral_grains - motion.grains_scooped)
         <= 0.2 * max(motion.grains_scooped, 1),
         "notes": f"recorded {motion.grains_scooped}; baseline: the stiff servo's replay"},
    ]
