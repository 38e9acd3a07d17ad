"""Grain freezing (PhysicsConfig.freeze_radius): grains the spoon cannot reach are held static, released
when it comes near, and the barley stays as it was; off before settling and when the radius is 0."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.sim.cell import CellConfig, PhysicsConfig, ScoopCell


def _masses(cell) -> np.ndarray:
    return np.array([cell.client.getDynamicsInfo(g, -1)[0] for g in cell.grain_ids])


def _spoon_over_the_bowl(cell, height: float) -> None:
    """Put the slave's spoon `height` m above the barley's top, straight above the bowl's centre."""
    top = cell.grain_positions()[:, 2].max()
    assert cell.slave.reset_tcp((*cell.bowl_xy, top + height), cell.slave.tcp_pose()[1])


def test_far_grains_are_static_and_near_ones_are_released(cell_factory):
    cell = cell_factory(volume="high", position="s1", seed=1)
    assert cell.freezer.active, "settling should switch freezing on"
    cell.step(1)  # the first step after settling updates the frozen set: the spoon is at the ready pose
    assert (_masses(cell) == 0).all(), "with the spoon far from the bowl every grain should be static"
    before = cell.grain_positions()
    cell.step(24)
    np.testing.assert_allclose(cell.grain_positions(), before, atol=1e-9)
    _spoon_over_the_bowl(cell, 0.02)
    cell.step(cell.config.physics.freeze_every)
    lower, upper = cell.slave.tool_aabb()
    p = cell.grain_positions()
    gap = np.linalg.norm(np.maximum(np.maximum(lower - p, p - upper), 0.0), axis=1)
    near = gap <= cell.config.physics.freeze_radius
    assert near.any() and (~near).any()
    masses = _masses(cell)
    assert (masses[near] > 0).all() and (masses[~near] == 0).all()
    cell.step(120)  # released grains stay at rest in the bowl: none falls through, none flies off
    radial = np.hypot(*(cell.grain_positions()[:, :2] - cell.bowl_xy).T)
    assert (radial <= cell.bowl_shape.top_radius).all()
    assert (cell.grain_positions()[:, 2] > cell.bowl_shape.floor).all()


def test_no_freezing_before_settling_or_with_radius_zero(cell_factory):
    unsettled = cell_factory(volume="low", settle=False)
    unsettled.step(12)
    assert (_masses(unsettled) > 0).all(), "grains still being poured must not be frozen"
    off = ScoopCell(CellConfig(volume="low", physics=PhysicsConfig.all_grains_dynamic()))
    try:
        assert off.freezer is None
        off.step(12)
        assert (_masses(off) > 0).all()
    finally:
        off.close()


def test_a_bad_freeze_setting_names_the_fix():
    with pytest.raises(ValueError, match="freeze_radius must be >= 0"):
        PhysicsConfig(freeze_radius=-0.01)
