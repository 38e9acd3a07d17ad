"""The planned scoop: approach -> insert -> drag through the barley -> tilt -> lift, as one Trajectory.

Geometry (world frame, metres). The spoon head frame (`tcp_link`) has its origin on the cup's floor,
z along the cup's opening and x along the handle, outward (towards the cup's tip). During a scoop
the cup's tip leads along the horizontal *drag direction* d (the radial direction from the slave's
base to the bowl, turned by `ScoopParams.yaw`), tipped down by `pitch`, so the opening faces forward
and up and the handle rises back towards the wrist:

    head x = cos(pitch) d - sin(pitch) z_world,  head z = sin(pitch) d + cos(pitch) z_world

rolled about the handle by `roll` (the UR5's last joint turns the spoon about its handle).

Phases:
1. transit: from the current joints to the spoon `approach_height` above the rim, over the drag's
   start (OMPL RRTConnect in the planning world, the straight joint segment when it is free);
2. insert: straight down into the barley until the cup floor is `depth` below the surface (never
   closer than `floor_clearance` to the bowl's floor at its lowest point);
3. drag: `drag_length` along d;
4. tilt: the cup turns back towards level by `tilt` about its own y axis while rising `tilt_rise`
   (and backing off by as much as levelling swings the cup's tip forward);
5. lift: straight up until the head is `lift_height` above the rim.

Each Cartesian phase is a line of spoon-head poses every `waypoint_spacing` m, solved by IK
(seeded with the previous pose's solution) and checked for collisions; every phase is timed by
TOPP-RA rest to rest under the joint limits and a spoon-head speed cap, then the phases are joined
on the control-rate grid.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from planners import JointLimits, TimeParameterizationError, Trajectory, densify, plan_joint_path, time_parameterize
from workbench.planning.collision import CollisionWorld, PlanningScene
from workbench.planning.ik import IKConfig, SpoonIK
from workbench.planning.scoop_params import (  # the scoop's data: moved, re-exported here
    FAILURE_STAGES,
    VARIATION,
    ScoopParams,
    ScoopPlan,
    ScoopPlanningError,
    params_to_dict,
)
from workbench.sim.arm import READY_Q
from workbench.sim.geometry import BOWLS, GRAIN_RADIUS, SPOON_CUP_HALF_LENGTH, SPOON_CUP_HALF_WIDTH, SPOON_WALL

CONTROL_DT = 1.0 / 240.0  # s: the cell's physics period; the executor sets one target per step

TRANSIT_STEP = 0.01  # rad between checked states on transit segments (~8 mm at the spoon, fully stretched)
TILT_TRAVEL = 0.025  # m of spoon-head travel counted per radian of tilt (the cup's half length)
RIM_CLEARANCE = 0.005  # m, handle underside above the bowl's rim
_HANDLE_HALF_THICKNESS = 0.006  # m, the handle box is 12 mm across the cup's opening direction


def head_rotation(drag_dir: np.ndarray, pitch: float, roll: float = 0.0) -> np.ndarray:
    """Spoon head orientation (3x3, columns = head x, y, z in the world) for a horizontal drag direction."""
    d = np.array([drag_dir[0], drag_dir[1], 0.0])
    d /= np.linalg.norm(d)
    up = np.array([0.0, 0.0, 1.0])
    x = math.cos(pitch) * d - math.sin(pitch) * up
    z = math.sin(pitch) * d + math.cos(pitch) * up
    R = np.stack([x, np.cross(z, x), z], axis=1)
    c, s = math.cos(roll), math.sin(roll)
    return R @ np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def true_barley_surface_z(grain_positions: np.ndarray, bowl_xy: tuple[float, float], bowl: str) -> float:
    """Height of the barley surface in a bowl: the 90th percentile of grain tops within the rim, m."""
    shape = BOWLS[bowl]
    p = np.asarray(grain_positions, dtype=float).reshape(-1, 3)
    inside = np.hypot(p[:, 0] - bowl_xy[0], p[:, 1] - bowl_xy[1]) <= shape.top_radius
    if not inside.any():
        return shape.floor
    return float(np.percentile(p[inside, 2], 90) + GRAIN_RADIUS)


def _lowest_cup_drop(pitch: float, roll: float) -> float:
    """How far below the head origin the cup's lowest point hangs, m."""
    return (SPOON_CUP_HALF_LENGTH * math.sin(pitch) + SPOON_WALL * math.cos(pitch)
            + SPOON_CUP_HALF_WIDTH * abs(math.sin(roll)) * math.cos(pitch))


@dataclass(frozen=True)
class _Pose:
    position: np.ndarray
    pitch: float


class ScoopPlanner:
    """Plans scoops for one bowl in a planning world of its own.

    Args:
        bowl: "yellow" or "green" (its shape sets the depths and the rim height).
        bowl_xy: bowl centre on the table, m.
        limits: joint limits.
        dt: control period of the output trajectory, s.
        planner: OMPL planner name for the transit.
        planner_timeout: transit planning budget, s.
        master_q: the master arm's pose in the planning world, rad (None: ready pose).
        ik_config: IK tolerances.
    """

    def __init__(self, bowl: str = "yellow", bowl_xy: tuple[float, float] = (0.5, 0.0),
                 limits: JointLimits | None = None, dt: float = CONTROL_DT, planner: str = "RRTConnect",
                 planner_timeout: float = 1.0, master_q: np.ndarray | None = None,
                 ik_config: IKConfig | None = None):
        self.bowl = bowl
        self.shape = BOWLS[bowl]
        self.limits = limits if limits is not None else JointLimits.ur5()
        self.dt = dt
        self.planner = planner
        self.planner_timeout = planner_timeout
        master = None if master_q is None else tuple(float(v) for v in master_q)
        self.world = CollisionWorld(PlanningScene(bowl=bowl, bowl_xy=tuple(bowl_xy), master_q=master))
        self.ik = SpoonIK(self.world, self.limits, ik_config or IKConfig())

    @classmethod
    def for_cell(cls, cell, **kwargs) -> ScoopPlanner:
        """A planner for a `ScoopCell`'s bowl, placement and control period (kwargs: see the class)."""
        return cls(bowl=cell.config.bowl, bowl_xy=cell.bowl_xy, dt=cell.config.physics.time_step, **kwargs)

    @property
    def bowl_xy(self) -> tuple[float, float]:
        return self.world.scene.bowl_xy

    def set_bowl(self, bowl_xy: tuple[float, float]) -> None:
        """Move the planning world's bowl (same shape) to `bowl_xy`, m."""
        self.world.set_bowl(bowl_xy)

    def close(self) -> None:
        self.world.close()

    # --- geometry --------------------------------------------------------------------------------
    def drag_direction(self, params: ScoopParams) -> np.ndarray:
        """Horizontal unit vector (2,) of the drag: base->bowl turned by `params.yaw`."""
        r = np.asarray(self.bowl_xy, dtype=float)
        a = math.atan2(r[1], r[0]) + params.yaw
        return np.array([math.cos(a), math.sin(a)])

    def min_head_z(self, head_xy: np.ndarray, pitch: float, params: ScoopParams) -> float:
        """Lowest head height (m) at which the cup clears the bowl's floor and the handle its near rim.

        The handle rises from the head backwards (along -d) at `pitch`; where it crosses the rim
        circle, D metres behind the head, its underside must clear the rim by `RIM_CLEARANCE`.
        """
        shape = self.shape
        floor = shape.floor + params.floor_clearance + _lowest_cup_drop(pitch, params.roll)
        d = self.drag_direction(params)
        p = np.asarray(head_xy, dtype=float) - np.asarray(self.bowl_xy, dtype=float)
        radius = shape.top_radius + shape.wall
        along = float(p @ -d)
        behind = along + math.sqrt(max(radius**2 - float(p @ p) + along**2, 0.0))
        rim_top = shape.floor + shape.depth + shape.wall / 2
        handle = rim_top + RIM_CLEARANCE - behind * math.tan(pitch) + _HANDLE_HALF_THICKNESS / math.cos(pitch)
        return max(floor, handle)

    def key_poses(self, params: ScoopParams, surface_z: float) -> dict[str, _Pose]:
        """Spoon-head poses at the phase boundaries: above, start, end (of the drag), tilted, lifted."""
        shape = self.shape
        rim = shape.floor + shape.depth
        d = self.drag_direction(params)
        c = np.asarray(self.bowl_xy, dtype=float) + params.drag_offset * d
        pitch_lift = params.pitch - params.tilt
        start_xy = c - 0.5 * params.drag_length * d
        end_xy = c + 0.5 * params.drag_length * d
        z_drag = max(surface_z - params.depth, self.min_head_z(start_xy, params.pitch, params),
                     self.min_head_z(end_xy, params.pitch, params))
        z_tilt = max(z_drag + params.tilt_rise, self.min_head_z(end_xy, pitch_lift, params))
        tilt_xy = end_xy
        return {
            "above": _Pose(np.array([*start_xy, rim + params.approach_height]), params.pitch),
            "start": _Pose(np.array([*start_xy, z_drag]), params.pitch),
            "end": _Pose(np.array([*end_xy, z_drag]), params.pitch),
            "tilted": _Pose(np.array([*tilt_xy, z_tilt]), pitch_lift),
            "lifted": _Pose(np.array([*tilt_xy, rim + params.lift_height]), pitch_lift),
        }

    # --- planning --------------------------------------------------------------------------------
    def plan(self, q_start: np.ndarray, params: ScoopParams = ScoopParams(), surface_z: float | None = None,
             bowl_xy: tuple[float, float] | None = None, seed: int = 0) -> ScoopPlan:
        """Plan a whole scoop from the joint state `q_start` (6,) rad to the spoon lifted above the bowl.

        Args:
            q_start: current slave joints, rad (the arm should be at rest).
            params: the scoop's shape and speeds.
            surface_z: barley surface height, m (see `true_barley_surface_z`); default: 60 % of the bowl.
            bowl_xy: move the planning world's bowl here first, m.
            seed: seeds OMPL for the transit (the rest of the plan is deterministic).

        Raises:
            ScoopPlanningError: with `stage` "ik", "collision", "planner" or "timing".
        """
        t0 = time.perf_counter()
        if bowl_xy is not None and tuple(bowl_xy) != self.bowl_xy:
            self.set_bowl(bowl_xy)
        shape = self.shape
        if surface_z is None:
            surface_z = shape.floor + 0.6 * shape.depth
        q_start = np.asarray(q_start, dtype=float)
        poses = self.key_poses(params, surface_z)
        d = self.drag_direction(params)
        timings = {"ik": 0.0, "planner": 0.0, "timing": 0.0}

        t = time.perf_counter()
        above = poses["above"]
        q_above = self._solve(above, d, params.roll, READY_Q, "approach pose above the bowl")
        segments = {}
        q = q_above
        for name, a, b in (("insert", "above", "start"), ("drag", "start", "end"),
                           ("tilt", "end", "tilted"), ("lift", "tilted", "lifted")):
            segments[name] = self._cartesian(poses[a], poses[b], d, params, q, name)
            q = segments[name][-1]
        timings["ik"] = time.perf_counter() - t

        t = time.perf_counter()
        if not self.world.is_valid(q_start):
            raise ScoopPlanningError("collision", f"the start joints collide: {self.world.collisions(q_start)}")
        transit = plan_joint_path(q_start, q_above, self.world.is_valid, self.limits, planner=self.planner,
                                  timeout=self.planner_timeout, seed=seed, max_step=TRANSIT_STEP)
        timings["planner"] = time.perf_counter() - t
        if not transit.success:
            raise ScoopPlanningError("planner", f"transit to the bowl: {transit.reason}")

        t = time.perf_counter()
        paths = {"transit": transit.path, **segments}
        speeds = {"insert": params.insert_speed, "drag": params.drag_speed, "tilt": params.tilt_speed,
                  "lift": params.lift_speed}
        lengths = {"insert": poses["start"].position - poses["above"].position,
                   "drag": poses["end"].position - poses["start"].position,
                   "tilt": poses["tilted"].position - poses["end"].position,
                   "lift": poses["lifted"].position - poses["tilted"].position}
        parts, phases, last = [], [], -1
        try:
            for name, path in paths.items():
                if name == "transit":
                    part = time_parameterize(path, self.limits, self.dt, velocity_scale=params.transit_scale,
                                             acceleration_scale=params.transit_scale)
                else:
                    # tilting turns the cup: count TILT_TRAVEL m of head travel per radian turned
                    dist = float(np.linalg.norm(lengths[name])) + (TILT_TRAVEL * params.tilt if name == "tilt" else 0.0)
                    part = time_parameterize(path, self.limits, self.dt, velocity_scale=params.scoop_scale,
                                             acceleration_scale=params.scoop_scale,
                                             min_duration=dist / speeds[name])
                parts.append(part)
                # Trajectory.concatenate drops each later part's first sample (it repeats the last one)
                first = 0 if not phases else last + 1
                last = first + len(part) - 1 - (1 if phases else 0)
                phases.append((name, first, last))
            trajectory = Trajectory.concatenate(parts, dt=self.dt)
        except TimeParameterizationError as err:  # TOPP-RA found no timing; anything else is a bug and propagates
            raise ScoopPlanningError("timing", str(err)) from err
        timings["timing"] = time.perf_counter() - t
        timings["total"] = time.perf_counter() - t0
        return ScoopPlan(trajectory, tuple(phases), paths, float(surface_z), params, timings)

    def _solve(self, pose: _Pose, d: np.ndarray, roll: float, seed: np.ndarray, what: str) -> np.ndarray:
        sol = self.ik.solve(pose.position, head_rotation(d, pose.pitch, roll), seed)
        if not sol.success:
            raise ScoopPlanningError("ik", f"{what} at {np.round(pose.position, 3).tolist()} unreachable "
                                           f"({sol.position_error * 1000:.1f} mm, "
                                           f"{math.degrees(sol.angle_error):.1f} deg off)")
        if not self.world.is_valid(sol.q):
            raise ScoopPlanningError("collision", f"{what}: {', '.join(self.world.collisions(sol.q))}")
        return sol.q

    def _cartesian(self, a: _Pose, b: _Pose, d: np.ndarray, params: ScoopParams, q_seed: np.ndarray,
                   name: str) -> np.ndarray:
        """Joint path (N, 6) for the straight head line a -> b (pitch interpolated), IK- and collision-checked."""
        dist = float(np.linalg.norm(b.position - a.position))
        turn = abs(b.pitch - a.pitch)
        n = max(1, int(math.ceil(max(dist / params.waypoint_spacing, turn / params.waypoint_turn))))
        qs = [q_seed]
        for i in range(1, n + 1):
            s = i / n
            pose = _Pose(a.position + s * (b.position - a.position), a.pitch + s * (b.pitch - a.pitch))
            # keep the cup off the floor and the handle above the near rim in between the key poses
            pose.position[2] = max(pose.position[2], self.min_head_z(pose.position[:2], pose.pitch, params))
            q = self._solve(pose, d, params.roll, qs[-1], f"{name} waypoint {i}/{n}")
            jump = float(np.abs(q - qs[-1]).max())
            if jump > 0.3:
                raise ScoopPlanningError("ik", f"{name} waypoint {i}/{n}: the IK solution jumps {jump:.2f} rad "
                                               "(a wrist flip or a singularity)")
            qs.append(q)
        path = np.array(qs)
        for q in densify(path, 0.01):
            if not self.world.is_valid(q):
                raise ScoopPlanningError("collision", f"{name}: {', '.join(self.world.collisions(q))}")
        return path


def execute(cell, trajectory: Trajectory) -> float:
    """Play a trajectory in a `ScoopCell`: one position target per sample, physics stepped in between.

    The trajectory's sample period must be a whole number of physics steps. Returns the largest
    joint tracking error seen, rad.
    """
    physics_dt = cell.config.physics.time_step
    dt = float(trajectory.t[1] - trajectory.t[0]) if len(trajectory) > 1 else physics_dt
    steps = int(round(dt / physics_dt))
    if steps < 1 or abs(steps * physics_dt - dt) > 1e-9:
        raise ValueError(f"trajectory period {dt} s is not a multiple of the physics step {physics_dt} s: "
                         "plan with ScoopPlanner(dt=cell.config.physics.time_step)")
    worst = 0.0
    for q in trajectory.q:
        cell.slave.set_target(q)
        cell.step(steps)
        worst = max(worst, float(np.abs(cell.slave.get_q() - q).max()))
    return worst


__all__ = ["CONTROL_DT", "FAILURE_STAGES", "VARIATION", "ScoopParams", "ScoopPlan", "ScoopPlanner",
           "ScoopPlanningError", "execute", "head_rotation", "params_to_dict", "true_barley_surface_z"]
