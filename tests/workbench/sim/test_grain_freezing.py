"""Grain freezing (PhysicsConfig.freeze_radius): grains the spoon cannot reach are held static, released
when it comes near, and the barley stays as it was; off before settling and when the radius is 0."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.sim.barley import distance_to_boxes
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
    near = distance_to_boxes(cell.grain_positions(), cell.slave.spoon_boxes()) <= cell.config.physics.freeze_radius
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


def test_distance_to_boxes_on_a_known_case():
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90 degrees about z
    box = (np.array([1.0, 0.0, 0.0]), R, np.array([0.5, 0.1, 0.1]))  # long along world y after the turn
    points = np.array([[1.0, 0.0, 0.0], [1.0, 0.6, 0.0], [1.3, 0.0, 0.0], [1.0, 0.0, 0.4]])
    np.testing.assert_allclose(distance_to_boxes(points, [box]), [0.0, 0.1, 0.2, 0.3], atol=1e-12)
    far = (np.array([5.0, 0.0, 0.0]), np.eye(3), np.array([0.1, 0.1, 0.1]))
    np.testing.assert_allclose(distance_to_boxes(points, [far, box]), [0.0, 0.1, 0.2, 0.3], atol=1e-12)


def test_the_spoon_boxes_hold_the_whole_spoon(cell_factory):
    """A point's distance to the boxes never exceeds its distance to the spoon's collision shapes, so a grain
    the spoon can touch is never taken for a far one."""
    cell = cell_factory(volume="low", settle=False)
    c, arm = cell.client, cell.slave
    probe = c.createMultiBody(0, c.createCollisionShape(c.GEOM_SPHERE, radius=0.0005), -1, [0, 0, 5])
    rng = np.random.default_rng(2)
    excess = []
    for _ in range(2):
        arm.reset_q(arm.get_q() + rng.normal(0, 0.4, 6))
        boxes = arm.spoon_boxes()
        points = (boxes[0][0] + boxes[1][0]) / 2 + rng.uniform(-0.15, 0.15, (150, 3))
        for point, estimate in zip(points, distance_to_boxes(points, boxes), strict=True):
            c.resetBasePositionAndOrientation(probe, point.tolist(), [0, 0, 0, 1])
            closest = c.getClosestPoints(probe, arm.body, 0.2, linkIndexB=arm.tool_link)
            if closest:
                excess.append(estimate - (min(p[8] for p in closest) + 0.0005))
    assert len(excess) > 100 and max(excess) < 0.001  # PyBullet's collision margin: ~0.2 mm


def test_teleporting_the_arms_releases_the_grains_at_once(cell_factory):
    cell = cell_factory(volume="low", position="s1", seed=2)
    cell.step(1)
    assert (_masses(cell) == 0).all()
    _spoon_over_the_bowl(cell, 0.02)
    q = cell.slave.get_q()
    cell.reset_arms()  # back to the ready pose: nothing near the spoon
    cell.reset_arms(q)  # the spoon above the barley again, with no step in between
    assert (_masses(cell) > 0).any(), "the grains under a teleported spoon should be released before the next step"
