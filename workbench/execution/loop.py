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
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from workbench.errors import UserError
from workbench.execution.policy import Observation, Policy
from workbench.sim.outcome import ScoopOutcome, scoop_outcome
from workbench.sim.safety import SafetyConfig

EXECUTORS = ("bilateral", "servo")


@dataclass(frozen=True)
class LoopConfig:
    """Rates (Hz) and limits of the loop; `safety`: the protective stop (force limit, N, and its reaction).

    `executor`: how a target reaches the slave. "bilateral" (the default): as the demonstrations were made,
    the target pushing the master's handle through the force-reflecting bilateral controller, moved every
    physics step (`workbench.teleop.follower.BilateralServo`); "servo": the stiff joint servo, the target
    stepped every control tick (`workbench.sim.servo.JointServo`, how every run before 2026-12-22 executed).
    """

    tick_hz: float = 30.0
    policy_hz: float = 10.0
    max_seconds: float = 15.0
    safety: SafetyConfig = SafetyConfig()
    executor: str = "bilateral"

    def __post_init__(self):
        if self.executor not in EXECUTORS:
            raise UserError(f"executor {self.executor!r} is unknown: use {' or '.join(EXECUTORS)}")
        if self.tick_hz <= 0 or self.policy_hz <= 0 or self.policy_hz > self.tick_hz:
            raise UserError(f"rates must satisfy 0 < policy_hz ({self.policy_hz}) <= tick_hz ({self.tick_hz})")
        ratio = self.tick_hz / self.policy_hz
        if abs(ratio - round(ratio)) > 1e-9:
            raise UserError(f"tick_hz ({self.tick_hz}) must be a whole multiple of policy_hz ({self.policy_hz})")
        if self.max_seconds <= 0:
            raise UserError(f"max_seconds must be positive (got {self.max_seconds})")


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


def make_servo(cell, config: LoopConfig):
    """The slave's servo for `config.executor` (a `JointServo` or its bilateral subclass)."""
    if config.executor == "bilateral":
        from workbench.teleop.follower import BilateralServo

        return BilateralServo(cell, config.tick_hz, config.policy_hz, safety=config.safety)
    from workbench.sim.servo import JointServo

    return JointServo(cell, config.tick_hz, config.policy_hz, safety=config.safety)


def run_episode(cell, policy: Policy, config: LoopConfig | None = None,
                hooks: Sequence[Callable[[object, float, object], None]] = ()) -> RunResult:
    """Execute one scoop in `cell` with `policy`; `hooks(cell, t, action)` run after every tick.

    The cell API `ScoopEnv` wraps does the work: `cell.sense()` at every prediction tick and a
    `JointServo` for the control ticks in between (the env's `step` is one such period).
    """
    config = config or LoopConfig()
    servo = make_servo(cell, config)
    policy.reset()
    ticks_by_policy: Counter = Counter()
    latencies, log = [], []
    action = None
    done = False

    def after_tick(t: float) -> None:
        for hook in hooks:
            hook(cell, t, action)

    wall_start = time.perf_counter()
    n_ticks = int(config.max_seconds / servo.tick_dt)
    while servo.tick < n_ticks:
        start = time.perf_counter()
        t = servo.t
        # A policy that does not say (no Policy base) reads every crop.
        sensed = cell.sense(images=getattr(policy, "wants_images", lambda: True)())
        action = policy.act(Observation(t=t, **sensed, protective_stops=len(servo.guard.stops),
                                        contact_force=servo.guard.filtered.copy()))
        latencies.append((time.perf_counter() - start) * 1000)
        ticks_by_policy[action.source] += 1
        goal = servo.set_goal(action.joint_target, action.contact_force)
        log.append({"t": round(t, 4), "source": action.source, "target": goal.round(5).tolist(),
                    **{k: v for k, v in action.info.items() if isinstance(v, (int, float, str))}})
        if action.done:
            done = True
            break
        servo.run_period(max_ticks=n_ticks - servo.tick, on_tick=after_tick)
        if servo.guard.failed:
            break  # a second stop inside the recovery window: the run ends here, a failure
    # As before the servo existed: a policy that finishes at tick k reports k + 1 ticks.
    duration = (servo.tick + 1 if done else servo.tick) * servo.tick_dt
    wall = time.perf_counter() - wall_start
    outcome = scoop_outcome(cell)
    if servo.guard.failed:
        outcome = replace(outcome, success=False)
    lat = np.array(latencies) if latencies else np.zeros(1)
    info = policy.diagnostics()
    max_target_step = servo.max_target_step
    return RunResult(outcome=outcome, duration=duration, ticks_by_policy=dict(ticks_by_policy),
                     switches=[asdict(s) for s in policy.switches],
                     latency_ms={"mean": float(lat.mean()), "p95": float(np.percentile(lat, 95)),
                                 "max": float(lat.max())},
                     real_time_factor=duration / wall, max_target_step=max_target_step, log=log, info=info,
                     safety=servo.guard.summary())
