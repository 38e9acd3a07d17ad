"""The contact force's one low-pass (`learners.episodes.force.LowPass`, 5 Hz): the protective stop, the force
reflected to the master, the `force` confidence signal and the run video's bar filter a force alike, with the
coefficients and outputs of the filter each of them wrote out before (`written_out`), to the last bit."""

from __future__ import annotations

import inspect
import math

import numpy as np

from learners.confidence import force_magnitudes
from learners.episodes.force import FORCE_CUTOFF_HZ, LowPass
from workbench.sim.safety import ForceGuard, SafetyConfig
from workbench.teleop.bilateral import BilateralConfig, BilateralController
from workbench.teleop.devices import DeviceCommand
from workbench.viz.cell_video import ContactForceFilter

DT = 1.0 / 240.0  # the physics step, where the stop and the reflection filter


def written_out(samples: np.ndarray, dts: np.ndarray, cutoff_hz: float = 5.0) -> np.ndarray:
    """The filter as the four places wrote it: y += dt / (RC + dt) (x - y), RC = 1 / (2 pi cutoff); y after each."""
    y, out = np.zeros(samples.shape[1]), []
    for x, dt in zip(samples, dts, strict=True):
        y += dt / (1.0 / (2 * math.pi * cutoff_hz) + dt) * (x - y)
        out.append(y.copy())
    return np.array(out)


def contact_forces(n: int = 240, size: int = 3) -> np.ndarray:
    """Wrist readings under 150 N (no protective stop), with one 120 N spike of inertia."""
    f = np.random.default_rng(0).normal(0.0, 15.0, (n, size))
    f[n // 3, 2] += 120.0
    return f


def test_the_cutoff_is_one_number():
    assert SafetyConfig().cutoff_hz == BilateralConfig().ft_cutoff_hz == FORCE_CUTOFF_HZ == 5.0
    assert inspect.signature(force_magnitudes).parameters["cutoff_hz"].default == FORCE_CUTOFF_HZ
    assert LowPass().rc == 1.0 / (2 * math.pi * 5.0) and LowPass().value.shape == (3,)


def test_the_stop_the_signal_and_the_video_filter_as_written_out():
    f = contact_forces()
    expected = written_out(f, np.full(len(f), DT))

    guard = ForceGuard(arm=None, dt=DT)  # update(force) reads no sensor
    stop = []
    for x in f:
        guard.update(x)
        stop.append(guard.filtered.copy())
    np.testing.assert_array_equal(np.array(stop), expected)
    assert guard.peak_force == max(float(np.linalg.norm(y)) for y in expected)

    wrenches = np.hstack([f, np.ones_like(f)])  # (T, 6): the torques are not filtered
    np.testing.assert_array_equal(force_magnitudes(wrenches, 1.0 / DT), [np.linalg.norm(y) for y in expected])

    video = ContactForceFilter(SafetyConfig.cutoff_hz)  # fed at times, its steps the differences
    times = np.arange(1, 61) / 30.0
    bar = [video.update(x, t) for x, t in zip(f[:60], times, strict=True)]
    steps = np.diff(times, prepend=0.0)
    assert bar == [float(np.linalg.norm(y)) for y in written_out(f[:60], steps)]


def test_the_reflected_wrench_is_the_slave_wrench_as_written_out(cell_factory, monkeypatch):
    cell = cell_factory(volume="low", settle=False)
    controller = BilateralController(cell)
    assert controller.dt == DT and controller.config.force_reflection == 1.0
    wrenches = iter(contact_forces(size=6))
    monkeypatch.setattr(controller, "slave_wrench", lambda: next(wrenches))
    reflected = []
    for _ in range(240):
        controller.step(DeviceCommand(np.zeros(6), frozenset()))
        reflected.append(controller.reflected_wrench.copy())
    expected = written_out(contact_forces(size=6), np.full(240, DT))
    np.testing.assert_array_equal(np.array(reflected), expected)
    np.testing.assert_array_equal(controller.guard.filtered, written_out(contact_forces(size=6)[:, :3],
                                                                         np.full(240, DT))[-1])
    assert not controller.guard.stops
