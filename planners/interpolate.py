"""Piecewise-linear joint paths: densify them, measure them, re-check them densely."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

ValidityFn = Callable[[np.ndarray], bool]


def as_path(path, dof: int | None = None) -> np.ndarray:
    """`path` as a float (N, dof) array with N >= 1; raises ValueError naming the expected shape."""
    p = np.asarray(path, dtype=float)
    if p.ndim == 1:
        p = p[None, :]
    if p.ndim != 2 or p.shape[0] == 0 or (dof is not None and p.shape[1] != dof):
        raise ValueError(f"a joint path must be an (N, {dof or 'dof'}) array of waypoints, "
                         f"got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("a joint path must not contain NaN or infinite values")
    return p


def path_length(path: np.ndarray) -> float:
    """Sum of the Euclidean joint-space lengths of the segments, rad."""
    p = as_path(path)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def remove_duplicates(path: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """`path` without waypoints closer than `tol` (rad, Euclidean) to the previous kept one."""
    p = as_path(path)
    keep = [0]
    for i in range(1, len(p)):
        if np.linalg.norm(p[i] - p[keep[-1]]) > tol:
            keep.append(i)
    return p[keep]


def densify(path: np.ndarray, max_step: float) -> np.ndarray:
    """Linear interpolation of `path` (N, dof) so that consecutive states are <= `max_step` apart.

    Distances are Euclidean in joint space (rad), so no joint moves more than `max_step` between
    consecutive states. The original waypoints are kept; the result is (M, dof) with M >= N.
    """
    if max_step <= 0:
        raise ValueError(f"max_step must be positive (rad), got {max_step}")
    p = as_path(path)
    out = [p[:1]]
    for a, b in zip(p[:-1], p[1:], strict=True):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / max_step - 1e-12)))
        frac = np.arange(1, n + 1)[:, None] / n
        out.append(a + (b - a) * frac)
    return np.concatenate(out)


def first_invalid(path: np.ndarray, is_valid: ValidityFn, max_step: float) -> int | None:
    """Index (into `densify(path, max_step)`) of the first invalid state, or None when all are valid."""
    for i, q in enumerate(densify(path, max_step)):
        if not is_valid(q):
            return i
    return None


def is_path_valid(path: np.ndarray, is_valid: ValidityFn, max_step: float) -> bool:
    """True when every state of `densify(path, max_step)` satisfies `is_valid`."""
    return first_invalid(path, is_valid, max_step) is None
