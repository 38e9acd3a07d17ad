"""The spoon's pixels from the joint angles alone (`workbench.perception.spoon`), checked against a rendered crop."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.data.env_args import env_args_from_cell
from workbench.perception.spoon import fill_convex, spoon_pixels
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
    tips, masks = spoon_pixels(q, env_args, SIDE)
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
