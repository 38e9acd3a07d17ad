"""The real-time loop (the paper's section IV-B): sense -> predict -> act, at a fixed rate.

Every tick (default 30 Hz) the slave gets a joint target interpolated between the policy's last two
answers; every prediction tick (default 10 Hz, the rate the demonstrations were recorded at) the loop
senses (Kinect crop, joint angles, wrist wrench) and asks the policy. Targets are clipped to the joint
limits and to 180 deg/s before they reach the arm. After the policy is done (or the time is up) the
scoop is scored by lifting, holding and counting (workbench.sim.outcome).
"""

from __future__ import annotations

import json
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from workbench.errors import UserError
from workbench.execution.policy import Observation, Policy
from workbench.sim.outcome import ScoopOutcome, scoop_outcome


@dataclass(frozen=True)
class LoopConfig:
    """Rates (Hz) and limits of the loop."""

    tick_hz: float = 30.0
    policy_hz: float = 10.0
    max_seconds: float = 15.0

    def __post_init__(self):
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
    """Execute one scoop in `cell` with `policy`; `hooks(cell, t, action)` run after every tick."""
    config = config or LoopConfig()
    arm = cell.slave
    dt = cell.config.physics.time_step
    steps_per_tick = max(1, int(round(1.0 / (config.tick_hz * dt))))
    tick_dt = steps_per_tick * dt
    ticks_per_prediction = int(round(config.tick_hz / config.policy_hz))
    max_step = arm.MAX_VELOCITY * tick_dt
    policy.reset()
    command = arm.get_q()
    segment_start, goal = command.copy(), command.copy()
    ticks_by_policy: Counter = Counter()
    latencies, log = [], []
    max_target_step = 0.0
    action = None
    wall_start = time.perf_counter()
    n_ticks = int(config.max_seconds / tick_dt)
    tick = 0
    for tick in range(n_ticks):
        t = tick * tick_dt
        phase_k = tick % ticks_per_prediction
        if phase_k == 0:
            start = time.perf_counter()
            rgb, depth = cell.camera.capture()
            obs = Observation(t=t, rgb=rgb, depth=depth, joint_pos=arm.get_q(), ft=arm.read_ft())
            action = policy.act(obs)
            latencies.append((time.perf_counter() - start) * 1000)
            ticks_by_policy[action.source] += 1
            segment_start = command.copy()
            goal = np.clip(np.asarray(action.joint_target, dtype=float), arm.LOWER, arm.UPPER)
            log.append({"t": round(t, 4), "source": action.source, "target": goal.round(5).tolist(),
                        **{k: v for k, v in action.info.items() if isinstance(v, (int, float, str))}})
            if action.done:
                break
        # Linear interpolation to the goal over one prediction period, then the speed limit.
        alpha = (phase_k + 1) / ticks_per_prediction
        desired = segment_start + alpha * (goal - segment_start)
        step = np.clip(desired - command, -max_step, max_step)
        max_target_step = max(max_target_step, float(np.abs(step).max()))
        command = np.clip(command + step, arm.LOWER, arm.UPPER)
        arm.command(command, step / tick_dt)
        cell.step(steps_per_tick)
        for hook in hooks:
            hook(cell, t, action)
    duration = (tick + 1) * tick_dt
    wall = time.perf_counter() - wall_start
    outcome = scoop_outcome(cell)
    lat = np.array(latencies) if latencies else np.zeros(1)
    info = {}
    planner = getattr(policy, "planner", policy)  # the hybrid's planner, or the planner policy itself
    if getattr(planner, "estimate", None) is not None:
        info["estimate"] = {"xy": [float(v) for v in planner.estimate.xy], "bowl": planner.estimate.bowl}
    if getattr(planner, "failure", None):
        info["failure"] = planner.failure
    return RunResult(outcome=outcome, duration=duration, ticks_by_policy=dict(ticks_by_policy),
                     switches=[asdict(s) for s in policy.switches],
                     latency_ms={"mean": float(lat.mean()), "p95": float(np.percentile(lat, 95)),
                                 "max": float(lat.max())},
                     real_time_factor=duration / wall, max_target_step=max_target_step, log=log, info=info)
