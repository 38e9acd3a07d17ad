"""TOPP-RA timing: limits respected, rest to rest, uniform control-rate samples."""

from __future__ import annotations

import numpy as np
import pytest

from planners import JointLimits, TimeParameterizationError, Trajectory, time_parameterize
from planners.timing import retime_segments

LIMITS = JointLimits.ur5()
PATH = np.array([[0, 0, 0, 0, 0, 0], [1.0, 0.5, 0, 0, 0, 0], [1.0, 1.0, 1.0, 0, -0.5, 2.0]])
DT = 1 / 240


def test_respects_limits_and_rests_at_the_ends():
    traj = time_parameterize(PATH, LIMITS, dt=DT)
    assert traj.check_limits(LIMITS) == []
    assert traj.is_at_rest()
    np.testing.assert_allclose(traj.start, PATH[0])
    np.testing.assert_allclose(traj.end, PATH[-1])
    np.testing.assert_allclose(np.diff(traj.t), DT)
    # time-optimal-ish: some joint reaches close to a velocity or acceleration limit
    assert np.abs(traj.qd).max() > 0.5 * np.pi


def test_follows_the_straight_segments_closely():
    traj = time_parameterize(PATH, LIMITS, dt=DT, max_waypoint_step=0.05)
    segments = np.concatenate([np.linspace(a, b, 400) for a, b in zip(PATH[:-1], PATH[1:], strict=True)])
    deviation = max(np.linalg.norm(segments - q, axis=1).min() for q in traj.q[::5])
    assert deviation < 0.02


def test_scaled_limits_are_slower():
    fast = time_parameterize(PATH, LIMITS, dt=DT)
    slow = time_parameterize(PATH, LIMITS, dt=DT, velocity_scale=0.25, acceleration_scale=0.25)
    assert slow.duration > 2 * fast.duration
    assert slow.check_limits(LIMITS.scaled(0.25, 0.25)) == []


def test_tight_custom_limits():
    limits = JointLimits(velocity=(0.2,) * 6, acceleration=(0.5,) * 6)
    traj = time_parameterize(PATH, limits, dt=0.01)
    assert traj.check_limits(limits) == []
    assert traj.duration > 10.0


def test_degenerate_path_is_one_sample():
    traj = time_parameterize(np.zeros((3, 6)), LIMITS)
    assert len(traj) == 1 and traj.duration == 0


def test_bad_input():
    with pytest.raises(ValueError, match="dt"):
        time_parameterize(PATH, LIMITS, dt=0)
    with pytest.raises(ValueError, match=r"\(N, 6\)"):
        time_parameterize(np.zeros((3, 5)), LIMITS)
    beyond = PATH.copy()
    beyond[2, 1] = LIMITS.upper[1] + 0.1  # a trajectory through it would leave the arm's range
    with pytest.raises(ValueError, match="waypoint 2 has joint 1 .* outside its limits"):
        time_parameterize(beyond, LIMITS)


def test_toppra_failure_is_reported(monkeypatch):
    import toppra.algorithm

    def fail(self, *args, **kwargs):
        self.problem_data.return_code = toppra.algorithm.ParameterizationReturnCode.ErrUnknown

    monkeypatch.setattr(toppra.algorithm.TOPPRA, "compute_parameterization", fail)
    with pytest.raises(TimeParameterizationError, match="no feasible timing"):
        time_parameterize(PATH, LIMITS)


def test_segments_join_on_a_uniform_grid():
    second = np.array([PATH[-1], PATH[-1] + 0.2])
    traj = retime_segments([PATH, second], LIMITS, dt=DT, scales=[1.0, 0.1])
    assert isinstance(traj, Trajectory)
    np.testing.assert_allclose(np.diff(traj.t), DT, atol=1e-12)
    assert traj.check_limits(LIMITS) == []
    np.testing.assert_allclose(traj.end, second[-1])


def test_toppra_is_imported_without_pyplot_and_its_plotting_still_reaches_pyplot():
    import subprocess
    import sys

    code = ("import sys; from planners.timing import _toppra; ta = _toppra(); "
            "print('matplotlib.pyplot' in sys.modules); import toppra.parametrizer as p; "
            "import matplotlib.pyplot as plt; print(p.plt.figure is plt.figure)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "True"]
