"""The real-time loop (the paper's section IV-B): sense -> predict -> act, at a fixed rate.

Every tick (default 30 Hz) the slave gets a joint target interpolated between the policy's last two
answers; every prediction tick (default 10 Hz, the rate the demonstrations were recorded at) the loop
senses (Kinect crop, joint angles, wrist wrench) and asks the policy. Targets are clipped to the joint
limits and to 180 deg/s before they reach the arm. After the policy is done (or the time is up) the
scoop is scored by lifting, holding and counting (workbench.sim.outcome).

A protective stop (`workbench.sim.safety`, run by the servo) watches the slave's filtered wrist force
at every physics step: above `LoopConfig.safety.force_limit` (150 N) the arm holds within the tick,
backs off 3 cm along the contact force and the policy resumes from there; a second stop within
`recovery_s` (2 s) of the back-off ends the run as a failure (docs/execution.md).
"""

from __future__ import annotations

import json
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from workbench.execution.env import ScoopEnv
from workbench.execution.loop_config import LoopConfig  # the loop's configuration, importable from here too
from workbench.execution.policy import Observation, Policy
from workbench.sim.outcome import ScoopOutcome


@dataclass
class RunResult:
    """One executed scoop.

    Attributes:
        outcome: grains in the spoon after lift-and-hold, success.
        duration: simulated seconds until the policy finished.
        ticks_by_policy: prediction ticks each policy was in control of.
        switches: hand-overs with their reasons.
        latency_ms: sense-predict-act time per prediction tick (ms): mean, p95, max.
        real_time_factor: simulated seconds per wall second of the whole loop, physics included.
        max_target_step: largest commanded joint change per tick (rad), <= 180 deg/s x tick.
        log: per prediction tick: t, source, target, confidence ratio, phase.
        info: anything else (perception error, planner failure).
        safety: the protective stop's record (`ForceGuard.summary`): force_limit and peak_force (N, the
            slave's filtered wrist force), time_above_limit (s), protective_stops (t, force_n, force,
            tcp each), stopped (a stop ended the run: scored a failure).
    """

    outcome: ScoopOutcome
    duration: float
    ticks_by_policy: dict[str, int]
    switches: list[dict]
    latency_ms: dict[str, float]
    real_time_factor: float
    max_target_step: float
    log: list[dict] = field(default_factory=list)
    info: dict = field(default_factory=dict)
    safety: dict = field(default_factory=dict)

    @property
    def learned_share(self) -> float:
        total = sum(self.ticks_by_policy.values())
        return self.ticks_by_policy.get("learned", 0) / total if total else 0.0

    def to_dict(self) -> dict:
        d = asdict(self)
        d["outcome"] = self.outcome.to_dict()
        d["learned_share"] = self.learned_share
        return d

    def save_json(self, path: Path) -> Path:
        Path(path).write_text(json.dumps(self.to_dict(), indent=1, default=_jsonable))
        return Path(path)


def _jsonable(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    raise TypeError(f"not JSON-serialisable: {type(value).__name__}")


def run_episode(cell, policy: Policy, config: LoopConfig | None = None,
                hooks: Sequence[Callable[[object, float, object], None]] = ()) -> RunResult:
    """Execute one scoop in `cell` with `policy`; `hooks(cell, t, action)` run after every tick.

    The loop drives the cell's env (`ScoopEnv.around(cell)`), the same stepping, protective stop and
    scoring as Gymnasium's `step`: at every prediction tick it senses, asks the policy and aims the
    executor (`env.apply`), then runs the period (`env.run_period`) unless the policy is done.
    """
    config = config or LoopConfig()
    # A policy that may scoop twice (the hybrid's payload check) gets the second scoop's time on top.
    env = ScoopEnv.around(cell, loop=config, max_seconds=config.max_seconds + getattr(policy, "retry_seconds", 0.0))
    guard = env.servo.guard
    policy.reset()
    ticks_by_policy: Counter = Counter()
    latencies, log = [], []
    action = None
    done = False

    def after_tick(t: float) -> None:
        for hook in hooks:
            hook(cell, t, action)

    wall_start = time.perf_counter()
    while env.running:
        start = time.perf_counter()
        t = env.t
        # A policy that does not say (no Policy base) reads every crop.
        sensed = cell.sense(images=getattr(policy, "wants_images", lambda: True)())
        action = policy.act(Observation(t=t, **sensed, protective_stops=len(guard.stops),
                                        contact_force=guard.filtered.copy()))
        latencies.append((time.perf_counter() - start) * 1000)
        ticks_by_policy[action.source] += 1
        goal = env.apply(action.joint_target, action.contact_force)
        log.append({"t": round(t, 4), "source": action.source, "target": goal.round(5).tolist(),
                    **{k: v for k, v in action.info.items() if isinstance(v, (int, float, str))}})
        if action.done:
            done = True
            break
        env.run_period(on_tick=after_tick)
    # As before the servo existed: a policy that finishes at tick k reports k + 1 ticks.
    duration = (env.servo.tick + 1 if done else env.servo.tick) * env.servo.tick_dt
    wall = time.perf_counter() - wall_start
    env.finish()  # lift, hold, count; a protective stop that ended the run scores a failure
    lat = np.array(latencies) if latencies else np.zeros(1)
    return RunResult(outcome=env.outcome, duration=duration, ticks_by_policy=dict(ticks_by_policy),
                     switches=[asdict(s) for s in policy.switches],
                     latency_ms={"mean": float(lat.mean()), "p95": float(np.percentile(lat, 95)),
                                 "max": float(lat.max())},
                     real_time_factor=duration / wall, max_target_step=env.servo.max_target_step, log=log,
                     info=policy.diagnostics(), safety=guard.summary())
