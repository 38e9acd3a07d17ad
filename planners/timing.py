"""Time-optimal parameterisation of joint paths with TOPP-RA, sampled at the control rate.

`time_parameterize(path, limits, dt)` fits a cubic spline through the (densified) waypoints, asks
TOPP-RA for the fastest timing that respects the joint velocity and acceleration limits, starting and
ending at rest, and samples the result every `dt` seconds. TOPP-RA enforces the limits at its grid
points only; if the sampled trajectory exceeds a limit in between, the whole trajectory is slowed
uniformly (time scaled by the worst ratio), so the returned samples always respect the limits.
"""

from __future__ import annotations

import functools
import importlib
import logging
import sys
import types

import numpy as np

from planners.interpolate import as_path, densify, remove_duplicates
from planners.limits import JointLimits
from planners.trajectory import Trajectory

DEFAULT_DT = 1.0 / 240.0  # s, the cell's physics (and control) period
_MAX_STRETCHES = 8
_STRETCH_MARGIN = 1.002


class TimeParameterizationError(RuntimeError):
    """TOPP-RA found no timing for the path (e.g. an infeasible constraint or a degenerate spline)."""


class _DeferredPyplot(types.ModuleType):
    """Stands in for matplotlib.pyplot while TOPP-RA is imported; the real pyplot is imported on first use."""

    def __getattr__(self, name: str):
        return getattr(importlib.import_module("matplotlib.pyplot"), name)


def _import_toppra_without_pyplot():
    """TOPP-RA imports matplotlib.pyplot when it is imported, for plotting helpers we never call: ~0.3 s of
    every process that times a path (a whole `workbench run` is ~6 s). A stand-in is registered for the
    import only, so TOPP-RA's modules hold it and every other import gets the real pyplot. (The standard
    library's LazyLoader does not help: the import statement reads the module's `__spec__`, which loads it.)"""
    stub = None
    if "matplotlib.pyplot" not in sys.modules:
        stub = sys.modules["matplotlib.pyplot"] = _DeferredPyplot("matplotlib.pyplot")
    try:
        import toppra
        import toppra.algorithm
        import toppra.constraint
    finally:
        if stub is not None and sys.modules.get("matplotlib.pyplot") is stub:
            del sys.modules["matplotlib.pyplot"]
    return toppra


@functools.lru_cache(maxsize=1)
def _toppra():
    toppra = _import_toppra_without_pyplot()
    # TOPP-RA logs (and formats arrays for) every call at INFO/DEBUG level.
    logging.getLogger("toppra").setLevel(logging.WARNING)
    return toppra


def preload() -> None:
    """Import TOPP-RA now instead of at the first `time_parameterize` (~0.3-0.9 s): for a process that forks
    workers, so that they do not each import it again."""
    _toppra()


@functools.lru_cache(maxsize=64)
def _constraints(velocity: tuple[float, ...], acceleration: tuple[float, ...]) -> list:
    """TOPP-RA's joint velocity and acceleration constraints. They hold only the limits (the path is
    passed when they are evaluated), so one pair serves every path; building them costs ~0.6 ms
    (their constructors format the limit arrays for log messages)."""
    ta = _toppra()
    v, a = np.array(velocity), np.array(acceleration)
    return [ta.constraint.JointVelocityConstraint(np.stack([-v, v], axis=1)),
            ta.constraint.JointAccelerationConstraint(np.stack([-a, a], axis=1))]


LIMIT_SLACK = 1e-3  # rad a waypoint may lie beyond a position limit before time_parameterize refuses it


def time_parameterize(
    path: np.ndarray,
    limits: JointLimits,
    dt: float = DEFAULT_DT,
    max_waypoint_step: float = 0.05,
    gridpoints: int | None = None,
    velocity_scale: float = 1.0,
    acceleration_scale: float = 1.0,
    min_duration: float = 0.0,
) -> Trajectory:
    """Time-parameterise a joint path, rest to rest, and sample it every `dt` seconds.

    Args:
        path: (N, dof) waypoints, rad; consecutive waypoints are meant to be joined by straight
            segments (an OMPL path). They are densified to `max_waypoint_step` before the spline is
            fitted so that the spline stays within a small fraction of that step of the segments.
        limits: joint velocity (rad/s) and acceleration (rad/s^2) limits to respect.
        dt: sample period of the output (the control period), seconds.
        max_waypoint_step: spacing of spline knots along the path, rad.
        gridpoints: number of TOPP-RA grid points (default: 2 per knot, 20 to 400).
        velocity_scale, acceleration_scale: fractions (0, 1] of the limits to use.
        min_duration: play the path no faster than this, seconds (e.g. a Cartesian length over a
            Cartesian speed cap); a slower timing is the time-optimal one stretched uniformly.

    Returns:
        A Trajectory with t = 0, dt, 2 dt, ...; it starts and ends at rest and its samples respect the
        (scaled) limits. A path whose waypoints all coincide gives a one-sample trajectory.

    Raises:
        ValueError: a waypoint outside the joint position limits (or a malformed path).
        TimeParameterizationError: when TOPP-RA fails.
    """
    if dt <= 0:
        raise ValueError(f"dt must be positive (the control period in seconds), got {dt}")
    p = remove_duplicates(as_path(path, limits.dof))
    # 1 mrad of slack: a measured joint state may sit a hair past a limit (Bullet enforces limits softly)
    outside = (p < limits.lower_array - LIMIT_SLACK) | (p > limits.upper_array + LIMIT_SLACK)
    if outside.any():
        k, j = np.argwhere(outside)[0]
        raise ValueError(f"waypoint {k} has joint {j} at {p[k, j]:.4f} rad, outside its limits "
                         f"[{limits.lower_array[j]:.4f}, {limits.upper_array[j]:.4f}]: plan within the limits "
                         f"(JointLimits.clip) before timing")
    if len(p) == 1:
        return Trajectory.stationary(p[0], 0.0, dt)
    lim = limits.scaled(velocity_scale, acceleration_scale)
    p = densify(p, max_waypoint_step)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    ta = _toppra()
    try:
        spline = ta.SplineInterpolator(s, p)
        constraints = _constraints(lim.velocity, lim.acceleration)
        n_grid = gridpoints or int(np.clip(2 * len(p), 20, 400))
        grid = np.linspace(0.0, s[-1], n_grid)
        instance = ta.algorithm.TOPPRA(constraints, spline, gridpoints=grid, solver_wrapper="seidel",
                                       parametrizer="ParametrizeConstAccel")
        instance.compute_parameterization(0.0, 0.0)
        data = instance.problem_data
        timed = None
        if data.return_code == ta.algorithm.ParameterizationReturnCode.Ok:
            timed = _ConstAccelTiming(spline, np.asarray(data.gridpoints), np.asarray(data.sd_vec))
    except Exception as err:  # TOPP-RA raises assorted errors on degenerate input
        raise TimeParameterizationError(f"TOPP-RA failed on a {len(p)}-knot path: {err}") from err
    if timed is None or not np.isfinite(timed.duration) or timed.duration <= 0:
        raise TimeParameterizationError(
            f"TOPP-RA found no feasible timing for a {len(p)}-knot path of length {s[-1]:.3f} rad "
            "(check that the limits are positive and the path is not degenerate)")

    # TOPP-RA holds the limits at its grid points; between them the spline may exceed them a little.
    # Then play the whole timing slower by `stretch` (velocities / stretch, accelerations /
    # stretch^2) until the samples respect the limits.
    stretch = max(1.0, float(min_duration) / float(timed.duration))
    for _ in range(_MAX_STRETCHES):
        duration = float(timed.duration) * stretch
        k = int(np.ceil(duration / dt - 1e-9)) + 1
        tau = np.minimum(np.arange(k) * dt, duration) / stretch
        q, qd, qdd = timed(tau), timed(tau, 1) / stretch, timed(tau, 2) / stretch**2
        excess = max(float(np.max(np.abs(qd) / lim.velocity_array)),
                     float(np.sqrt(np.max(np.abs(qdd) / lim.acceleration_array))))
        if excess <= 1.0:
            break
        stretch *= excess * _STRETCH_MARGIN
    else:
        raise TimeParameterizationError(f"the timed spline still exceeds the limits by {excess:.3f}x after "
                                        f"slowing it {stretch:.3f}x (the path may have a kink)")
    q[0], q[-1] = p[0], p[-1]
    qd[0] = qd[-1] = 0.0
    qdd[-1] = 0.0
    return Trajectory(np.arange(k) * dt, q, qd, qdd)


class _ConstAccelTiming:
    """TOPP-RA's constant-acceleration timing (ParametrizeConstAccel), evaluated vectorised.

    Between grid points s_i the path speed sd changes at the constant rate
    u_i = (sd_{i+1}^2 - sd_i^2) / (2 (s_{i+1} - s_i)); TOPP-RA's own evaluator loops in Python
    over every sample, which dominated the cost of timing a scoop.
    """

    def __init__(self, path, gridpoints: np.ndarray, sd: np.ndarray):
        self._path = path
        self._s = gridpoints
        self._sd = np.maximum(sd, 0.0)
        ds = np.diff(gridpoints)
        self._u = (self._sd[1:] ** 2 - self._sd[:-1] ** 2) / (2.0 * ds)
        with np.errstate(divide="ignore"):
            self._t = np.concatenate([[0.0], np.cumsum(2.0 * ds / (self._sd[:-1] + self._sd[1:]))])
        self.duration = float(self._t[-1])

    def __call__(self, ts: np.ndarray, order: int = 0) -> np.ndarray:
        ts = np.asarray(ts, dtype=float)
        i = np.clip(np.searchsorted(self._t, ts, side="right") - 1, 0, len(self._u) - 1)
        tau = ts - self._t[i]
        u = self._u[i]
        sd = self._sd[i] + u * tau
        s = np.minimum(self._s[i] + self._sd[i] * tau + 0.5 * u * tau**2, self._s[-1])
        if order == 0:
            return self._path(s)
        if order == 1:
            return self._path(s, 1) * sd[:, None]
        return self._path(s, 2) * sd[:, None] ** 2 + self._path(s, 1) * u[:, None]


def retime_segments(paths: list[np.ndarray], limits: JointLimits, dt: float = DEFAULT_DT,
                    scales: list[float] | None = None, **kwargs) -> Trajectory:
    """Time-parameterise several paths rest to rest and play them one after another.

    Args:
        paths: joint paths (N_i, dof), rad, each starting where the previous one ends.
        limits: joint limits.
        dt: control period, seconds.
        scales: per path, the fraction (0, 1] of the velocity and acceleration limits to use
            (slow drags through barley, fast transits); default 1 for all.
        **kwargs: passed to `time_parameterize`.
    """
    if scales is None:
        scales = [1.0] * len(paths)
    if len(scales) != len(paths):
        raise ValueError(f"give one scale per path: {len(paths)} paths, {len(scales)} scales")
    parts = [time_parameterize(p, limits, dt, velocity_scale=s, acceleration_scale=s, **kwargs)
             for p, s in zip(paths, scales, strict=True)]
    return Trajectory.concatenate(parts, dt=dt)
