"""Trajectory and JointLimits: validation, sampling, limit checks, storage round trip."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from planners import JointLimits, Trajectory, densify


def ramp(k: int = 11, dt: float = 0.1) -> Trajectory:
    t = np.arange(k) * dt
    q = np.outer(t, np.ones(6))
    return Trajectory(t, q, np.ones((k, 6)), np.zeros((k, 6)))


def test_validation_names_the_problem():
    with pytest.raises(ValueError, match="strictly increasing"):
        Trajectory(np.zeros(3), np.zeros((3, 6)), np.zeros((3, 6)), np.zeros((3, 6)))
    with pytest.raises(ValueError, match="qd has shape"):
        Trajectory(np.arange(3.0), np.zeros((3, 6)), np.zeros((2, 6)), np.zeros((3, 6)))
    with pytest.raises(ValueError, match="below upper"):
        JointLimits(lower=(0.0,) * 6, upper=(0.0,) * 6)
    with pytest.raises(ValueError, match="one value per joint"):
        JointLimits(velocity=(1.0,) * 5)
    with pytest.raises(ValueError, match=r"\(0, 1\]"):
        JointLimits.ur5(velocity_scale=2.0)


def test_is_immutable():
    traj = ramp()
    with pytest.raises(ValueError):
        traj.q[0, 0] = 5.0
    with pytest.raises(AttributeError):
        traj.t = np.zeros(2)


def test_sample_and_duration():
    traj = ramp()
    assert traj.duration == pytest.approx(1.0)
    np.testing.assert_allclose(traj.sample(0.55), 0.55)
    np.testing.assert_allclose(traj.sample(np.array([-1.0, 2.0])), [[0] * 6, [1] * 6])
    assert traj.sample(0.3, order=1).shape == (6,)


def test_check_limits_reports_each_kind():
    traj = ramp()
    assert traj.check_limits(JointLimits.ur5()) == []
    tight = JointLimits(upper=(0.5,) * 6, velocity=(0.5,) * 6)
    problems = traj.check_limits(tight)
    assert any("position" in p for p in problems) and any("velocity" in p for p in problems)


def test_hdf5_round_trip(tmp_path):
    traj = ramp()
    with h5py.File(tmp_path / "t.h5", "w") as f:
        group = f.create_group("trajectory")
        for key, value in traj.to_dict().items():
            group[key] = value
    with h5py.File(tmp_path / "t.h5", "r") as f:
        back = Trajectory.from_dict(f["trajectory"])
    np.testing.assert_array_equal(back.q, traj.q)
    np.testing.assert_array_equal(back.t, traj.t)


def test_concatenate_keeps_a_uniform_grid():
    a = Trajectory.stationary(np.zeros(6), 0.3, 0.1)
    b = Trajectory.stationary(np.zeros(6), 0.2, 0.1)
    joined = Trajectory.concatenate([a, b])
    np.testing.assert_allclose(np.diff(joined.t), 0.1)
    assert joined.duration == pytest.approx(0.5)
    with pytest.raises(ValueError, match="do not join"):
        Trajectory.concatenate([a, Trajectory.stationary(np.ones(6), 0.1, 0.1)])


def test_densify_bounds_the_step():
    path = np.array([[0.0] * 6, [1.0] * 6, [1.0] * 6])
    dense = densify(path, 0.1)
    assert np.linalg.norm(np.diff(dense, axis=0), axis=1).max() <= 0.1 + 1e-12
    np.testing.assert_allclose(dense[-1], 1.0)
