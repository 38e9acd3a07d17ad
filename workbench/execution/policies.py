"""The three policies: learned (DCAE + LSTM-RNN), planner (perception + OMPL/TOPP-RA scoop), hybrid."""

from __future__ import annotations

import numpy as np

from workbench.execution.policy import Action, Observation, Policy, Switch

DEFAULT_HORIZON_S = 12.0  # the paper's ~120 frames at 10 Hz
# Thresholds are high quantiles of the signals on held-out demonstrations, fed the true inputs. In
# closed loop the signals run higher even where the policy works: measured 1.0-1.5x at a demonstrated
# position, 3-4x at a bowl far from every demonstration. The hand-over needs 2x for 3 ticks.
DEFAULT_MARGIN = 2.0
# The placement check: a bowl farther than this from every demonstrated position goes to the planner.
DEFAULT_MAX_OFFSET = 0.02


def barley_surface_z(depth: np.ndarray, camera, estimate, inner: float = 0.6) -> float | None:
    """Median height (m) of the depth points inside the inner `inner` fraction of the perceived bowl:
    the barley's surface as the Kinect sees it (None when nothing valid is there)."""
    from workbench.perception import PIXEL_SAMPLE, deproject

    v, u = np.nonzero(depth > 0)
    du, dv = PIXEL_SAMPLE[camera.renderer]  # where the renderer samples inside a pixel
    points = deproject(camera, u + du, v + dv, depth[v, u])
    r = np.hypot(points[:, 0] - estimate.xy[0], points[:, 1] - estimate.xy[1])
    inside = points[r < inner * estimate.radius]
    return float(np.median(inside[:, 2])) if len(inside) else None


class LearnedPolicy(Policy):
    """The paper's online motion generation: each tick the DCAE encodes the crop, the LSTM predicts the
    next joints from the queue of past (features, joints).

    Args:
        predictor: a `learners.predictor.OnlinePredictor` (its `step(obs) -> (joints, features, confidence)`).
        horizon_s: the LSTM has no notion of "done": the episode ends after this many seconds.
    """

    name = "learned"

    def __init__(self, predictor, horizon_s: float = DEFAULT_HORIZON_S):
        super().__init__()
        self.predictor = predictor
        self.horizon_s = horizon_s
        self.last_prediction = None

    def reset(self) -> None:
        self.predictor.reset()
        self.switches = []
        self.last_prediction = None

    def predict(self, observation: Observation):
        self.last_prediction = self.predictor.step(observation.as_obs_dict())
        return self.last_prediction

    def act(self, observation: Observation) -> Action:
        prediction = self.predict(observation)
        info = {"confidence_ratio": prediction.confidence.ratio, "signals": dict(prediction.confidence.signals)}
        return Action(np.asarray(prediction.next_joints, dtype=float), self.name,
                      done=observation.t >= self.horizon_s, info=info)


class PlannerPolicy(Policy):
    """Perceive the bowl in the RGB-D crop, plan the scoop (OMPL transit + TOPP-RA timing), follow it.

    Args:
        camera: the Kinect's calibration (`workbench.camera.KinectCamera`): intrinsics and pose only.
        bowl: the bowl model to plan with ("yellow"/"green"), or None to use the perceived colour.
        params: `workbench.scoop.ScoopParams`, or None for the ladder `DEFAULT_SCOOPS` (the first that plans).
        lookahead_s: the target handed to the loop is the trajectory at t + lookahead (one tick).
    """

    name = "planner"

    def __init__(self, camera, bowl: str | None = None, params=None, lookahead_s: float = 0.1,
                 planner_timeout: float = 1.0):
        super().__init__()
        from workbench.scoop import ScoopParams

        self.camera = camera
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
        from workbench.scoop import ScoopPlanner

        if bowl not in self._planners:
            self._planners[bowl] = ScoopPlanner(bowl=bowl, bowl_xy=tuple(bowl_xy),
                                                planner_timeout=self.planner_timeout)
        planner = self._planners[bowl]
        planner.set_bowl(tuple(bowl_xy))
        return planner

    def start(self, observation: Observation) -> None:
        """Perceive and plan from the observed state (also the hybrid's take-over)."""
        from workbench.perception import PerceptionError, locate_bowl
        from workbench.scoop import ScoopPlanningError

        self.t0 = observation.t
        try:
            self.estimate = locate_bowl(observation.rgb, observation.depth, self.camera, bowl=self.bowl)
            bowl = self.bowl or self.estimate.bowl
            surface = barley_surface_z(observation.depth, self.camera, self.estimate)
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
        from workbench.scoop import ScoopPlanningError

        for k, params in enumerate(self.scoops):
            try:
                return planner.plan(q, params, surface_z=surface, bowl_xy=tuple(self.estimate.xy))
            except ScoopPlanningError:
                if k == len(self.scoops) - 1:
                    raise
        raise AssertionError("unreachable")

    def _retreat(self, planner, q: np.ndarray):
        """Lift the spoon head straight up (same orientation) until the arm is free: a timed joint line."""
        from planners import time_parameterize
        from workbench.scoop import ScoopPlanningError

        pose = planner.world.tcp_matrix(q)
        position, rotation = pose[:3, 3], pose[:3, :3]
        for rise in (0.02, 0.04, 0.06, 0.09, 0.12):
            solution = planner.ik.solve(np.asarray(position) + [0.0, 0.0, rise], rotation, q)
            if solution.success and planner.world.is_valid(solution.q):
                return time_parameterize(np.vstack([q, solution.q]), planner.limits, dt=planner.dt,
                                         velocity_scale=0.5, acceleration_scale=0.5)
        raise ScoopPlanningError("collision", "the arm is in collision and no straight lift of up to 12 cm frees it")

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

    def close(self) -> None:
        for planner in self._planners.values():
            planner.close()
        self._planners.clear()


class HybridPolicy(Policy):
    """Learned while confident, the planner otherwise. Two checks hand the scoop to the planner:

    1. placement, at the first tick: the bowl, perceived in the crop, is farther than `max_offset`
       from every bowl position the LSTM was trained on (`demonstrated_xy`). The learned signals alone
       miss this case when the DCAE has seen bowls there (planned images) and the LSTM's replay of the
       demonstrated motion stays self-consistent while missing the bowl (measured at s4 and grid
       cell (0, 0) with an LSTM taught at s1).
    2. confidence, every tick: a signal (LSTM surprise, DCAE novelty) above `margin` x its calibrated
       threshold for `persistence` consecutive ticks (one noisy tick does not flip it).
    The planner then takes over from the current state and completes the scoop. Every switch is
    logged with its reason.

    Args:
        learned: a `LearnedPolicy`.
        planner: a `PlannerPolicy`.
        persistence: consecutive low-confidence ticks before the hand-over.
        margin: a signal counts as low confidence above `margin` x its threshold (see DEFAULT_MARGIN).
        demonstrated_xy: bowl positions (m) of the LSTM's training demonstrations; None skips check 1.
        max_offset: the placement check's limit, m.
    """

    name = "hybrid"

    def __init__(self, learned: LearnedPolicy, planner: PlannerPolicy, persistence: int = 3,
                 margin: float = DEFAULT_MARGIN, demonstrated_xy: list[tuple[float, float]] | None = None,
                 max_offset: float = DEFAULT_MAX_OFFSET):
        super().__init__()
        if persistence < 1:
            raise ValueError(f"persistence must be at least 1 tick (got {persistence})")
        if margin <= 0 or max_offset <= 0:
            raise ValueError(f"margin and max_offset must be positive (got {margin}, {max_offset})")
        self.learned, self.planner = learned, planner
        self.persistence, self.margin = persistence, margin
        self.demonstrated_xy = None if not demonstrated_xy else np.asarray(demonstrated_xy, dtype=float)
        self.max_offset = max_offset
        self.reset()

    def _placement_reason(self, observation: Observation) -> str | None:
        """Why the bowl's placement is outside what was demonstrated (None when it is inside)."""
        from workbench.perception import PerceptionError, locate_bowl

        if self.demonstrated_xy is None:
            return None
        try:
            estimate = locate_bowl(observation.rgb, observation.depth, self.planner.camera, bowl=self.planner.bowl)
        except PerceptionError:
            return None  # the planner would not find it either: leave it to the learned policy
        offsets = np.hypot(*(self.demonstrated_xy - np.asarray(estimate.xy)).T)
        if offsets.min() <= self.max_offset:
            return None
        return (f"bowl perceived at ({estimate.xy[0]:.3f}, {estimate.xy[1]:.3f}) m, {100 * offsets.min():.1f} cm "
                f"from the nearest demonstrated position (limit {100 * self.max_offset:.0f} cm)")

    def reset(self) -> None:
        self.learned.reset()
        self.planner.reset()
        self.switches = []
        self.mode = "learned"
        self._low_ticks = 0
        self._checked_placement = False

    def _hand_over(self, observation: Observation, reason: str) -> None:
        self.switches.append(Switch(observation.t, "learned", "planner", reason))
        self.mode = "planner"
        self.planner.reset()
        self.planner.start(observation)
        if self.planner.failure:
            self.switches.append(Switch(observation.t, "planner", "none", self.planner.failure))

    def act(self, observation: Observation) -> Action:
        if self.mode == "learned" and not self._checked_placement:
            self._checked_placement = True
            reason = self._placement_reason(observation)
            if reason is not None:
                self._hand_over(observation, reason)
        if self.mode == "learned":
            prediction = self.learned.predict(observation)
            ratios = prediction.confidence.ratios
            low = [k for k, r in ratios.items() if r > self.margin]
            self._low_ticks = self._low_ticks + 1 if low else 0
            info = {"confidence_ratio": prediction.confidence.ratio, "signals": dict(prediction.confidence.signals)}
            if self._low_ticks < self.persistence:
                return Action(np.asarray(prediction.next_joints, dtype=float), "learned",
                              done=observation.t >= self.learned.horizon_s, info=info)
            worst = max(low, key=ratios.get)
            self._hand_over(observation, f"{worst} above {self.margin:g}x its threshold for {self._low_ticks} "
                                         f"ticks (now {ratios[worst]:.2f}x)")
        action = self.planner.act(observation)
        return Action(action.joint_target, "planner", action.done, action.info)

    def close(self) -> None:
        self.planner.close()
