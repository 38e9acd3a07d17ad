"""The spoon's pixels from the joint angles alone (`workbench.perception.spoon`), checked against a rendered crop."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.data.env_args import env_args_from_cell
from workbench.perception.spoon import fill_convex, spoon_pixels
from workbench.sim.arm import READY_Q
from workbench.sim.cell import CellConfig, ScoopCell

SIDE = 130


def test_fill_convex_sets_the_pixels_whose_centres_are_inside():
    mask = np.zeros((10, 10), bool)
    fill_convex(mask, np.array([(2.0, 3.0), (6.0, 3.0), (6.0, 5.0), (2.0, 5.0)]))  # u in [2, 6], v in [3, 5]
    expected = np.zeros((10, 10), bool)
    expected[3:5, 2:6] = True
    np.testing.assert_array_equal(mask, expected)
    fill_convex(mask, np.array([(20.0, 20.0), (30.0, 20.0), (30.0, 30.0)]))  # outside: nothing more
    np.testing.assert_array_equal(mask, expected)


@pytest.fixture(scope="module")
def cell():
    with ScoopCell(CellConfig(bowl_xy=(0.9, -0.4), renderer="tiny"), settle=False) as made:  # bowl out of view
        yield made


def _table_like(rgb: np.ndarray) -> np.ndarray:
    table = np.median(rgb.reshape(-1, 3), axis=0)  # the table is most of the crop
    return np.abs(rgb.astype(int) - table).max(-1) < 25


@pytest.mark.parametrize("target", [(0.5, 0.0, 0.08), (0.45, 0.06, 0.12)])
def test_the_mask_covers_the_rendered_spoon(cell, target):
    assert cell.slave.reset_tcp(np.array(target)), target
    rgb, _ = cell.camera.capture()
    q = cell.slave.get_q()[None]
    env_args = env_args_from_cell(cell.config)
    tips, masks, visible = spoon_pixels(q, env_args, SIDE)
    assert visible[0] < 1.0  # the spoon points down under the wrist here: the crop shows the wrist over it
    mask = masks[0, 0]
    assert mask.shape == (SIDE, SIDE) and 60 < mask.sum() < 2500, mask.sum()
    u, v = tips[0]
    assert mask[int(v), int(u)], "the spoon head's pixel is not in the mask"
    # Wrong kinematics or camera put the mask on the table: measured, 1 % of it looks like table, the same mask
    # 8 px off 7-34 % (the wrist and arm lie along the handle), transposed 0-100 %.
    assert _table_like(rgb)[mask].mean() < 0.05


def test_a_spoon_outside_the_crop_has_an_empty_mask(cell):
    assert cell.slave.reset_tcp(np.array((0.25, -0.35, 0.3)))
    assert not spoon_pixels(cell.slave.get_q()[None], env_args_from_cell(cell.config), SIDE)[1].any()


def test_the_spoon_hanging_under_the_wrist_is_not_all_visible(cell):
    # At the ready pose the spoon points down under the wrist: the camera above sees the wrist, not the spoon.
    _, masks, visible = spoon_pixels(READY_Q[None], env_args_from_cell(cell.config), SIDE)
    assert masks[0].any() and visible[0] < 1.0


def test_a_spoon_held_out_over_the_table_is_visible_where_its_mask_is(cell):
    q = READY_Q + np.array([0.0, 0.0, 0.0, -0.8, 0.0, 0.0])  # the wrist tilted: the spoon reaches up the crop
    cell.slave.reset_q(q)
    rgb, _ = cell.camera.capture()
    _, masks, visible = spoon_pixels(q[None], env_args_from_cell(cell.config), SIDE)
    assert visible[0] == 1.0 and masks[0, 0].sum() > 300
    table = _table_like(rgb)
    # Measured: 14 % of the mask looks like table (the square hull's corners around the round cup), the same
    # mask 10 px to the right 50 %.
    assert table[masks[0, 0]].mean() < 0.25 < table[np.roll(masks[0, 0], 10, axis=1)].mean()
