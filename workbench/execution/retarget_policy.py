"""The retarget policy (named ``mixed`` before 2026-12-24: it retargets a recording and runs no LSTM, so the
name overstated it): the demonstrated scoop's shape wherever the bowl is, the planner's reach to get there.

The learned policy carries the most barley but only where it was shown: it replays the demonstrated
motion in joint space. The planner reaches the whole grid with a generic scoop that carries less. This
policy keeps the demonstrated *shape* and moves it to the bowl (docs/execution.md, "The retarget policy"):

1. At the first tick it perceives the bowl (`workbench.perception.bowl.locate_bowl`) and picks a
   demonstration (`choose_demonstration`): of the LSTM checkpoint's own episodes in the perceived
   bowl's colour (the bowls differ in depth and radius) that succeeded, the one that carried the most
   grains.
2. It retargets that demonstration to the perceived bowl (`workbench.planning.retarget`): the spoon-head
   path from where the demonstrator paused above the bowl to the end, moved rigidly with the bowl
   (turned about the bowl's axis where the plain translation folds the arm into itself, near the base)
   and up or down with the barley surface (perceived now against the demonstration's first frame: lower
   barley, a deeper scoop, never through the floor); IK along it, collision-checked, the spoon raised
   off the bowl where the demonstrator touched it; the demonstrated time law, 1.75x slower, its closing
   hold left out; OMPL carries the spoon from the start joints to the scoop's entry.
3. It follows that trajectory as `PlannerPolicy` follows its plan (source "retargeted").
4. Fallback: when the retargeting is infeasible (IK, collision, limits, transit) or no demonstration
   fits the bowl, the plain planner plans from the current state; the switch ("retargeted" ->
   "planner") and `diagnostics()["fallback"]` say why. A protective stop during the scoop hands over
   too (an open-loop replay would press again into the second, failing stop).

Where the shape comes from: the demonstrations the checkpoint's provenance lists (train and held out:
both are the skill as shown), read from their episode file (`learners.data.read_joints`, with their
`bowl_xy`). Not a rollout of the LSTM: the recording is the skill itself, exact and the same every run,
while a rollout needs camera images of a bowl that is not where it was shown (fed its own predicted
features the LSTM drifts) and carries the learned replay's errors (at s1 it presses into the bowl until
the protective stop ends the run).

`learned_within` > 0 hands a bowl that close to a demonstrated position to the learned policy instead.
It is 0 by default: at s1 itself the retargeted demonstration succeeded in 8 of 8 runs (the demo's
models, both bowls and volumes), the learned policy in 5 (three ended by protective stops), with as
many grains per successful scoop at low volume and 85 % of them at high (docs/execution.md).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from workbench.errors import UserError
from workbench.execution.planner import take_over
from workbench.execution.policy import Action, Observation, Policy, Switch
from workbench.planning.retarget import DEFAULT_YAWS, Demonstration, RetargetedScoop, plan_retargeted
from workbench.planning.scoop import ScoopPlanningError

# The scoop follows the barley surface up or down by at most this much (m): the demo's volumes differ by 1-1.3 cm.
MAX_SHIFT = 0.02

def load_demonstrations(meta: dict, checkpoint: Path | str, camera=None) -> list[Demonstration]:
    """The episodes an LSTM checkpoint was trained on and validated with, from its provenance.

    Episode uids are `file:demo_N` with the file as it was named when training ran; a file that moved
    is also looked for under the absolute paths the provenance records and beside the checkpoint. With
    `camera` (the Kinect's calibration; the demonstrations' and the cell's are the same setup) each
    demonstration's barley surface is perceived in its first frame (`surface_z`; None when not found).

    Raises:
        UserError: the provenance lists no episodes, or an episode file is nowhere to be found.
    """
    from learners.data import file_env_args, list_episodes, read_joints

    provenance = meta.get("provenance") or {}
    uids = [*provenance.get("train_episodes", []), *provenance.get("held_out_episodes", [])]
    if not uids:
        raise UserError(f"{checkpoint} records no training episodes in its provenance: retrain it with "
                        f"`workbench train lstm` (the retarget policy retargets those demonstrations)")
    by_file: dict[str, list[str]] = {}
    for uid in uids:
        file, _, name = uid.rpartition(":")
        by_file.setdefault(file, []).append(name)
    out = []
    for file, names in by_file.items():
        path = _find_episode_file(file, provenance.get("files") or {}, Path(checkpoint))
        infos = {info.name: info for info in list_episodes([path])}
        rate = float(file_env_args(path).get("rate_hz", 10.0))  # frames per second of the recording
        for name in names:
            if name not in infos:
                raise UserError(f"{path} has no episode {name} that {checkpoint} was trained on: restore the "
                                f"demonstrations file it was trained with")
            info = infos[name]
            surface = None if camera is None else _first_frame_surface(path, name, camera)
            out.append(Demonstration(f"{file}:{name}", info.bowl, info.volume, tuple(info.bowl_xy),
                                     info.grains_scooped, info.success, read_joints(info).astype(float), rate,
                                     surface))
    return out


def _first_frame_surface(path: Path, name: str, camera) -> float | None:
    """The barley surface height (m) in an episode's first frame, as the policy perceives its own bowl."""
    from learners.episodes.read import open_episode_file

    with open_episode_file(path) as f:
        obs = f["data"][name]["obs"]
        if "depth" not in obs:
            return None  # recorded without depth: the scoop keeps its demonstrated heights
        rgb, depth = obs["rgb"][0], obs["depth"][0]
    from workbench.perception.bowl import PerceptionError, locate_bowl
    from workbench.perception.surface import barley_surface_from_depth

    try:
        return barley_surface_from_depth(depth, camera, locate_bowl(rgb, depth, camera))
    except PerceptionError:
        return None


def _find_episode_file(recorded: str, files: dict, checkpoint: Path) -> Path:
    candidates = [Path(recorded), *(Path(p) for p in files if Path(p).name == Path(recorded).name),
                  checkpoint.parent / Path(recorded).name]
    for path in candidates:
        if path.is_file():
            return path
    raise UserError(f"the demonstrations {recorded} that {checkpoint} was trained on are missing (looked at "
                    f"{', '.join(str(p) for p in candidates)}): put the file back, or retrain the LSTM")


def choose_demonstration(demonstrations: list[Demonstration], bowl: str) -> Demonstration | None:
    """The successful demonstration in this bowl that carried the most grains (None: none in this bowl)."""
    fitting = [d for d in demonstrations if d.bowl == bowl and d.success]
    return max(fitting, key=lambda d: d.grains) if fitting else None


class RetargetPolicy(Policy):
    """The demonstrated scoop retargeted to the perceived bowl; the planner where that is infeasible;
    optionally the learned policy near the demonstrated positions (see the module docstring).

    Args:
        learned: a `LearnedPolicy` (used only with `learned_within` > 0), or None.
        planner: a `PlannerPolicy`: the fallback; its camera (and bowl setting) are the perception's.
        demonstrations: the scoops to retarget (`load_demonstrations`).
        learned_within: a bowl perceived this close (m) to a demonstration's bowl goes to `learned`;
            0 (the default): retarget there too.
        yaws: turns of the scoop about the bowl's axis to try, rad, in order.
        lookahead_s: the target handed to the loop is the trajectory at t + lookahead (as the planner's).
    """

    name = "retarget"

    def __init__(self, learned, planner, demonstrations: list[Demonstration], learned_within: float = 0.0,
                 yaws=DEFAULT_YAWS, lookahead_s: float = 0.1):
        super().__init__()
        if learned_within < 0:
            raise UserError(f"learned_within must be at least 0 m (got {learned_within}); 0 always retargets")
        if learned_within > 0 and learned is None:
            raise UserError("learned_within > 0 needs the learned policy (learned=LearnedPolicy(...))")
        if not yaws:
            raise UserError("yaws must name at least one turn of the scoop (rad), e.g. (0.0,)")
        self.learned, self.planner = learned, planner
        self.demonstrations = list(demonstrations)
        self.demonstrated_xy = np.array([d.bowl_xy for d in self.demonstrations], dtype=float).reshape(-1, 2)
        self.learned_within, self.yaws, self.lookahead_s = learned_within, tuple(yaws), lookahead_s
        self._planners: dict[str, object] = {}
        self.reset()

    def reset(self) -> None:
        if self.learned is not None:
            self.learned.reset()
        self.planner.reset()
        self.switches = []
        self.mode: str | None = None  # "learned", "retargeted" or "planner", chosen at the first tick
        self.scoop: RetargetedScoop | None = None
        self.estimate = None
        self.failure: str | None = None
        self.t0 = 0.0

    def _planner_for(self, bowl: str, bowl_xy):
        from workbench.planning.scoop import ScoopPlanner

        if bowl not in self._planners:
            self._planners[bowl] = ScoopPlanner(bowl=bowl, bowl_xy=tuple(bowl_xy),
                                                planner_timeout=self.planner.planner_timeout)
        return self._planners[bowl]

    def _start(self, observation: Observation) -> None:
        from workbench.perception.bowl import PerceptionError, locate_bowl

        self.t0 = observation.t
        try:
            self.estimate = locate_bowl(observation.rgb, observation.depth, self.planner.camera, bowl=self.planner.bowl)
        except PerceptionError as err:
            self._fall_back(observation, f"PerceptionError: {err}", switch=False)
            return
        xy = np.asarray(self.estimate.xy, dtype=float)
        nearest = float(np.hypot(*(self.demonstrated_xy - xy).T).min()) if len(self.demonstrated_xy) else np.inf
        if self.learned_within > 0 and nearest <= self.learned_within:
            self.mode = "learned"
            return
        bowl = self.planner.bowl or self.estimate.bowl
        demo = choose_demonstration(self.demonstrations, bowl)
        if demo is None:
            self._fall_back(observation, f"no successful demonstration in the {bowl} bowl to retarget")
            return
        try:
            self.scoop = plan_retargeted(self._planner_for(bowl, xy), demo, xy, observation.joint_pos, self.yaws,
                                         dz=self._surface_shift(observation, demo))
            self.mode = "retargeted"
        except ScoopPlanningError as err:
            self._fall_back(observation, f"retargeted scoop infeasible: {err}")

    def _surface_shift(self, observation: Observation, demo: Demonstration) -> float:
        """How far (m) the barley surface is above the demonstration's (negative: lower), within MAX_SHIFT;
        0 when either is unknown. The scoop follows it: lower barley, a deeper scoop (the floor stops it)."""
        from workbench.perception.surface import barley_surface_from_depth

        now = barley_surface_from_depth(observation.depth, self.planner.camera, self.estimate)
        if now is None or demo.surface_z is None:
            return 0.0
        return float(np.clip(now - demo.surface_z, -MAX_SHIFT, MAX_SHIFT))

    def _fall_back(self, observation: Observation, reason: str, switch: bool = True, kind: str = "") -> None:
        """The planner from the current state; `switch`: log it as a hand-over (not when nothing else ran);
        `kind`: the switch's class for reports (`Switch.kind`; "" is an infeasible retargeting: "other")."""
        if switch:
            self.switches.append(Switch(observation.t, self.mode or "retargeted", "planner", reason, kind))
        self.failure = reason
        self.mode = "planner"
        take_over(self.planner, observation, self.switches)

    def act(self, observation: Observation) -> Action:
        if self.mode is None:
            self._start(observation)
        if self.mode in ("learned", "retargeted") and observation.protective_stops > 0:
            # A replay (learned or open loop) would press again into the second, failing stop.
            self._fall_back(observation, f"protective stop during the {self.mode} scoop: the planner takes over "
                                         f"from the backed-off pose", kind="protective_stop")
        if self.mode == "learned":
            return self.learned.act(observation)
        if self.mode == "planner":
            action = self.planner.act(observation)
            return Action(action.joint_target, "planner", action.done, action.info)
        t = observation.t - self.t0 + self.lookahead_s
        traj = self.scoop.trajectory
        q = traj.sample(min(t, traj.duration))
        phase = "transit" if t < self.scoop.scoop_start_s else "scoop"
        return Action(np.asarray(q, dtype=float).reshape(-1), "retargeted", done=t >= traj.duration + 0.5,
                      info={"phase": phase})

    def diagnostics(self) -> dict:
        """`mode` ("retargeted", "planner", "learned"); `estimate` (the perceived bowl); `retargeted` (the
        demonstration, yaw, lift, timing); `fallback`: why the planner took over; the planner's own
        (`failure`) when it ran."""
        info: dict = {"mode": self.mode}
        if self.mode == "planner":
            info.update(self.planner.diagnostics())
        if self.estimate is not None:
            info["estimate"] = {"xy": [float(v) for v in self.estimate.xy], "bowl": self.estimate.bowl}
        if self.scoop is not None:
            info["retargeted"] = self.scoop.summary()
        if self.failure:
            info["fallback"] = self.failure
        return info

    def close(self) -> None:
        self.planner.close()
        for planner in self._planners.values():
            planner.close()
        self._planners.clear()


def retarget_policy(learned, planner, lstm: Path | str) -> RetargetPolicy:
    """`make_policy`'s retarget policy: the demonstrations are those the LSTM checkpoint `lstm` records."""
    return RetargetPolicy(learned, planner, load_demonstrations(learned.predictor.lstm.meta, lstm, planner.camera))
