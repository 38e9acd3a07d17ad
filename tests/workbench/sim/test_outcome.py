"""The scoop-outcome count: grains placed in the spoon by hand are counted, spills are counted."""

from __future__ import annotations

import numpy as np

from workbench.sim.outcome import SUCCESS_MIN_GRAINS, count_grains, grains_in_spoon_mask, scoop_outcome


def _cup_up_pose(cell):
    """Turn the spoon so its cup faces up, head 20 cm above the table."""
    arm = cell.slave
    arm.reset_tcp([0.45, 0.0, 0.2], quaternion=[0, 0, 0, 1])  # head frame = world: handle +x, cup up
    T = arm.tcp_matrix()
    assert T[2, 2] > 0.99 and abs(T[2, 3] - 0.2) < 0.005
    return T


def test_grains_put_in_the_spoon_by_hand_are_counted(cell_factory):
    cell = cell_factory(volume="low")
    T = _cup_up_pose(cell)
    c = cell.client
    placed = cell.grain_ids[:9]
    offsets = [(-0.012, -0.01), (0, -0.01), (0.012, -0.01), (-0.012, 0), (0, 0), (0.012, 0),
               (-0.012, 0.01), (0, 0.01), (0.012, 0.01)]
    for body, (dx, dy) in zip(placed, offsets, strict=True):
        c.resetBasePositionAndOrientation(body, (T[:3, :3] @ [dx, dy, 0.006] + T[:3, 3]).tolist(), [0, 0, 0, 1])
    spilled = cell.grain_ids[9:12]
    for k, body in enumerate(spilled):
        c.resetBasePositionAndOrientation(body, [0.9, -0.3 + 0.05 * k, 0.006], [0, 0, 0, 1])
    outcome = scoop_outcome(cell, lift=0.03, hold_seconds=0.5)
    assert outcome.in_spoon == 9
    assert outcome.spilled == 3
    assert outcome.in_bowl == len(cell.grain_ids) - 12
    assert outcome.success == (SUCCESS_MIN_GRAINS <= 9)


def test_an_upside_down_spoon_holds_nothing():
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # opening normal pointing down
    assert not grains_in_spoon_mask(np.array([[0.0, 0.0, -0.005]]), T).any()


def test_settled_cell_has_nothing_in_the_spoon(cell_factory):
    cell = cell_factory(volume="low")
    outcome = count_grains(cell)
    assert outcome.in_spoon == 0 and outcome.spilled == 0 and not outcome.success
