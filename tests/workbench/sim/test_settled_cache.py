"""The settled-barley cache (workbench/sim/settled_cache.py): a restored cell starts where a freshly settled one
ends, a hit is the same simulation as the miss that wrote it (in another process too), entries are per cell
and physics, and a bad entry is ignored. Off unless asked for."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from workbench.sim.cell import CellConfig, PhysicsConfig, ScoopCell
from workbench.sim.settled_cache import ENV_VAR, SettledCache

CONFIG = CellConfig(volume="low", position="s1", seed=1, renderer="tiny")


def _state(cell) -> dict[str, np.ndarray]:
    """Everything of a cell's state a scoop can read: grain poses and velocities, both arms, the F/T."""
    c = cell.client
    grains = [(*c.getBasePositionAndOrientation(g)[0], *c.getBasePositionAndOrientation(g)[1],
               *c.getBaseVelocity(g)[0], *c.getBaseVelocity(g)[1]) for g in cell.grain_ids]
    arms = [np.concatenate([a.get_q(), a.get_qd(), a.read_ft()]) for a in (cell.slave, cell.master)]
    return {"grains": np.array(grains), "arms": np.concatenate(arms)}


def _scoop(cell, steps: int = 360) -> dict[str, np.ndarray]:
    """A fixed servo motion that drives the spoon into the barley and drags it across: the states of every
    step (arms) and the grains at the end."""
    c, arm = cell.client, cell.slave
    top = cell.grain_positions()[:, 2].max()
    x, y = cell.bowl_xy
    joints, released = [], 0
    for dx, z in ((-0.03, top + 0.02), (-0.03, top - 0.012), (0.03, top - 0.012)):
        q = c.calculateInverseKinematics(arm.body, arm.tcp_link, [x + dx, y, z], maxNumIterations=200)
        arm.set_target(np.array(q[:6]), max_velocity=0.5)
        for _ in range(steps // 3):
            cell.step(1)
            joints.append(_state(cell)["arms"])
            released = max(released, int((~cell.freezer.frozen).sum()))
    return {"joints": np.array(joints), "grains": _state(cell)["grains"], "released": released}


def test_a_restored_cell_starts_exactly_where_a_freshly_settled_one_ends(tmp_path):
    with ScoopCell(CONFIG, settled_cache=False) as fresh:
        expected, images = _state(fresh), fresh.sense()
        assert fresh.settled_from == "settled"
        clock = (fresh.sim_time, fresh._steps, fresh.rng.bit_generator.state)
    for kind in ("miss", "hit"):
        with ScoopCell(CONFIG, settled_cache=tmp_path) as cell:
            assert cell.settled_from.startswith(f"cache {kind}")
            got = _state(cell)
            for name in expected:
                assert np.array_equal(got[name], expected[name]), f"{name} after a cache {kind}"
            sensed = cell.sense()
            for name in ("rgb", "depth", "joint_pos", "ft"):
                assert np.array_equal(sensed[name], images[name]), f"{name} sensed after a cache {kind}"
            assert (cell.sim_time, cell._steps, cell.rng.bit_generator.state) == clock
            assert cell.freezer.active and not cell.freezer.frozen.any()
    assert len(list(tmp_path.glob("*.npz"))) == 1


def test_a_hit_is_the_same_simulation_as_the_miss_that_wrote_it_in_another_process(tmp_path):
    with ScoopCell(CONFIG, settled_cache=tmp_path) as cell:
        assert cell.settled_from.startswith("cache miss")
        miss = _scoop(cell)
    assert miss["released"] > 0, "the motion must reach the barley (grains released from the freezer)"
    with ScoopCell(CONFIG, settled_cache=tmp_path) as cell:
        assert cell.settled_from.startswith("cache hit")
        hit = _scoop(cell)
    out = tmp_path / "other.npz"
    script = textwrap.dedent(f"""
        import numpy as np, sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from test_settled_cache import CONFIG, _scoop
        from workbench.sim.cell import ScoopCell
        with ScoopCell(CONFIG, settled_cache={str(tmp_path)!r}) as cell:
            assert cell.settled_from.startswith("cache hit"), cell.settled_from
            np.savez({str(out)!r}, **_scoop(cell))
    """)
    subprocess.run([sys.executable, "-c", script], check=True, timeout=120)
    other = np.load(out)
    for name in ("joints", "grains"):
        assert np.array_equal(hit[name], miss[name]), f"{name}: the hit left the miss's trajectory"
        assert np.array_equal(other[name], miss[name]), f"{name}: the other process left the miss's trajectory"


def test_entries_are_per_cell_and_physics_but_not_per_renderer(tmp_path):
    cache = SettledCache(tmp_path)
    base = CellConfig(volume="low", position="s1", seed=1)
    others = [CellConfig(volume="low", position="s1", seed=2),
              CellConfig(bowl="green", volume="low", position="s1", seed=1),
              CellConfig(volume="high", position="s1", seed=1), CellConfig(volume="low", position="s2", seed=1),
              CellConfig(volume="low", bowl_xy=(0.5, 1e-9), seed=1),
              CellConfig(volume="low", position="s1", seed=1, physics=PhysicsConfig(solver_iterations=11)),
              CellConfig(volume="low", position="s1", seed=1, physics=PhysicsConfig.all_grains_dynamic())]
    paths = {cache.path(c) for c in [base, *others]}
    assert len(paths) == 1 + len(others)
    assert cache.path(CellConfig(volume="low", position="s1", seed=1, renderer="tiny")) == cache.path(base)
    assert cache.path(CellConfig(volume="low", bowl_xy=(0.5, 0.0), seed=1)) != cache.path(base)  # 'xy', same spot


@pytest.mark.parametrize("damage", ["garbage", "truncated", "foreign"])
def test_a_bad_entry_is_ignored_and_rewritten(tmp_path, damage, caplog):
    with ScoopCell(CONFIG, settled_cache=False) as fresh:
        expected = _state(fresh)
    cache = SettledCache(tmp_path)
    path = cache.path(CONFIG)
    if damage == "garbage":
        path.write_bytes(b"not a settled cell")
    else:
        other = CellConfig(volume="low", position="s1", seed=2, renderer="tiny")
        ScoopCell(other, settled_cache=tmp_path).close()
        data = cache.path(other).read_bytes()
        path.write_bytes(data[: len(data) // 2] if damage == "truncated" else data)
    with ScoopCell(CONFIG, settled_cache=tmp_path) as cell:
        assert cell.settled_from.startswith("cache miss")
        got = _state(cell)
    assert all(np.array_equal(got[k], expected[k]) for k in expected)
    assert "ignoring" in caplog.text
    assert cache.load(CONFIG) is not None, "the bad entry should have been replaced by a good one"


def test_off_unless_asked_for_and_the_environment_variable(tmp_path, monkeypatch):
    monkeypatch.delenv(ENV_VAR, raising=False)
    with ScoopCell(CONFIG) as cell:
        assert cell.settled_from == "settled"
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "env"))
    with ScoopCell(CONFIG) as cell:
        assert cell.settled_from.startswith("cache miss")
    with ScoopCell(CONFIG, settled_cache=False) as cell:
        assert cell.settled_from == "settled"
    monkeypatch.setenv(ENV_VAR, "off")
    with ScoopCell(CONFIG, settle=False) as cell:
        assert cell.settled_from is None
    assert len(list((tmp_path / "env").glob("*.npz"))) == 1
