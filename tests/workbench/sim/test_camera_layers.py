"""The two-layer crop render (cached static background + moving bodies) against the single pass over
every body (the renderer before issue 14), on scenes where the arm and the grains are where it matters."""

from __future__ import annotations

import numpy as np
import pytest


def _both(cell, full_frame: bool = False):
    """(layered, single-pass) captures of the same state with the same depth noise."""
    cam = cell.camera
    out = []
    for layered in (True, False):
        cam.layered = layered
        cam.rng = np.random.default_rng(7)
        out.append(cam.capture(full_frame=full_frame))
    cam.layered = True
    return out


def _assert_same(layered, single):
    (rgb_a, depth_a), (rgb_b, depth_b) = layered, single
    diff = np.abs(rgb_a.astype(int) - rgb_b.astype(int))
    assert diff.mean() < 0.05, f"mean abs RGB difference {diff.mean():.3f}"
    assert (diff.max(axis=-1) > 0).mean() < 0.002, "more than 0.2 % of the pixels differ"
    assert np.median(np.abs(depth_a - depth_b)) == 0.0
    assert np.abs(depth_a - depth_b).mean() < 1e-4


def _spoon_to(cell, xyz, steps: int = 240):
    arm = cell.slave
    _, quat = arm.tcp_pose()
    q = cell.client.calculateInverseKinematics(arm.body, arm.tcp_link, list(xyz), quat.tolist(),
                                               restPoses=arm.get_q().tolist(), maxNumIterations=100)
    arm.set_target(np.array(q[:6]))
    cell.step(steps)


@pytest.mark.parametrize("bowl,position", [("yellow", "s1"), ("green", "s4")])
def test_layered_crop_equals_the_single_pass_settled_and_with_the_spoon_in_the_barley(cell_factory, bowl, position):
    cell = cell_factory(bowl=bowl, position=position, renderer="tiny")
    assert cell.camera.layered
    _assert_same(*_both(cell))  # settled, arm at the ready pose
    bx, by = cell.bowl_xy
    top = cell.bowl_shape.floor + cell.bowl_shape.depth
    _spoon_to(cell, (bx, by, top + 0.05))  # the arm over the bowl
    _assert_same(*_both(cell))
    _spoon_to(cell, (bx + 0.02, by, cell.bowl_shape.floor + 0.045))  # the spoon in the barley
    _spoon_to(cell, (bx - 0.02, by, cell.bowl_shape.floor + 0.045), steps=60)  # grains moving
    _assert_same(*_both(cell))
    _assert_same(*_both(cell, full_frame=True))


def test_layers_restore_every_colour_and_redraw_when_a_static_body_moves(cell_factory):
    cell = cell_factory(renderer="tiny")
    c = cell.client
    before = [c.getVisualShapeData(b) for b in (cell.table_id, cell.bowl_id, cell.slave.body, cell.grain_ids[0])]
    cell.camera.capture()
    after = [c.getVisualShapeData(b) for b in (cell.table_id, cell.bowl_id, cell.slave.body, cell.grain_ids[0])]
    assert before == after
    # A static body moved (as a scripted scene might): the background follows.
    c.resetBasePositionAndOrientation(cell.bowl_id, (*cell.bowl_xy, 0.01), (0, 0, 0, 1))
    _assert_same(*_both(cell))


def test_one_pass_where_asked_for(cell_factory):
    from workbench.sim.camera import KinectCamera

    cell = cell_factory(renderer="tiny", settle=False)
    assert cell.camera.layered
    assert not KinectCamera(cell.client, renderer="tiny", layered=False).layered
