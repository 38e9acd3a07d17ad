"""One generated demonstration: draw a source, retarget it to the bowl, execute it through teleoperation's path,
store it when it succeeds (`workbench.data.generate_config` holds the configuration, `workbench.data.generate`
the runner and the report)."""

from __future__ import annotations

import os
import time
from dataclasses import replace

import numpy as np

from workbench.data.env_args import episode_attrs
from workbench.data.generate_config import GenerateConfig, GeneratedResult, GenerateTask, env_args
from workbench.errors import MissingFileError, UserError
from workbench.planning.retarget import Demonstration


def read_sources(sources) -> list[Demonstration]:
    """The successful demonstrations of the files ``sources``, with their joints (rad, at their rate), in uid order."""
    from learners.data import file_env_args, list_episodes, read_joints

    out = []
    for path in sources:
        rate = float(file_env_args(path).get("rate_hz", 10.0))
        for info in list_episodes([path]):
            if _is_source(info):
                out.append(Demonstration(info.uid, info.bowl, info.volume, tuple(info.bowl_xy), info.grains_scooped,
                                         True, read_joints(info).astype(float), rate))
    return sorted(out, key=lambda d: d.uid)


def _is_source(info) -> bool:
    """A successful recorded motion (a planner episode holds sampled poses, not a motion)."""
    return info.success and info.source != "planner"


def check_sources(config: GenerateConfig) -> None:
    """Refuse sources without a successful demonstration for one of the combinations asked for."""
    for path in config.sources:
        if not os.path.isfile(path):
            raise MissingFileError(f"the demonstrations file {path} does not exist: record one with "
                                   f"`workbench collect` or `workbench teleop`")
    from learners.data import list_episodes

    have = {(i.bowl, i.volume) for i in list_episodes(list(config.sources)) if _is_source(i)}  # attributes only
    missing = [f"{b}/{v}" for b, v in config.combinations() if (b, v) not in have]
    if missing:
        verb = "holds" if len(config.sources) == 1 else "hold"
        raise UserError(f"{', '.join(config.sources)} {verb} no successful {' or '.join(missing)} demonstration to "
                        f"transform: record some (`workbench collect`, `workbench teleop`), or pick the --bowl and "
                        f"--volume they have")


class GenerateWorker:
    """Makes generated demonstrations in one process: the sources read once, a planning world per bowl."""

    def __init__(self, config: GenerateConfig):
        from learners.episodes.store import EpisodeStore

        self.config = config
        self.sources = read_sources(config.sources)
        self.planners: dict = {}
        self.store = EpisodeStore(config.out, env_args(config))

    def _planner(self, bowl: str):
        from workbench.planning.scoop import ScoopPlanner

        if bowl not in self.planners:
            self.planners[bowl] = ScoopPlanner(bowl=bowl)
        return self.planners[bowl]

    def choose(self, task: GenerateTask) -> Demonstration:
        """The source for ``task``: drawn by its seed among the successes of its bowl and volume."""
        fitting = [d for d in self.sources if d.bowl == task.bowl and d.volume == task.volume]
        return fitting[int(np.random.default_rng(task.seed).integers(len(fitting)))]

    def run(self, task: GenerateTask) -> GeneratedResult:
        from workbench.planning.retarget import plan_retargeted
        from workbench.planning.scoop import ScoopPlanningError
        from workbench.sim.cell import CellConfig, ScoopCell
        from workbench.sim.layout import position_cell
        from workbench.teleop.follower import TrajectoryOperator
        from workbench.teleop.session import record_demonstration

        start = time.perf_counter()
        source = self.choose(task)
        result = GeneratedResult(task.key, task.position, task.bowl, task.volume, "", source.uid)
        cell_config = CellConfig(bowl=task.bowl, volume=task.volume, seed=task.seed, **position_cell(task.position))
        with ScoopCell(cell_config) as cell:
            try:
                scoop = plan_retargeted(self._planner(task.bowl), source, cell_config.resolved_bowl_xy,
                                        cell.slave.get_q(), seed=task.seed, slowdown=self.config.slowdown)
            except ScoopPlanningError as err:
                return replace(result, status=f"retarget: {err.stage}", reason=str(err),
                               seconds=time.perf_counter() - start)
            operator = TrajectoryOperator(cell.slave, scoop.trajectory, cell.config.physics.time_step)
            demo = record_demonstration(cell, operator, record_hz=self.config.rate_hz)
        peak = float(demo.safety.get("peak_force", 0.0))
        stops = len(demo.safety.get("protective_stops", []))
        result = replace(result, grains=int(demo.outcome.in_spoon), peak_force=round(peak, 2),
                         frames=demo.num_frames, retarget=scoop.summary())
        if not demo.outcome.success:  # the causes of compare's report (`workbench.eval.report.failure_cause`)
            status = "protective stop" if stops else ("missed" if demo.outcome.in_spoon == 0 else "too few grains")
            return replace(result, status=status, seconds=time.perf_counter() - start)
        retarget = {f"retarget_{k}": v for k, v in scoop.summary().items() if k != "demonstration"}
        attrs = episode_attrs(cell_config, demo.outcome, "generated", from_episode=source.uid, target=task.position,
                              **retarget)  # the generation's own attributes land in the episode's `extra`
        self.store.put(task.key, demo.obs, demo.actions, attrs)
        return replace(result, status="kept", seconds=time.perf_counter() - start)

    def close(self) -> None:
        for planner in self.planners.values():
            planner.close()
        self.planners.clear()
