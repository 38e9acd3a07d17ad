"""One grid cell of the plan dataset: build the cell, plan a scoop, re-check it, play it, record, store.

Wrist rotations. The UR5's last joint turns the spoon about its handle. The scoop is executed once
per cell, unrotated; at each recorded instant the wrist is turned kinematically to each rotation
angle (no physics step happens), the crop is rendered, and the joint is restored with its velocity,
so the barley sees one physical scoop. A rotated pose that collides with the bowl or table in the
planning world, or leaves the joint limits, is not recorded (reason "collision" / "limits").

Physics shortcut. Until the spoon's bounding box comes within `GRAIN_GAP` of the highest grain it
cannot touch the barley, so the scoop is played kinematically up to there (the arm is set to each
sample, no physics steps; F/T reads zero: no contact, and the inertial reaction of the 0.35 kg spoon
and sensor is ignored). From there on, one position target per control tick with physics stepping
in between, as in `workbench.planning.scoop.execute`. After the last sample the arm holds still for
`hold_seconds` and the grains in the spoon are counted (`workbench.sim.outcome.count_grains`): that
count is the episode's `grains_scooped`.
"""

from __future__ import annotations

import json
import time

import numpy as np

from workbench.data.plan_config import CellResult, PlanDatasetConfig
from workbench.errors import UserError
from workbench.sim.geometry import GRAIN_RADIUS
from workbench.sim.layout import parse_grid_name

GRAIN_GAP = 0.005  # m: physics starts when the spoon's bounding box comes this close to the highest grain


class CellWorker:
    """Does cells one after another in this process: one planner per bowl (made when a cell first needs
    it: its planning world has that bowl's shape), a fresh cell per task."""

    def __init__(self, config: PlanDatasetConfig):
        from learners.episodes.store import EpisodeStore

        self.config = config
        self.store = EpisodeStore(config.out, config.env_args())
        self.planners: dict = {}  # bowl name -> ScoopPlanner

    def planner(self, bowl: str):
        """The planner for `bowl` (made on first use)."""
        if bowl not in self.planners:
            from workbench.planning.scoop import ScoopPlanner

            self.planners[bowl] = ScoopPlanner(bowl=bowl)
        return self.planners[bowl]

    def close(self) -> None:
        for planner in self.planners.values():
            planner.close()
        self.planners.clear()

    def done(self, position: str) -> bool:
        cfg = self.config
        return all(self.store.has(cfg.episode_key(position, r)) for r in range(cfg.rotations))

    def run(self, task: tuple[str, float, float]) -> CellResult:
        """Do one cell (position name, bowl x, bowl y). A cell that cannot be built where asked (an extra
        position off the table or on an arm's base: `CellConfig` refuses it with a UserError) or whose scoop
        cannot be planned is reported with its reason, not fatal; any other exception is a bug and propagates."""
        from workbench.sim.cell import CellConfig

        position, x, y = task
        start = time.perf_counter()
        bowl, volume = self.config.combination(position)
        if self.done(position):
            return CellResult(position, "ok", skipped=True, bowl=bowl, volume=volume)
        try:
            cell_config = CellConfig(bowl=bowl, volume=volume, bowl_xy=(x, y), seed=self.config.cell_seed(position))
        except UserError as err:
            result = CellResult(position, "cell", f"{type(err).__name__}: {err}")
        else:
            result = self._run(position, cell_config)
        if result.status != "ok":
            result.rejected = {result.status: self.config.poses * self.config.rotations}
        result.seconds = time.perf_counter() - start
        result.bowl, result.volume = bowl, volume
        return result

    def _run(self, position: str, cell_config) -> CellResult:
        """Plan, re-check, play, record and store the cell `cell_config` (a `CellConfig`) at `position`."""
        from workbench.planning.collision import check_trajectory
        from workbench.planning.scoop import ScoopParams, ScoopPlanningError, true_barley_surface_z
        from workbench.sim.cell import ScoopCell

        cfg = self.config
        rng = np.random.default_rng(cell_config.seed)
        params = ScoopParams().varied(rng) if cfg.vary else ScoopParams()
        planner = self.planner(cell_config.bowl)
        planner.set_bowl(cell_config.bowl_xy)
        with ScoopCell(cell_config) as cell:
            if abs(cell.config.physics.time_step - planner.dt) > 1e-12:
                planner.dt = cell.config.physics.time_step
            surface = true_barley_surface_z(cell.grain_positions(), cell_config.bowl_xy, cell_config.bowl)
            t0 = time.perf_counter()
            try:
                plan = planner.plan(cell.slave.get_q(), params, surface_z=surface, seed=cell_config.seed)
            except ScoopPlanningError as err:
                return CellResult(position, err.stage, err.message)
            plan_seconds = time.perf_counter() - t0
            problems = check_trajectory(plan.trajectory, planner.world.is_valid, planner.limits, max_step=0.01)
            if problems:
                stage = "collision" if any("collision" in p for p in problems) else "limits"
                return CellResult(position, stage, "; ".join(problems))
            frames, rejected = self._play_and_record(cell, plan, planner)
            from workbench.sim.outcome import count_grains

            cell.step(int(round(cfg.hold_seconds / cell.config.physics.time_step)))
            outcome = count_grains(cell)
        kept = self._store(position, cell_config, plan, params, frames, outcome)
        return CellResult(position, "ok", kept=kept, rejected=rejected, success=outcome.success,
                          grains_scooped=outcome.in_spoon, plan_seconds=plan_seconds)

    def _play_and_record(self, cell, plan, planner) -> tuple[list[list[dict]], dict[str, int]]:
        """Execute the plan; at each recorded instant capture every wrist rotation. Returns frames per
        rotation and the rejected-image counts."""
        cfg = self.config
        traj = plan.trajectory
        k_total = len(traj)
        record_at = set(np.unique(np.linspace(0, k_total - 1, cfg.poses).round().astype(int)).tolist())
        # Kinematic until the spoon comes within GRAIN_GAP of the highest grain (it cannot touch any).
        grain_top = float(cell.grain_positions()[:, 2].max()) + GRAIN_RADIUS
        angles = cfg.rotation_angles()
        frames: list[list[dict]] = [[] for _ in angles]
        rejected: dict[str, int] = {}
        arm = cell.slave
        wrist = 5  # the last joint turns the spoon about its handle
        world, limits = planner.world, planner.limits
        kinematic = True
        for k, q in enumerate(traj.q):
            if kinematic:
                arm.reset_q(q)
                if arm.tool_aabb()[0][2] < grain_top + GRAIN_GAP:
                    kinematic = False  # from here on the spoon may touch barley: physics
                    arm.set_joint_states(q, traj.qd[k])
            if not kinematic:
                arm.set_target(q)
                cell.step(1)
            if k not in record_at:
                continue
            q_now = arm.get_q()
            wrist_angle, wrist_speed = arm.joint_state(wrist)
            ft = np.zeros(6) if kinematic else arm.read_ft()
            for r, offset in enumerate(angles):
                q_rot = q_now.copy()
                q_rot[5] += offset
                if not limits.contains(q_rot):
                    rejected["limits"] = rejected.get("limits", 0) + 1
                    continue
                if offset != 0.0 and not world.is_valid(q_rot):
                    rejected["collision"] = rejected.get("collision", 0) + 1
                    continue
                if offset != 0.0:
                    arm.set_joint_state(wrist, q_rot[5], wrist_speed)
                rgb, depth = cell.camera.capture()
                frames[r].append({"rgb": rgb, "depth": depth, "joint_pos": q_rot, "ft": ft})
            arm.set_joint_state(wrist, wrist_angle, wrist_speed)
        return frames, rejected

    def _store(self, position, cell_config, plan, params, frames, outcome) -> int:
        from learners.episodes.store import actions_from_joint_pos
        from workbench.data.env_args import episode_attrs
        from workbench.planning.scoop import params_to_dict

        cfg = self.config
        kept = 0
        trajectory = plan.trajectory.to_dict()
        for r, (offset, fs) in enumerate(zip(cfg.rotation_angles(), frames, strict=True)):
            if not fs:
                continue
            joint_pos = np.array([f["joint_pos"] for f in fs], dtype=np.float32)
            obs = {"rgb": np.stack([f["rgb"] for f in fs]).astype(np.uint8),
                   "depth": np.stack([f["depth"] for f in fs]).astype(np.float32),
                   "joint_pos": joint_pos, "master_joint_pos": joint_pos.copy(),
                   "ft": np.array([f["ft"] for f in fs], dtype=np.float32)}
            attrs = episode_attrs(cell_config, outcome, "planner",
                                  position="xy" if parse_grid_name(position) is None else position,
                                  wrist_rotation=float(offset), rotation_index=r, place=position,
                                  scoop_params=json.dumps(params_to_dict(params), sort_keys=True),
                                  surface_z=float(plan.surface_z))
            self.store.put(cfg.episode_key(position, r), obs, actions_from_joint_pos(joint_pos), attrs,
                           trajectory=trajectory)
            kept += len(fs)
        return kept
