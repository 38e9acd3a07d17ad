"""Position names say where they are, whatever grid produced them."""

from __future__ import annotations

import pytest

from learners.episodes.spec import POSITION_RE
from workbench.data.plan_config import PlanDatasetConfig
from workbench.execution.build import demonstrated_positions
from workbench.sim.layout import (
    GRID_SIZE,
    NAMED_POSITIONS,
    grid_cell_name,
    grid_cell_xy,
    parse_grid_name,
    position_xy,
)


def test_a_small_grids_cell_names_its_own_place_not_the_10x10_cell():
    # the latent bug: the 2x2 plan-dataset called its cell (1, 1) "grid_1_1", the 10x10 grid's (0.43, -0.07)
    name = grid_cell_name(1, 1, size=2)
    assert name == "grid2x2_1_1" and POSITION_RE.match(name)
    assert position_xy(name) == pytest.approx((0.55, 0.05))
    assert position_xy("grid_1_1") == pytest.approx((0.43, -0.07))
    assert position_xy("xy_0.532_-0.083") == (0.532, -0.083)  # a free placement names its place too
    tasks = PlanDatasetConfig(out="x.h5", grid=2).tasks()
    assert [t[0] for t in tasks] == ["grid2x2_0_0", "grid2x2_0_1", "grid2x2_1_0", "grid2x2_1_1"]
    for name, x, y in tasks:
        assert position_xy(name) == (x, y)


def test_10x10_names_are_unchanged_and_every_name_round_trips():
    assert grid_cell_name(3, 7) == "grid_3_7" and parse_grid_name("grid_3_7") == (3, 7, GRID_SIZE)
    assert [t[0] for t in PlanDatasetConfig(out="x.h5").tasks()][:2] == ["grid_0_0", "grid_0_1"]
    for size in (1, 3, GRID_SIZE):
        for i, j in ((0, 0), (size - 1, 0), (size - 1, size - 1)):
            name = grid_cell_name(i, j, size)
            assert POSITION_RE.match(name) and parse_grid_name(name) == (i, j, size)
            assert position_xy(name) == grid_cell_xy(i, j, size)
    assert all(position_xy(n) == xy for n, xy in NAMED_POSITIONS.items())


@pytest.mark.parametrize(("name", "message"), [("xy", "use the episode's bowl_xy"), ("s9", "unknown position"),
                                               ("grid2x2_2_0", "outside the 2x2 grid"),
                                               ("grid2x3_0_0", "unknown position")])
def test_unresolvable_names_say_why(name, message):
    with pytest.raises(ValueError, match=message):
        position_xy(name)


def test_demonstrated_positions_prefer_the_recorded_bowl_xy():
    recorded = {"provenance": {"positions": ["grid_1_1", "xy"], "bowl_xy": [[0.55, 0.05], [0.47, -0.02]]}}
    assert demonstrated_positions(recorded) == [(0.55, 0.05), (0.47, -0.02)]
    by_name = {"provenance": {"positions": ["grid2x2_1_1", "s1", "xy"]}}  # older checkpoints: names only
    assert demonstrated_positions(by_name) == [pytest.approx((0.55, 0.05)), NAMED_POSITIONS["s1"]]
    assert demonstrated_positions({}) == []
