"""Perception: the bowl found from the Kinect crop alone, checked against the simulator's ground truth.

Two settled cells (yellow/high, green/low) are shared by the tests: the bowl and its settled grains
are translated together to each position (what settling there would give, up to grain jitter), which
keeps the file at a few seconds of physics. The slow test builds every named cell from scratch.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from workbench.perception.bowl import (
    BowlEstimate,
    PerceptionConfig,
    PerceptionError,
    deproject,
    locate_bowl,
    perception_error,
    save_perception_figure,
)
from workbench.sim.cell import CellConfig, ScoopCell
from workbench.sim.layout import BOWL_NAMES, NAMED_POSITIONS, VOLUMES, grid_cell_xy

TOL = 0.01  # metres: the brief's accuracy
GRID_SAMPLE = [(0, 0), (0, 9), (9, 0), (9, 9), (4, 5)]  # the 4 corners and the centre


def _place(cell: ScoopCell, xy: tuple[float, float]) -> None:
    """Move the bowl and its settled grains rigidly so that the bowl stands at `xy` (sets cell.bowl_xy)."""
    c = cell.client
    delta = np.array([xy[0] - cell.bowl_xy[0], xy[1] - cell.bowl_xy[1], 0.0])
    for body in (cell.bowl_id, *cell.grain_ids):
        pos, orn = c.getBasePositionAndOrientation(body)
        c.resetBasePositionAndOrientation(body, (np.array(pos) + delta).tolist(), orn)
    cell.bowl_xy = (float(xy[0]), float(xy[1]))


def _locate(cell: ScoopCell, **kwargs) -> BowlEstimate:
    rgb, depth = cell.camera.capture()
    return locate_bowl(rgb, depth, cell.camera, **kwargs)


@pytest.fixture(scope="module")
def cells():
    made = {"yellow": ScoopCell(CellConfig(bowl="yellow", volume="high", renderer="tiny", seed=1)),
            "green": ScoopCell(CellConfig(bowl="green", volume="low", renderer="tiny", seed=2))}
    yield made
    for cell in made.values():
        cell.close()


def _spoon_over(cell: ScoopCell, target: np.ndarray) -> None:
    """Put the slave's spoon head (TCP) at `target` (m)."""
    assert cell.slave.reset_tcp(target), f"IK did not reach {target}"


# --- geometry ------------------------------------------------------------------------------------
def test_deproject_inverts_crop_pixel(cells):
    cam = cells["yellow"].camera
    rng = np.random.default_rng(0)
    points = np.c_[rng.uniform(0.35, 0.65, 200), rng.uniform(-0.15, 0.15, 200), rng.uniform(0.0, 0.3, 200)]
    uv = cam.crop_pixel(points)
    view = np.array(cam.view).reshape(4, 4).T
    depth = -(np.c_[points, np.ones(len(points))] @ view.T)[:, 2]  # z-depth along the optical axis
    np.testing.assert_allclose(deproject(cam, uv[:, 0], uv[:, 1], depth), points, atol=1e-9)
    np.testing.assert_allclose(cam.crop_pixel(deproject(cam, uv[:, 0], uv[:, 1], depth)), uv, atol=1e-6)


def test_rendered_table_depth_deprojects_onto_the_table():
    with ScoopCell(CellConfig(bowl_xy=(0.9, -0.4), renderer="tiny"), settle=False) as cell:
        rgb, depth = cell.camera.capture()
        rows, cols = np.nonzero(depth > 1.5)  # the table (the arm is nearer)
        z = deproject(cell.camera, cols + 0.5, rows + 0.5, depth[rows, cols])[:, 2]
        assert abs(np.median(z)) < 0.002 and np.abs(z).max() < 0.02  # Kinect steps are 7 mm at 1.6 m


# --- accuracy ------------------------------------------------------------------------------------
@pytest.mark.parametrize("bowl", BOWL_NAMES)
def test_bowl_within_1cm_at_named_positions_and_grid_sample(cells, bowl):
    cell = cells[bowl]
    named = list(NAMED_POSITIONS.values())
    errors = []
    for xy in [*named, *(grid_cell_xy(i, j) for i, j in GRID_SAMPLE)]:
        _place(cell, xy)
        est = _locate(cell)
        assert est.bowl == bowl, f"took the {bowl} bowl at {xy} for {est.bowl}"
        errors.append(perception_error(est, cell))
        assert errors[-1] < TOL, f"{bowl} bowl at {xy}: {errors[-1] * 1000:.1f} mm off"
        assert abs(est.radius - (cell.bowl_shape.top_radius + cell.bowl_shape.wall)) < 0.003
        assert abs(est.rim_z - (cell.bowl_shape.floor + cell.bowl_shape.depth)) < 0.005
        assert est.residual < 0.0015
        # The slave's wrist in its ready pose hides a little of the rim at grid corner (0, 9).
        assert est.coverage > (0.9 if xy in named else 0.7), f"coverage {est.coverage:.2f} at {xy}"
    # The renderer's pixel sampling offset alone would bias every estimate by 1.8 mm.
    assert np.mean(errors) < 0.001, f"mean error {np.mean(errors) * 1000:.2f} mm"


@pytest.mark.parametrize("offset", [(0.0, 0.0, 0.10), (0.03, -0.02, -0.03)], ids=["above", "in_the_barley"])
def test_bowl_within_1cm_with_the_spoon_over_it(cells, offset):
    cell = cells["yellow"]
    _place(cell, NAMED_POSITIONS["s4"])
    clear = _locate(cell)
    rim = cell.bowl_shape.floor + cell.bowl_shape.depth
    _spoon_over(cell, np.array([*cell.bowl_xy, rim]) + np.array(offset))
    try:
        est = _locate(cell)
    finally:
        cell.reset_arms()
    assert est.pixels < 0.75 * clear.pixels, "the arm should hide a quarter of the bowl or more"
    assert est.coverage < 0.9
    assert est.bowl == "yellow"
    assert perception_error(est, cell) < TOL


@pytest.mark.parametrize("bowl", BOWL_NAMES)
def test_the_barley_surface_is_the_barleys_with_the_spoon_held_over_the_bowl(cells, bowl):
    # What a hybrid's planner perceives after an empty learned scoop: the spoon 4 cm over the rim, inside the
    # bowl's inner circle. Counted as barley it raised the planned dip (measured at yellow/low: 3-4 grains
    # where the same retry planned on the barley took 6-8).
    from workbench.perception.surface import barley_surface_from_depth
    from workbench.planning.scoop import true_barley_surface_z

    cell = cells[bowl]
    truth = true_barley_surface_z(cell.grain_positions(), cell.bowl_xy, bowl)
    rim = cell.bowl_shape.floor + cell.bowl_shape.depth
    _spoon_over(cell, np.array([*cell.bowl_xy, rim + 0.04]))
    try:
        rgb, depth = cell.camera.capture()
        surface = barley_surface_from_depth(depth, cell.camera, locate_bowl(rgb, depth, cell.camera))
    finally:
        cell.reset_arms()
    assert abs(surface - truth) < 0.01, f"surface {surface:.3f} m against the barley's {truth:.3f} m"


@pytest.mark.parametrize("bowl", BOWL_NAMES)
@pytest.mark.parametrize("gain,gamma", [(0.45, 1.0), (1.0, 1.6), (1.25, 0.8)], ids=["dim", "dark_gamma", "bright"])
def test_bowl_within_1cm_under_other_lighting(cells, bowl, gain, gamma):
    """Shading scales the channels (and a camera's gamma curves them): hue and saturation hold up."""
    cell = cells[bowl]
    _place(cell, NAMED_POSITIONS["s6"])
    rgb, depth = cell.camera.capture()
    relit = np.clip(255.0 * gain * (rgb / 255.0) ** gamma, 0, 255).astype(np.uint8)
    est = locate_bowl(relit, depth, cell.camera)
    assert est.bowl == bowl and perception_error(est, cell) < TOL


def test_bowl_argument_restricts_the_colour(cells):
    cell = cells["green"]
    _place(cell, NAMED_POSITIONS["s1"])
    assert _locate(cell, bowl="green").bowl == "green"
    with pytest.raises(PerceptionError, match="no yellow bowl"):
        _locate(cell, bowl="yellow")
    with pytest.raises(ValueError, match="unknown bowl 'red'"):
        _locate(cell, bowl="red")


def test_no_bowl_in_the_crop_raises():
    with (ScoopCell(CellConfig(bowl_xy=(0.9, -0.4), renderer="tiny"), settle=False) as cell,
          pytest.raises(PerceptionError, match=r"no yellow or green bowl in the Kinect crop \(largest blob \d+ px")):
        _locate(cell)


def test_figure_is_written(cells, tmp_path):
    cell = cells["green"]
    _place(cell, NAMED_POSITIONS["s3"])
    rgb, depth = cell.camera.capture()
    est = locate_bowl(rgb, depth, cell.camera)
    path = save_perception_figure(rgb, depth, est, cell.camera, tmp_path / "fig" / "perception.png")
    assert path.stat().st_size > 10_000


def test_config_rejects_nonsense():
    with pytest.raises(ValueError, match="radius_range"):
        PerceptionConfig(radius_range=(0.1, 0.05))
    with pytest.raises(ValueError, match="colours is empty"):
        PerceptionConfig(colours={})


@pytest.mark.slow
@pytest.mark.parametrize("bowl,volume,position", list(itertools.product(BOWL_NAMES, VOLUMES, NAMED_POSITIONS)))
def test_every_named_cell_built_from_scratch(bowl, volume, position):
    with ScoopCell(CellConfig(bowl=bowl, volume=volume, position=position, renderer="tiny", seed=5)) as cell:
        est = _locate(cell)
        assert est.bowl == bowl and perception_error(est, cell) < TOL
