"""A time-parameterised joint trajectory: plain arrays, sampled at the control rate.

`Trajectory` is what every planner returns and what the executor plays back (one sample per control
tick). It is immutable: its arrays are read-only copies.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from planners.limits import JointLimits

_FIELDS = ("t", "q", "qd", "qdd")


def _frozen(a, name: str, ndim: int) -> np.ndarray:
    out = np.array(a, dtype=np.float64)  # a copy
    if out.ndim != ndim:
        raise ValueError(f"Trajectory.{name} must have {ndim} dimension(s), got shape {out.shape}")
    if not np.all(np.isfinite(out)):
        raise ValueError(f"Trajectory.{name} contains NaN or infinite values")
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Joint positions and their derivatives at increasing times.

    Attributes:
        t: (K,) times, seconds, strictly increasing (usually 0, dt, 2 dt, ... at the control rate).
        q: (K, dof) joint positions, rad.
        qd: (K, dof) joint velocities, rad/s.
        qdd: (K, dof) joint accelerations, rad/s^2.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "t", _frozen(self.t, "t", 1))
        for name in ("q", "qd", "qdd"):
            object.__setattr__(self, name, _frozen(getattr(self, name), name, 2))
        k = len(self.t)
        if k == 0:
            raise ValueError("Trajectory needs at least one sample")
        for name in ("q", "qd", "qdd"):
            shape = getattr(self, name).shape
            if shape != (k, self.q.shape[1]):
                raise ValueError(f"Trajectory.{name} has shape {shape}; expected {(k, self.q.shape[1])} "
                                 f"(one row of dof values per time in t)")
        if k > 1 and not np.all(np.diff(self.t) > 0):
            raise ValueError("Trajectory.t must be strictly increasing")

    # --- properties -------------------------------------------------------------------------------
    @property
    def dof(self) -> int:
        """Number of joints."""
        return self.q.shape[1]

    @property
    def duration(self) -> float:
        """t[-1] - t[0], seconds."""
        return float(self.t[-1] - self.t[0])

    @property
    def start(self) -> np.ndarray:
        """(dof,) first joint position, rad."""
        return self.q[0]

    @property
    def end(self) -> np.ndarray:
        """(dof,) last joint position, rad."""
        return self.q[-1]

    def __len__(self) -> int:
        return len(self.t)

    def __repr__(self) -> str:
        return f"Trajectory({len(self)} samples, dof={self.dof}, {self.duration:.3f} s)"

    # --- sampling ---------------------------------------------------------------------------------
    def sample(self, t: float | np.ndarray, order: int = 0) -> np.ndarray:
        """Linearly interpolated q (order 0), qd (1) or qdd (2) at time(s) `t`, seconds.

        Times outside [t[0], t[-1]] are clamped to the ends. Returns (dof,) for a scalar `t` and
        (M, dof) for an (M,) array.
        """
        if order not in (0, 1, 2):
            raise ValueError(f"order must be 0 (q), 1 (qd) or 2 (qdd), got {order}")
        values = (self.q, self.qd, self.qdd)[order]
        ts = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.stack([np.interp(ts, self.t, values[:, j]) for j in range(self.dof)], axis=1)
        return out[0] if np.ndim(t) == 0 else out

    def is_at_rest(self, tol: float = 1e-6) -> bool:
        """True when the first and last velocities are zero (within `tol`, rad/s)."""
        return bool(np.abs(self.qd[0]).max() <= tol and np.abs(self.qd[-1]).max() <= tol)

    def check_limits(self, limits: JointLimits, tol: float = 1e-6) -> list[str]:
        """Human-readable violations of `limits` (empty when the trajectory respects them).

        Args:
            limits: the joint limits to check against.
            tol: relative slack on velocity and acceleration, absolute slack (rad) on positions.
        """
        if limits.dof != self.dof:
            return [f"trajectory has {self.dof} joints but the limits describe {limits.dof}"]
        problems = []
        vmax = limits.velocity_array * (1 + tol)
        amax = limits.acceleration_array * (1 + tol)
        checks = (
            ("position", self.q, limits.lower_array - tol, limits.upper_array + tol, "rad"),
            ("velocity", self.qd, -vmax, vmax, "rad/s"),
            ("acceleration", self.qdd, -amax, amax, "rad/s^2"),
        )
        for name, values, lo, hi, unit in checks:
            for j in range(self.dof):
                bad = np.flatnonzero((values[:, j] < lo[j]) | (values[:, j] > hi[j]))
                if bad.size:
                    k = bad[np.argmax(np.abs(values[bad, j]))]
                    problems.append(f"joint {j} {name} {values[k, j]:.4f} {unit} at t={self.t[k]:.3f} s "
                                    f"outside [{lo[j]:.4f}, {hi[j]:.4f}] ({bad.size} samples)")
        return problems

    # --- building ---------------------------------------------------------------------------------
    @classmethod
    def stationary(cls, q: np.ndarray, duration: float = 0.0, dt: float = 0.01) -> Trajectory:
        """Holding `q` (dof,) still for `duration` seconds, sampled every `dt` seconds."""
        if duration < 0 or dt <= 0:
            raise ValueError(f"stationary needs duration >= 0 and dt > 0, got {duration}, {dt}")
        q = np.asarray(q, dtype=float).reshape(-1)
        k = int(np.ceil(duration / dt - 1e-9)) + 1
        zeros = np.zeros((k, q.size))
        return cls(np.arange(k) * dt, np.tile(q, (k, 1)), zeros, zeros)

    @classmethod
    def concatenate(cls, parts: Sequence[Trajectory], dt: float | None = None) -> Trajectory:
        """Play `parts` one after another: each part's times are shifted to follow the previous part.

        A part's first sample is dropped when it repeats the previous part's last pose at rest (the
        usual case: each segment starts where the last one stopped), so the grid stays uniform.

        Args:
            parts: trajectories with the same dof; each should start where the previous one ends.
            dt: the spacing between the last sample of a part and the next part's first kept sample,
                seconds; defaults to the first part's sample spacing.
        """
        parts = [p for p in parts if p is not None]
        if not parts:
            raise ValueError("concatenate needs at least one trajectory")
        if len({p.dof for p in parts}) != 1:
            raise ValueError(f"cannot concatenate trajectories with different dof: {[p.dof for p in parts]}")
        if dt is None:
            dt = next((float(p.t[1] - p.t[0]) for p in parts if len(p) > 1), 0.01)
        ts, qs, qds, qdds = [parts[0].t - parts[0].t[0]], [parts[0].q], [parts[0].qd], [parts[0].qdd]
        for p in parts[1:]:
            gap = float(np.abs(p.q[0] - qs[-1][-1]).max())
            if gap > 1e-6:
                raise ValueError(f"trajectory segments do not join: the next one starts {gap:.4g} rad away "
                                 f"from where the previous one ends")
            skip = 1 if np.abs(p.qd[0]).max() < 1e-9 and np.abs(qds[-1][-1]).max() < 1e-9 else 0
            if len(p) <= skip:
                continue
            offset = ts[-1][-1] + dt - p.t[skip]
            ts.append(p.t[skip:] + offset)
            qs.append(p.q[skip:])
            qds.append(p.qd[skip:])
            qdds.append(p.qdd[skip:])
        return cls(np.concatenate(ts), np.concatenate(qs), np.concatenate(qds), np.concatenate(qdds))

    # --- storage ----------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, np.ndarray]:
        """{"t", "q", "qd", "qdd"} float64 arrays (seconds, rad, rad/s, rad/s^2), e.g. for HDF5."""
        return {name: np.array(getattr(self, name)) for name in _FIELDS}

    @classmethod
    def from_dict(cls, data: Mapping) -> Trajectory:
        """Inverse of `to_dict`; also reads an h5py group holding datasets t, q, qd, qdd."""
        missing = [name for name in _FIELDS if name not in data]
        if missing:
            raise ValueError(f"trajectory data lacks {missing}: expected datasets {list(_FIELDS)}")
        # h5py datasets and numpy arrays both read whole with `[()]`; lists go through asarray.
        return cls(*(np.asarray(data[n][()] if hasattr(data[n], "dtype") else data[n]) for n in _FIELDS))
