"""Retargeting a demonstrated scoop to a bowl elsewhere: its spoon-head path moved with the bowl, IK
along it, collision-checked, timed as it was demonstrated, OMPL for the transit to its entry.

    demo = Demonstration(uid, bowl, volume, bowl_xy, grains, success, joints, rate_hz)
    scoop = plan_retargeted(ScoopPlanner(bowl=demo.bowl), demo, bowl_xy=(0.56, 0.0), q_start=READY_Q)
    scoop.trajectory                               # transit then the scoop, at the control rate

The steps (`workbench.execution.retarget_policy` is the policy that uses them; docs/execution.md):

1. `scoop_entry`, `scoop_end`: the demonstration's scoop starts where the spoon pauses above the bowl
   before it dips (the approach before it is the demonstrator's own transit, which OMPL replaces) and
   ends where the spoon stops moving (the demonstrator's closing hold is left out).
2. `retarget_poses`: the spoon-head poses (forward kinematics of the demonstrated joints) from the
   entry on, moved rigidly with the bowl: translated by the bowl's offset, optionally turned about
   the bowl's vertical axis (the bowl is round, so the shape is the same in the bowl's frame). Heights
   are kept (every bowl stands on the same table), or shifted by `dz` (the policy follows the barley
   surface: lower barley, a deeper scoop).
3. `solve_scoop`: IK along them (`SpoonIK`, seeded from the demonstration's own joints at the entry,
   then from the previous waypoint: one branch), every waypoint and the joint segments between them
   collision-checked. The demonstrator felt its way down to the bowl's floor, so its spoon touches
   the bowl; replayed open loop that contact would press (the protective stop), so a waypoint where
   only the spoon touches the bowl (or, through its floor, the table) is raised, LIFT_STEP at a time up
   to MAX_LIFT (plus any `dz` it was lowered by), until it is free. Any other collision (the arm with
   itself or the table, the master) makes the retargeting infeasible.
4. `time_demonstrated`: the demonstrated time law is kept (how fast the spoon drags decides what stays
   in it), played SLOWDOWN (1.75) times slower, and slower still where the joint limits need it.
5. `plan_retargeted`: the yaws in turn (0 first: the shape as shown) until one works, then the OMPL
   transit from the start joints to the entry, timed by TOPP-RA like the planner's.

Failures raise `ScoopPlanningError` with the planner's stages ("ik", "collision", "planner", "timing"),
or "demonstration" for a demonstration that does not dip into its own recorded bowl.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from planners import JointLimits, TimeParameterizationError, Trajectory, densify, plan_joint_path, time_parameterize
from workbench.errors import UserError
from workbench.planning.retarget_timing import MAX_STRETCH, SLOWDOWN
from workbench.planning.scoop import CONTROL_DT, TRANSIT_STEP, ScoopPlanningError
from workbench.sim.geometry import BOWLS

# Turns of the demonstrated scoop about the bowl's axis, tried in order (rad): 0 first (the shape as shown).
DEFAULT_YAWS = tuple(math.radians(a) for a in (0, 30, -30, 60, -60, 90, -90))
LIFT_STEP = 0.001  # m: a waypoint whose spoon touches the bowl is raised by this much at a time ...
MAX_LIFT = 0.012  # m: ... up to this; still touching, the yaw is unworkable
HOLD_SPEED = 0.01  # m/s: the recording's last samples slower than this are the demonstrator's closing hold
MAX_JUMP = 0.3  # rad between consecutive IK waypoints: more is a wrist flip or a singularity (as scoop.py)
TRANSIT_SCALE = 0.8  # of the joint limits, the planner's transit speed (ScoopParams.transit_scale)
SPOON_LINK = "tool_link"  # the spoon (handle and cup) in the planning world


@dataclass(frozen=True, eq=False)
class Demonstration:
    """One recorded scoop: `joints` (T, 6) rad sampled at `rate_hz`, in a `bowl` ("yellow"/"green") at
    `bowl_xy` (m); `grains` it carried and `success` as recorded; `uid` names it (`file:demo_N`);
    `surface_z`: its barley surface height (m) as perceived in its first frame, None when unknown."""

    uid: str
    bowl: str
    volume: str
    bowl_xy: tuple[float, float]
    grains: int
    success: bool
    joints: np.ndarray
    rate_hz: float
    surface_z: float | None = None


def scoop_entry(positions: np.ndarray, bowl_xy, rim_z: float, radius: float) -> int:
    """Index where the demonstrated scoop starts: the slowest spoon-head sample over the bowl and at
    least 2 cm above its rim before the head first dips to the rim (the pause before the insert; the
    approach before it is the demonstrator's transit, which OMPL replaces).

    Args:
        positions: (T, 3) spoon-head positions, m. bowl_xy: the demonstration's bowl, m.
        rim_z: rim height, m. radius: the rim's inner radius, m.
    """
    p = np.asarray(positions, dtype=float)
    low = np.flatnonzero(p[:, 2] < rim_z + 0.01)
    dip = int(low[0]) if low.size else len(p) - 1
    speed = np.linalg.norm(np.gradient(p, axis=0), axis=1)
    over = np.hypot(p[:, 0] - bowl_xy[0], p[:, 1] - bowl_xy[1]) <= radius
    candidates = [k for k in range(dip) if over[k] and p[k, 2] > rim_z + 0.02]
    if not candidates:
        return max(dip - 1, 0)
    return min(candidates, key=lambda k: speed[k])


def scoop_end(positions: np.ndarray, rate_hz: float, hold_speed: float = HOLD_SPEED) -> int:
    """Index one past the demonstrated scoop's last moving sample: the recording ends with the demonstrator
    holding the spoon nearly still above the bowl (about a second, drifting by millimetres), which a replay
    need not wait through (the loop's outcome lifts and holds on its own, and played slower the hold would
    run past the loop's end).

    Args:
        positions: (T, 3) spoon-head positions, m, sampled at `rate_hz`.
        hold_speed: the closing hold is the last samples slower than this, m/s (the first of them is kept).
    """
    p = np.asarray(positions, dtype=float)
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) * rate_hz  # speed[k]: from sample k to k + 1
    moving = np.flatnonzero(speed > hold_speed)
    return len(p) if not moving.size else min(len(p), int(moving[-1]) + 2)


def retarget_poses(poses: np.ndarray, from_xy, to_xy, yaw: float = 0.0, dz: float = 0.0) -> np.ndarray:
    """Spoon-head poses (T, 4, 4) moved rigidly from a bowl at `from_xy` to one at `to_xy` (m), turned
    by `yaw` (rad, counter-clockwise) about the bowl's vertical axis, and `dz` (m) up."""
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    a, b = np.array([*from_xy, 0.0]), np.array([*to_xy, 0.0])
    out = np.array(poses, dtype=float)
    out[:, :3, :3] = R @ out[:, :3, :3]
    out[:, :3, 3] = (out[:, :3, 3] - a) @ R.T + b + [0.0, 0.0, dz]
    return out


def _free_waypoint(world, ik, pose: np.ndarray, seed: np.ndarray, min_lift: float, max_lift: float, k: int,
                   n: int) -> tuple[np.ndarray, float]:
    """IK for one waypoint, raised from `min_lift` by LIFT_STEP until the spoon is off the bowl: (q, lift)."""
    for lift in np.arange(min_lift, max_lift + 1e-9, LIFT_STEP):
        sol = ik.solve(pose[:3, 3] + [0.0, 0.0, lift], pose[:3, :3], seed)
        if not sol.success:
            raise ScoopPlanningError("ik", f"waypoint {k}/{n} at {np.round(pose[:3, 3], 3).tolist()} unreachable "
                                           f"({1000 * sol.position_error:.1f} mm off)")
        if world.is_valid(sol.q):
            return sol.q, float(lift)
        _only_the_spoon_on_the_bowl(world, sol.q, f"waypoint {k}/{n}")
    raise ScoopPlanningError("collision", f"waypoint {k}/{n}: the spoon still touches the bowl "
                                          f"{1000 * max_lift:.0f} mm up")


def _only_the_spoon_on_the_bowl(world, q: np.ndarray, where: str) -> None:
    hits = world.collisions(q)
    if any(h not in (f"{SPOON_LINK}-bowl", f"{SPOON_LINK}-table") for h in hits):
        raise ScoopPlanningError("collision", f"{where}: {', '.join(hits)}")


def solve_scoop(world, ik, poses: np.ndarray, seed: np.ndarray,
                max_lift: float = MAX_LIFT) -> tuple[np.ndarray, np.ndarray]:
    """Joint path (T, 6) through spoon-head `poses`, and each waypoint's lift (m, at most `max_lift`) off the bowl.

    Each waypoint is solved seeded with the previous one's answer (one IK branch along the scoop) and
    raised until the spoon is off the bowl; then the joint segments between waypoints are checked at
    0.01 rad, and a segment where the spoon touches the bowl raises both its ends a step more.

    Raises:
        ScoopPlanningError: "ik" (unreachable, or a jump of more than MAX_JUMP rad between waypoints) or
            "collision" (anything but the spoon touching the bowl or the table, or the spoon still
            touching it `max_lift` up).
    """
    n = len(poses)
    qs, lifts, q = [], [], np.asarray(seed, dtype=float)
    for k, pose in enumerate(poses):
        q, lift = _free_waypoint(world, ik, pose, q, 0.0, max_lift, k, n)
        qs.append(q)
        lifts.append(lift)
    k = 0
    while k < n - 1:
        bad = next((x for x in densify(np.array(qs[k:k + 2]), 0.01) if not world.is_valid(x)), None)
        if bad is None:
            k += 1
            continue
        _only_the_spoon_on_the_bowl(world, bad, f"between waypoints {k} and {k + 1}")
        higher = max(lifts[k], lifts[k + 1]) + LIFT_STEP
        for j in (k, k + 1):
            qs[j], lifts[j] = _free_waypoint(world, ik, poses[j], qs[j], higher, max_lift, j, n)
        k = max(k - 1, 0)  # raising waypoint k changed the segment before it too
    path = np.array(qs)
    jumps = np.abs(np.diff(path, axis=0)).max(axis=1)
    if jumps.size and jumps.max() > MAX_JUMP:
        k = int(jumps.argmax()) + 1
        raise ScoopPlanningError("ik", f"waypoint {k}/{n}: the IK solution jumps {jumps.max():.2f} rad (a wrist flip)")
    return path, np.array(lifts)


def time_demonstrated(path: np.ndarray, rate_hz: float, limits: JointLimits, max_acceleration: float,
                      dt: float = CONTROL_DT, slowdown: float = 1.0) -> Trajectory:
    """The path at the demonstration's time law: a cubic spline through its waypoints at 1/rate_hz
    spacing, at rest at both ends, played `slowdown` times slower, and slower still (uniformly) until
    its velocities respect `limits` and no joint accelerates faster than `max_acceleration` (rad/s^2).

    Why not the limits' accelerations: the UR5's are not published and the planner's pi rad/s^2 is a
    gentle choice (docs/planning.md); the demonstrations themselves reach 8-16 rad/s^2 (the insert
    stopping on the bowl, the wrist tilting), and slowing them to pi would double the scoop's time
    and change how the barley flows. The caller passes what the demonstration itself did.

    Raises:
        ScoopPlanningError("timing"): it would have to be played more than MAX_STRETCH times slower.
    """
    from scipy.interpolate import CubicSpline

    t = np.arange(len(path)) / rate_hz
    spline = CubicSpline(t, path, bc_type="clamped")
    fine = np.append(np.arange(0.0, t[-1], dt), t[-1])
    speed = float((np.abs(spline(fine, 1)) / limits.velocity_array).max())
    accel = float(np.abs(spline(fine, 2)).max()) / max_acceleration
    stretch = max(slowdown, speed, math.sqrt(accel))
    if stretch > MAX_STRETCH:
        raise ScoopPlanningError("timing", f"the demonstrated timing is {stretch:.1f}x too fast for the joint "
                                           f"limits here (at most {MAX_STRETCH:.0f}x slower is kept)")
    spline = CubicSpline(t * stretch, path, bc_type="clamped")
    ts = np.append(np.arange(0.0, t[-1] * stretch - dt / 2, dt), t[-1] * stretch)
    traj = Trajectory(ts, spline(ts), spline(ts, 1), spline(ts, 2))
    problems = traj.check_limits(replace(limits, acceleration=(max_acceleration * (1 + 1e-6),) * limits.dof))
    if problems:
        raise ScoopPlanningError("timing", problems[0])
    return traj


def peak_acceleration(joints: np.ndarray, rate_hz: float) -> float:
    """The largest joint acceleration (rad/s^2) of a demonstration's own spline (see `time_demonstrated`)."""
    from scipy.interpolate import CubicSpline

    t = np.arange(len(joints)) / rate_hz
    fine = np.linspace(0.0, t[-1], 20 * len(joints))
    return float(np.abs(CubicSpline(t, joints, bc_type="clamped")(fine, 2)).max())


@dataclass(frozen=True, eq=False)
class RetargetedScoop:
    """A demonstration moved to the bowl: `trajectory` (transit then scoop), where the scoop starts (s),
    the demonstration, the yaw (rad), the shift up (m) and the largest lift off the bowl (m)."""

    trajectory: Trajectory
    scoop_start_s: float
    demonstration: str
    yaw: float
    dz: float
    max_lift: float

    def summary(self) -> dict:
        return {"demonstration": self.demonstration, "yaw_deg": round(math.degrees(self.yaw), 1),
                "dz_mm": round(1000 * self.dz, 1), "max_lift_mm": round(1000 * self.max_lift, 1),
                "scoop_start_s": round(self.scoop_start_s, 3),
                "duration_s": round(self.trajectory.duration, 3)}


def plan_retargeted(planner, demo: Demonstration, bowl_xy, q_start: np.ndarray,
                    yaws=DEFAULT_YAWS, dz: float = 0.0, seed: int = 0, slowdown: float = SLOWDOWN) -> RetargetedScoop:
    """Retarget `demo` to a bowl at `bowl_xy` with a `ScoopPlanner`'s world, IK and limits (see the module).

    Args:
        planner: a `ScoopPlanner` for the demonstration's bowl (its world, IK, limits, OMPL settings, dt).
        demo: the demonstration; bowl_xy: the bowl to scoop, m; q_start: the joints now, rad (6,).
        yaws: turns about the bowl's axis to try, rad, in order; seed: OMPL's, for the transit.
        dz: the scoop's shift up, m (negative: deeper; where that reaches the bowl's floor, the lift
            raises it back).
        slowdown: how much slower than demonstrated the scoop is played (`SLOWDOWN`, chosen for the open-loop
            retarget policy; `workbench generate --slowdown` may choose another for the bilateral controller).

    Raises:
        ScoopPlanningError: every yaw failed (IK, collision, timing, transit; the message names each one's
            reason), the start joints collide, or the demonstration does not dip into its own recorded
            bowl (stage "demonstration").
        UserError: `planner` is for another bowl than the demonstration's.
    """
    if demo.bowl != planner.bowl:
        raise UserError(f"the demonstration {demo.uid} scooped the {demo.bowl} bowl, the planner plans for the "
                        f"{planner.bowl} one: retarget a demonstration of the same bowl")
    world, ik, limits = planner.world, planner.ik, planner.limits
    planner.set_bowl(tuple(bowl_xy))
    shape = BOWLS[demo.bowl]
    poses = np.array([world.tcp_matrix(q) for q in demo.joints])
    entry = scoop_entry(poses[:, :3, 3], demo.bowl_xy, shape.floor + shape.depth, shape.top_radius)
    end = max(entry + 2, scoop_end(poses[:, :3, 3], demo.rate_hz))
    # A scoop that never dips into its own recorded bowl is not a shape of that bowl (misrecorded bowl_xy).
    lowest = poses[entry + int(np.argmin(poses[entry:end, 2, 3])), :2, 3]
    if np.hypot(*(lowest - demo.bowl_xy)) > shape.top_radius:
        raise ScoopPlanningError("demonstration", f"{demo.uid} dips {100 * np.hypot(*(lowest - demo.bowl_xy)):.0f} cm "
                                                  f"from its recorded bowl, outside its rim")
    if not world.is_valid(q_start):
        raise ScoopPlanningError("collision", f"the start joints collide: {', '.join(world.collisions(q_start))}")
    # No joint may accelerate harder than the demonstration's hardest (nor than the limits allow anyway).
    max_acceleration = max(float(limits.acceleration_array.max()),
                           peak_acceleration(demo.joints[entry:end], demo.rate_hz))
    errors = []
    for yaw in yaws:
        try:
            moved = retarget_poses(poses[entry:end], demo.bowl_xy, bowl_xy, yaw, dz)
            path, lifts = solve_scoop(world, ik, moved, demo.joints[entry], MAX_LIFT + max(0.0, -dz))
            scoop = time_demonstrated(path, demo.rate_hz, limits, max_acceleration, planner.dt, slowdown)
            transit = plan_joint_path(q_start, path[0], world.is_valid, limits, planner=planner.planner,
                                      timeout=planner.planner_timeout, seed=seed, max_step=TRANSIT_STEP)
            if not transit.success:
                raise ScoopPlanningError("planner", f"transit to the entry: {transit.reason}")
            try:
                timed = time_parameterize(transit.path, limits, planner.dt, velocity_scale=TRANSIT_SCALE,
                                          acceleration_scale=TRANSIT_SCALE)
            except TimeParameterizationError as err:
                raise ScoopPlanningError("timing", f"transit: {err}") from err
        except ScoopPlanningError as err:
            errors.append((yaw, err))
            continue
        trajectory = Trajectory.concatenate([timed, scoop], dt=planner.dt)
        return RetargetedScoop(trajectory, timed.duration, demo.uid, yaw, dz, float(lifts.max()))
    # The stage of the shape as shown (the first yaw); the message names every yaw's reason.
    raise ScoopPlanningError(errors[0][1].stage, "; ".join(f"yaw {math.degrees(y):+.0f} deg: {e}" for y, e in errors))
