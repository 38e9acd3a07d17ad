"""What a scoop is made of: its parameters (`ScoopParams`), the planned result (`ScoopPlan`) and the
failure (`ScoopPlanningError`). The planner that makes one is `workbench.planning.scoop.ScoopPlanner`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np

from planners import Trajectory
from workbench.errors import UserError

FAILURE_STAGES = ("ik", "collision", "planner", "timing")


@dataclass(frozen=True)
class ScoopParams:
    """The scoop's shape and speed (metres, radians, seconds). Defaults scoop both bowls, both volumes.

    Args:
        depth: cup floor below the barley surface during the drag, m (0.005-0.03).
        drag_length: length of the drag along the drag direction, m (0-0.05).
        tilt: rotation of the cup back towards level after the drag, rad (0-pitch).
        pitch: forward tip of the cup during insert and drag, rad (0.2-0.8).
        yaw: drag direction relative to the base->bowl direction, rad (counter-clockwise).
        roll: spoon turned about its handle (the wrist's last joint), rad (|roll| <= 0.5).
        drag_offset: where the drag is centred, along d from the bowl centre, m.
        approach_height: head above the rim where the insert starts, m.
        lift_height: head above the rim where the scoop ends, m.
        tilt_rise: head rise during the tilt, m.
        floor_clearance: lowest cup point above the bowl's floor, m.
        insert_speed, drag_speed, tilt_speed, lift_speed: spoon-head speed caps, m/s (the tilt counts
            TILT_TRAVEL m per radian turned on top of the head's travel).
        transit_scale: fraction (0, 1] of the joint velocity/acceleration limits for the transit.
        scoop_scale: the same fraction for the Cartesian phases.
        waypoint_spacing: spoon-head distance between IK waypoints, m.
        waypoint_turn: spoon-head rotation between IK waypoints, rad.
    """

    depth: float = 0.015
    drag_length: float = 0.02
    tilt: float = math.radians(30)
    pitch: float = math.radians(55)
    yaw: float = math.radians(90)
    roll: float = 0.0
    drag_offset: float = -0.008
    approach_height: float = 0.05
    lift_height: float = 0.06
    tilt_rise: float = 0.01
    floor_clearance: float = 0.004
    insert_speed: float = 0.1
    drag_speed: float = 0.05
    tilt_speed: float = 0.08
    lift_speed: float = 0.12
    transit_scale: float = 0.8
    scoop_scale: float = 1.0
    waypoint_spacing: float = 0.01
    waypoint_turn: float = math.radians(6)

    def __post_init__(self) -> None:
        ranges = {"depth": (0.0, 0.04), "drag_length": (0.0, 0.06), "pitch": (0.0, 1.2), "roll": (-0.6, 0.6),
                  "approach_height": (0.01, 0.3), "lift_height": (0.0, 0.3), "tilt_rise": (0.0, 0.05),
                  "floor_clearance": (0.0, 0.02), "transit_scale": (1e-3, 1.0), "scoop_scale": (1e-3, 1.0),
                  "waypoint_spacing": (0.001, 0.02), "waypoint_turn": (0.01, 0.3)}
        for name, (lo, hi) in ranges.items():
            v = getattr(self, name)
            if not lo <= v <= hi:
                raise UserError(f"ScoopParams.{name}={v} is outside [{lo}, {hi}]: choose a value inside")
        if not 0.0 <= self.tilt <= self.pitch + 0.5:
            raise UserError(f"ScoopParams.tilt={self.tilt:.3f} rad must be in [0, pitch + 0.5]")
        for name in ("insert_speed", "drag_speed", "tilt_speed", "lift_speed"):
            if getattr(self, name) <= 0:
                raise UserError(f"ScoopParams.{name} must be a positive speed in m/s")

    def varied(self, rng: np.random.Generator, amount: float = 1.0) -> ScoopParams:
        """A random variation around these parameters (uniform, +-`amount` times VARIATION)."""
        changes = {name: getattr(self, name) + amount * rng.uniform(-spread, spread)
                   for name, spread in VARIATION.items()}
        changes["depth"] = max(0.004, changes["depth"])
        changes["drag_length"] = max(0.0, changes["drag_length"])
        changes["tilt"] = max(0.0, changes["tilt"])
        return replace(self, **changes)


# Half-widths of `ScoopParams.varied` (metres, radians): a range the default scoop tolerates.
VARIATION = {"depth": 0.004, "drag_length": 0.005, "tilt": math.radians(8), "pitch": math.radians(4),
             "yaw": math.radians(10), "drag_offset": 0.002}


class ScoopPlanningError(RuntimeError):
    """No scoop: `stage` is one of FAILURE_STAGES ("ik", "collision", "planner", "timing")."""

    def __init__(self, stage: str, message: str):
        super().__init__(f"{stage}: {message}")
        self.stage = stage
        self.message = message


@dataclass(frozen=True, eq=False)
class ScoopPlan:
    """A planned scoop.

    Attributes:
        trajectory: the whole motion at the control rate (t s, q rad, qd, qdd), rest to rest.
        phases: (name, start index, end index) into the trajectory's samples, in order.
        joint_waypoints: per phase, the (N, 6) joint path that was timed, rad.
        surface_z: the barley surface height the scoop was planned for, m.
        params: the parameters used.
        timings: wall seconds spent in "ik", "planner", "timing", "total".
    """

    trajectory: Trajectory
    phases: tuple[tuple[str, int, int], ...]
    joint_waypoints: dict[str, np.ndarray]
    surface_z: float
    params: ScoopParams
    timings: dict[str, float] = field(default_factory=dict)

    def phase_of(self, k: int) -> str:
        """Name of the phase that sample `k` belongs to."""
        for name, a, b in self.phases:
            if a <= k <= b:
                return name
        return self.phases[-1][0]


def params_to_dict(params: ScoopParams) -> dict[str, float]:
    """The parameters as plain floats (for HDF5 attributes and JSON)."""
    return {f.name: float(getattr(params, f.name)) for f in fields(params)}
