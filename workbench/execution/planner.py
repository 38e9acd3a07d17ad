"""The planner policy: perceive the bowl in the RGB-D crop, plan the scoop with OMPL + TOPP-RA, follow it."""

from __future__ import annotations

import numpy as np

from workbench.execution.policy import Action, Observation, Policy, Switch


class PlannerPolicy(Policy):
    """Perceive the bowl in the RGB-D crop, plan the scoop (OMPL transit + TOPP-RA timing), follow it.

    Args:
        camera: the Kinect's `workbench.sim.camera.CameraCalibration` (a `KinectCamera` gives its own).
        bowl: the bowl model to plan with ("yellow"/"green"), or None to use the perceived colour.
        params: `workbench.planning.scoop.ScoopParams`, or None for the ladder `DEFAULT_SCOOPS` (the first that plans).
        lookahead_s: the target handed to the loop is the trajectory at t + lookahead (one tick).
    """

    name = "planner"

    def __init__(self, camera, bowl: str | None = None, params=None, lookahead_s: float = 0.1,
                 planner_timeout: float = 1.0):
        super().__init__()
        from workbench.planning.scoop import ScoopParams

        # A frozen calibration, never the live camera: the same for every cell (KinectCamera -> its calibration).
        self.camera = getattr(camera, "calibration", camera)
        self.bowl = bowl
        # A 3 cm drag fills the spoon better in shallow barley (yellow/low: 7-8 grains against 4-5) but
        # only fits the wider bowl; where it collides, the planner's default 2 cm drag is planned.
        self.scoops = (params,) if params is not None else (ScoopParams(drag_length=0.03), ScoopParams())
        self.lookahead_s = lookahead_s
        self.planner_timeout = planner_timeout
        self._planners: dict[str, object] = {}
        self.reset()

    def reset(self) -> None:
        self.switches = []
        self.plan = None
        self.retreat = None  # a straight lift out of a collision, before the plan
        self.t0 = 0.0
        self.estimate = None
        self.failure: str | None = None

    def _planner_for(self, bowl: str, bowl_xy):
        from workbench.planning.scoop import ScoopPlanner

        if bowl not in self._planners:
            self._planners[bowl] = ScoopPlanner(bowl=bowl, bowl_xy=tuple(bowl_xy),
                                                planner_timeout=self.planner_timeout)
        planner = self._planners[bowl]
        planner.set_bowl(tuple(bowl_xy))
        return planner

    def start(self, observation: Observation) -> None:
        """Perceive and plan from the observed state (also the hybrid's take-over)."""
        from workbench.perception.bowl import PerceptionError, locate_bowl
        from workbench.perception.surface import barley_surface_from_depth
        from workbench.planning.scoop import ScoopPlanningError

        self.t0 = observation.t
        try:
            self.estimate = locate_bowl(observation.rgb, observation.depth, self.camera, bowl=self.bowl)
            bowl = self.bowl or self.estimate.bowl
            surface = barley_surface_from_depth(observation.depth, self.camera, self.estimate)
            planner = self._planner_for(bowl, self.estimate.xy)
            q = np.asarray(observation.joint_pos, dtype=float)
            if not planner.world.is_valid(q):  # e.g. a learned policy left the spoon against the table
                self.retreat = self._retreat(planner, q)
                q = self.retreat.end
            self.plan = self._plan_first_feasible(planner, q, surface)
        except (PerceptionError, ScoopPlanningError) as err:
            self.failure = f"{type(err).__name__}: {err}"
            self.plan = None

    def _plan_first_feasible(self, planner, q: np.ndarray, surface: float | None):
        from workbench.planning.scoop import ScoopPlanningError

        for k, params in enumerate(self.scoops):
            try:
                return planner.plan(q, params, surface_z=surface, bowl_xy=tuple(self.estimate.xy))
            except ScoopPlanningError:
                if k == len(self.scoops) - 1:
                    raise
        raise AssertionError("unreachable")

    def _retreat(self, planner, q: np.ndarray):
        """Lift the spoon head straight up (same orientation) until the arm is free: a timed joint line."""
        from workbench.planning.scoop import ScoopPlanningError

        for rise in (0.02, 0.04, 0.06, 0.09, 0.12):
            line = _straight_lift(planner, q, rise, free=True)
            if line is not None:
                return line
        raise ScoopPlanningError("collision", "the arm is in collision and no straight lift of up to 12 cm frees it")

    def lift(self, observation: Observation, rise: float):
        """A timed straight lift of the spoon head by `rise` m (same orientation) from the observed joints, in
        the planner's kinematics (its world for the bowl perceived in the observation's crop): the hybrid lifts
        the learned scoop with it before weighing. None when no bowl is perceived or the lift is out of reach.
        Leaves the planner's own plan alone."""
        from workbench.perception.bowl import PerceptionError, locate_bowl

        try:
            estimate = locate_bowl(observation.rgb, observation.depth, self.camera, bowl=self.bowl)
        except PerceptionError:
            return None
        planner = self._planner_for(self.bowl or estimate.bowl, estimate.xy)
        return _straight_lift(planner, np.asarray(observation.joint_pos, dtype=float), rise, free=False)

    def wants_images(self) -> bool:
        return self.plan is None and self.failure is None  # it perceives once, before it plans

    def act(self, observation: Observation) -> Action:
        if self.plan is None and self.failure is None:
            self.start(observation)
        if self.plan is None:  # nothing to do but hold still
            return Action(np.asarray(observation.joint_pos, dtype=float), self.name, done=True,
                          info={"failure": self.failure})
        t = observation.t - self.t0 + self.lookahead_s
        if self.retreat is not None:
            if t < self.retreat.duration:
                return Action(np.asarray(self.retreat.sample(t), dtype=float).reshape(-1), self.name,
                              info={"phase": "retreat"})
            t -= self.retreat.duration
        traj = self.plan.trajectory
        q = traj.sample(min(t, traj.duration))
        k = int(np.searchsorted(traj.t, min(t, traj.duration)))
        info = {"phase": self.plan.phase_of(min(k, len(traj.t) - 1))}
        return Action(np.asarray(q, dtype=float).reshape(-1), self.name, done=t >= traj.duration + 0.5, info=info)

    def diagnostics(self) -> dict:
        """`estimate`: the perceived bowl ({"xy": [x, y] m, "bowl": colour}); `failure`: why no plan (if any)."""
        info: dict = {}
        if self.estimate is not None:
            info["estimate"] = {"xy": [float(v) for v in self.estimate.xy], "bowl": self.estimate.bowl}
        if self.failure:
            info["failure"] = self.failure
        return info

    def close(self) -> None:
        for planner in self._planners.values():
            planner.close()
        self._planners.clear()


def _straight_lift(planner, q: np.ndarray, rise: float, free: bool):
    """The spoon head `rise` m straight up from joints `q`, as a timed joint line at half the arm's limits; None
    when IK finds no such pose (or, with `free`, the pose collides)."""
    from planners import time_parameterize

    pose = planner.world.tcp_matrix(q)
    solution = planner.ik.solve(pose[:3, 3] + np.array([0.0, 0.0, rise]), pose[:3, :3], q)
    if not solution.success or (free and not planner.world.is_valid(solution.q)):
        return None
    return time_parameterize(np.vstack([q, solution.q]), planner.limits, dt=planner.dt, velocity_scale=0.5,
                             acceleration_scale=0.5)


def take_over(planner, observation: Observation, switches: list[Switch]) -> None:
    """`planner` plans afresh from the observed state, as the fallback of another policy (hybrid, retarget); a
    failed plan is appended to that policy's `switches` ("planner" -> "none")."""
    planner.reset()
    planner.start(observation)
    if planner.failure:
        switches.append(Switch(observation.t, "planner", "none", planner.failure, "planner_failure"))
