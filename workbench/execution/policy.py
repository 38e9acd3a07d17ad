"""The policy interface of the real-time loop: `reset()`, then `act(observation)` once per prediction tick.

A policy never sees the simulator: it gets what the robot senses (the Kinect crop, joint angles, the
wrist wrench) and returns the slave's next joint target. The loop (`workbench.execution.loop`)
interpolates between targets at the control rate and enforces the joint limits and 180 deg/s.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Observation:
    """What the robot senses at a prediction tick.

    Attributes:
        t: seconds since the episode started.
        rgb: (130,130,3) uint8 Kinect crop; None at a tick whose policy said it reads no image
            (`Policy.wants_images`).
        depth: (130,130) float32 Kinect depth crop, metres (0 = no reading); None with rgb.
        joint_pos: (6,) slave joint angles, rad.
        ft: (6,) slave wrist wrench, gravity-compensated, sensor frame (N, N m).
        protective_stops: protective stops so far this episode (`workbench.sim.safety`): what a UR
            controller reports to its program. A stop between two prediction ticks (an impact is over
            within a tick, faster than any 10 Hz signal) shows here at the next tick.
        contact_force: (3,) the slave's contact force, world frame, low-passed at 5 Hz (N): what the master
            reflects to the operator in teaching (the episodes' `obs/reflected_force`); None where the caller
            has none (the loop always gives it).
    """

    t: float
    rgb: np.ndarray | None
    depth: np.ndarray | None
    joint_pos: np.ndarray
    ft: np.ndarray
    protective_stops: int = 0
    contact_force: np.ndarray | None = None

    def as_obs_dict(self) -> dict[str, np.ndarray]:
        """Keyed like the HDF5 episode's `obs` group (what the learners read)."""
        return {"rgb": self.rgb, "depth": self.depth, "joint_pos": self.joint_pos, "ft": self.ft,
                "reflected_force": self.contact_force}


@dataclass(frozen=True)
class Action:
    """A policy's answer.

    Attributes:
        joint_target: (6,) the slave's joint target for the next prediction tick, rad.
        source: which policy produced it ("learned", "planner").
        done: the policy considers the scoop finished.
        info: signals worth logging (confidence ratios, the planner's phase, ...).
        contact_force: (3,) the contact force the policy expects at the target (N, world frame; a force-aware
            learner's prediction), or None. The bilateral executor's hand pushes against it as the demonstrator
            pushed against what they felt, so the spoon goes as deep as the force says; the servo ignores it.
    """

    joint_target: np.ndarray
    source: str
    done: bool = False
    info: dict = field(default_factory=dict)
    contact_force: np.ndarray | None = None


@dataclass(frozen=True)
class Switch:
    """A hand-over between policies, logged with its reason.

    `kind` classifies it for reports ("" when a policy does not say): the hybrid's are "placement",
    "confidence" (with the deciding `signal`), "force", "protective_stop", "payload", "planner_failure" and
    "hand_back".
    """

    t: float
    from_policy: str
    to_policy: str
    reason: str
    kind: str = ""
    signal: str = ""


class Policy(ABC):
    """Base class. `switches` lists the hand-overs of the current episode (empty for single policies)."""

    name: str = "policy"
    # Seconds the loop adds to its horizon (`LoopConfig.max_seconds`) for this policy: a second attempt's
    # time (the hybrid's planner scoop after an empty learned one, `workbench.execution.payload`).
    retry_seconds: float = 0.0

    def __init__(self) -> None:
        self.switches: list[Switch] = []

    @abstractmethod
    def reset(self) -> None:
        """Start a new episode (clear recurrent state and plans)."""

    @abstractmethod
    def act(self, observation: Observation) -> Action:
        """The joint target for the next prediction tick."""

    def wants_images(self) -> bool:
        """Whether the next `act` reads the Kinect crop: when False the loop renders none (the crop is
        ~40 % of a planner tick) and the observation's rgb and depth are None."""
        return True

    def diagnostics(self) -> dict:
        """Plain data about the episode so far worth reporting (the planner's bowl estimate, its failure);
        `run_episode` puts it in `RunResult.info`. Empty unless a policy has something to say."""
        return {}

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release resources (planning worlds)."""
