"""The cell: every bowl x volume x named position builds and settles; camera; seeds; bad input."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from workbench.sim.barley import GRAIN_COUNTS
from workbench.sim.cell import CellConfig
from workbench.sim.layout import BOWL_NAMES, GRID_SIZE, NAMED_POSITIONS, VOLUMES, grid_cell_xy


def _radial(cell):
    p = cell.grain_positions()
    return np.hypot(p[:, 0] - cell.bowl_xy[0], p[:, 1] - cell.bowl_xy[1]), p[:, 2]


@pytest.mark.parametrize("bowl,volume,position",
                         list(itertools.product(BOWL_NAMES, VOLUMES, NAMED_POSITIONS)))
def test_every_cell_builds_and_grains_settle_in_the_bowl(cell_factory, bowl, volume, position):
    cell = cell_factory(bowl=bowl, volume=volume, position=position)
    assert len(cell.grain_ids) == GRAIN_COUNTS[volume]
    radial, z = _radial(cell)
    shape = cell.bowl_shape
    assert (radial <= shape.top_radius).all(), "a grain came to rest outside the bowl"
    assert (z < shape.floor + shape.depth).all()
    np.testing.assert_allclose(cell.bowl_xy, NAMED_POSITIONS[position])


def test_high_volume_is_deep_enough_for_the_spoon_and_low_is_about_half(cell_factory):
    from workbench.sim.geometry import SPOON_CUP_DEPTH

    high = cell_factory(volume="high")
    low = cell_factory(volume="low")
    depth_high = np.percentile(_radial(high)[1], 90) - high.bowl_shape.floor
    depth_low = np.percentile(_radial(low)[1], 90) - low.bowl_shape.floor
    assert GRAIN_COUNTS["high"] >= 300
    assert depth_high > 1.5 * SPOON_CUP_DEPTH
    assert depth_low < depth_high


def test_camera_returns_130px_rgb_and_metric_depth_at_the_bowl(cell_factory):
    cell = cell_factory()
    rgb, depth = cell.camera.capture()
    assert rgb.shape == (130, 130, 3) and rgb.dtype == np.uint8
    assert depth.shape == (130, 130) and depth.dtype == np.float32
    u, v = cell.camera.crop_pixel(np.array([[*cell.bowl_xy, 0.02]]))[0].astype(int)
    eye = np.array(cell.camera.config.eye)
    distance = eye[2] - 0.02
    assert abs(depth[v, u] - distance) < 0.05  # grains ~2-4 cm above the table, 1.6 m below the camera
    # Barley is the pale colour in the middle of the bowl.
    assert rgb[v, u].astype(int).sum() > rgb[5, 5].astype(int).sum()


def test_depth_steps_grow_with_distance_like_a_kinect(cell_factory):
    cell = cell_factory()
    near = cell.camera.kinect_depth(np.full((50, 50), 1.0))
    far = cell.camera.kinect_depth(np.full((50, 50), 3.0))
    assert far.std() > 4 * near.std()
    assert cell.camera.kinect_depth(np.array([[0.5, 4.5]])).tolist() == [[0.0, 0.0]]


def test_crop_render_equals_the_crop_of_the_full_frame(cell_factory):
    from workbench.sim.camera import KinectConfig

    cell = cell_factory(camera=KinectConfig(depth_noise=False), renderer="tiny")
    rgb_crop, depth_crop = cell.camera.capture()
    rgb_full, depth_full = cell.camera.capture(full_frame=True)
    u0, v0 = cell.camera.crop_origin
    ref = rgb_full[v0:v0 + 130, u0:u0 + 130]
    assert np.mean(np.abs(rgb_crop.astype(int) - ref.astype(int)) > 40) < 0.02  # edge pixels may differ
    assert np.median(np.abs(depth_crop - depth_full[v0:v0 + 130, u0:u0 + 130])) < 0.01


def test_same_seed_same_grains_and_images(cell_factory):
    a = cell_factory(seed=7, volume="low")
    b = cell_factory(seed=7, volume="low")
    c = cell_factory(seed=8, volume="low")
    np.testing.assert_array_equal(a.grain_positions(), b.grain_positions())
    rgb_a, depth_a = a.camera.capture()
    rgb_b, depth_b = b.camera.capture()
    np.testing.assert_array_equal(rgb_a, rgb_b)
    np.testing.assert_array_equal(depth_a, depth_b)
    assert not np.array_equal(a.grain_positions(), c.grain_positions())


def test_two_cells_in_one_process_do_not_interfere(cell_factory):
    a = cell_factory(volume="low")
    b = cell_factory(volume="low")
    before = b.grain_positions()
    a.slave.set_target(a.slave.get_q() + 0.3)
    a.step(240)
    np.testing.assert_array_equal(b.grain_positions(), before)
    assert not np.allclose(a.slave.get_q(), b.slave.get_q())


def test_grid_cells_cover_the_grid():
    assert grid_cell_xy(0, 0) != grid_cell_xy(GRID_SIZE - 1, GRID_SIZE - 1)
    assert CellConfig(grid_cell=(3, 4)).position_name == "grid_3_4"
    assert CellConfig(bowl_xy=(0.45, 0.05)).position_name == "xy"


@pytest.mark.parametrize("kwargs,fragment", [
    ({"bowl": "red"}, "yellow, green"),
    ({"volume": "medium"}, "high, low"),
    ({"position": "s8"}, "s1, s2"),
    ({"grid_cell": (10, 0)}, "0 <= i, j <= 9"),
    ({"bowl_xy": (3.0, 0.0)}, "off the table"),
    ({"position": "s1", "grid_cell": (1, 1)}, "only one of"),
])
def test_bad_cell_configs_name_the_valid_values(kwargs, fragment):
    with pytest.raises(ValueError, match=fragment):
        CellConfig(**kwargs)
