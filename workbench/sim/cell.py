"""The scooping cell of the paper: two UR5 arms, a table, a bowl of barley and a Kinect above.

A cell is built from a frozen `CellConfig` into a PyBullet world of its own (an explicit
`BulletClient`), so several cells in one process never interfere: dataset workers rely on it.

    cell = ScoopCell(CellConfig(bowl="green", volume="low", position="s4", seed=3))
    rgb, depth = cell.camera.capture()
    cell.slave.set_target(q); cell.step(24)
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
from dataclasses import asdict, dataclass, replace

import numpy as np

from workbench.errors import UserError
from workbench.sim.arm import READY_Q, UR5Arm
from workbench.sim.assets import asset_path
from workbench.sim.barley import (
    GRAIN_COUNTS,
    GrainFreezer,
    create_grains,
    grain_positions,
    grain_speeds,
    pour_positions,
)
from workbench.sim.camera import KinectCamera, KinectConfig
from workbench.sim.geometry import BOWLS, TABLE_CENTER_XY, TABLE_SIZE
from workbench.sim.layout import (
    MASTER_BASE_XY,
    NAMED_POSITIONS,
    SLAVE_BASE_XY,
    VOLUMES,
    grid_cell_name,
    grid_cell_xy,
    named_position_xy,
)
from workbench.sim.quiet import connect, quiet_c_output
from workbench.sim.settled_cache import SettledCache
from workbench.sim.settled_cache import capture as capture_settled
from workbench.sim.settled_cache import resolve as resolve_settled_cache
from workbench.sim.settled_cache import restore as restore_settled

logger = logging.getLogger(__name__)

TIME_STEP = 1.0 / 240.0


@dataclass(frozen=True)
class PhysicsConfig:
    """Engine settings. Defaults are the fast ones measured in benchmarks/bench_cell.py."""

    time_step: float = TIME_STEP
    solver_iterations: int = 10
    contact_breaking_threshold: float = 0.001  # PyBullet's default 0.02 m makes grains 4-5x slower
    cone_friction: bool = False  # the pyramid approximation: ~1.2x faster with 1,400 grain contacts
    grain_sleeping: bool = True
    grain_maximal_coordinates: bool = True
    # After settling, grains farther than this from the spoon (its handle and cup as boxes) are held
    # static (mass 0, at rest where they lie) and released when it comes nearer: the solver then carries
    # only the grains the spoon can reach, with the same grains-in-spoon statistics over 20 seeds
    # (benchmarks/bench_granular.py, docs/benchmarks.md). 0 simulates every grain at every step: the
    # physics of every recording made before this field existed (env_args without it read as 0).
    freeze_radius: float = 0.04
    freeze_every: int = 6  # steps between updates: 25 ms, in which the spoon moves < 1.5 cm

    def __post_init__(self):
        if self.freeze_radius < 0 or self.freeze_every < 1:
            raise UserError(f"freeze_radius must be >= 0 m (0 = off) and freeze_every >= 1 step, got "
                            f"{self.freeze_radius} and {self.freeze_every}")

    @classmethod
    def pybullet_defaults(cls) -> PhysicsConfig:
        """PyBullet's own defaults: the baseline the benchmarks compare against."""
        return cls(solver_iterations=50, contact_breaking_threshold=0.02, cone_friction=True,
                   grain_sleeping=False, grain_maximal_coordinates=False, freeze_radius=0.0)

    @classmethod
    def all_grains_dynamic(cls) -> PhysicsConfig:
        """The physics before grain freezing (freeze_radius 0): every grain simulated at every step."""
        return cls(freeze_radius=0.0)


@dataclass(frozen=True)
class CellConfig:
    """Everything that defines a cell. Give at most one of `position`, `grid_cell`, `bowl_xy`.

    Args:
        bowl: "yellow" or "green".
        volume: "high" or "low" barley.
        position: a named position "s1".."s7" (the default is s1).
        grid_cell: (i, j) on the 10x10 grid, 0-based.
        bowl_xy: any (x, y) on the table, metres.
        seed: grain jitter, depth noise; the same seed gives the same grains and images.
        renderer: "auto", "egl" or "tiny".
    """

    bowl: str = "yellow"
    volume: str = "high"
    position: str | None = None
    grid_cell: tuple[int, int] | None = None
    bowl_xy: tuple[float, float] | None = None
    seed: int = 0
    renderer: str = "auto"
    physics: PhysicsConfig = PhysicsConfig()
    camera: KinectConfig = KinectConfig()

    def __post_init__(self):
        if self.bowl not in BOWLS:
            raise UserError(f"unknown bowl {self.bowl!r}: choose one of {', '.join(BOWLS)}")
        if self.volume not in VOLUMES:
            raise UserError(f"unknown volume {self.volume!r}: choose one of {', '.join(VOLUMES)}")
        if not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise UserError(f"the cell's seed must be a non-negative integer (numpy's generators), got {self.seed!r}")
        given = [n for n in ("position", "grid_cell", "bowl_xy") if getattr(self, n) is not None]
        if len(given) > 1:
            raise UserError(f"give only one of position, grid_cell, bowl_xy (got {', '.join(given)})")
        if self.position is not None:
            named_position_xy(self.position)
        if self.grid_cell is not None:
            object.__setattr__(self, "grid_cell", tuple(int(v) for v in self.grid_cell))
            grid_cell_xy(*self.grid_cell)
        if self.bowl_xy is not None:
            x, y = (float(v) for v in self.bowl_xy)
            object.__setattr__(self, "bowl_xy", (x, y))
            if not _on_table(x, y, margin=BOWLS[self.bowl].top_radius + 0.01):
                raise UserError(f"the bowl at {x:g},{y:g} is off the table: keep x in {_table_range(0)} "
                                 f"and y in {_table_range(1)}")
            for arm, base in (("slave", SLAVE_BASE_XY), ("master", MASTER_BASE_XY)):
                if np.hypot(x - base[0], y - base[1]) < 0.2:
                    raise UserError(f"the bowl at {x:g},{y:g} collides with the {arm}'s base at "
                                    f"{base[0]:g},{base[1]:g}: keep it 0.2 m away")

    @property
    def resolved_bowl_xy(self) -> tuple[float, float]:
        if self.bowl_xy is not None:
            return self.bowl_xy
        if self.grid_cell is not None:
            return grid_cell_xy(*self.grid_cell)
        return named_position_xy(self.position or "s1")

    @property
    def position_name(self) -> str:
        """As stored in episode attributes: 's1'..'s7', 'grid_I_J' or 'xy'."""
        if self.bowl_xy is not None:
            return "xy"
        if self.grid_cell is not None:
            return grid_cell_name(*self.grid_cell)
        return self.position or "s1"

    def to_json(self) -> str:
        return json.dumps(asdict(self))


def _table_range(axis: int) -> tuple[float, float]:
    half = TABLE_SIZE[axis] / 2
    return (round(TABLE_CENTER_XY[axis] - half, 3), round(TABLE_CENTER_XY[axis] + half, 3))


def _on_table(x: float, y: float, margin: float) -> bool:
    (x0, x1), (y0, y1) = _table_range(0), _table_range(1)
    return x0 + margin <= x <= x1 - margin and y0 + margin <= y <= y1 - margin


class ScoopCell:
    """A built cell. Attributes: `client`, `slave`, `master` (UR5Arm), `bowl_id`, `bowl_shape`,
    `bowl_xy`, `grain_ids`, `camera` (KinectCamera), `config`.

    Args:
        config: the frozen description of the cell.
        gui: open PyBullet's GUI instead of a headless DIRECT world.
        settle: pour and settle the barley now (False leaves grains where they were poured).
        gui_options: PyBullet's window options ("--width=800 --height=600").
        settled_cache: restore the settled barley from this folder (True: the default folder; False: off;
            None: the WORKBENCH_SETTLED_CACHE environment variable, off when unset). Off by default: a
            restored cell is a different simulation from one settled with the cache off, though hits and
            misses are the same one (workbench/sim/settled_cache.py says why). Ignored for a GUI cell.
    """

    def __init__(self, config: CellConfig = CellConfig(), gui: bool = False, settle: bool = True,
                 gui_options: str = "", settled_cache: bool | str | os.PathLike | None = None):
        self.config = config
        self.gui = gui
        self._gui_options = gui_options
        self.settled_from: str | None = None  # after settling: "settled", or "cache hit" / "cache miss" and a path
        self._build()
        if settle:
            cache = None if gui else resolve_settled_cache(settled_cache)
            if cache is None:
                self.settle()
                self.settled_from = "settled"
            else:
                self._settle_through(cache)

    def _build(self) -> None:
        """The world as poured: table, arms at the ready pose, bowl, grains, camera; nothing stepped."""
        config, gui = self.config, self.gui
        self.client = connect(gui, options=self._gui_options)
        c, phys = self.client, config.physics
        c.resetSimulation()
        c.setGravity(0, 0, -9.81)
        c.setPhysicsEngineParameter(fixedTimeStep=phys.time_step, numSolverIterations=phys.solver_iterations,
                                    contactBreakingThreshold=phys.contact_breaking_threshold,
                                    enableConeFriction=int(phys.cone_friction))
        # The camera first: PyBullet's EGL plugin only draws bodies loaded after it.
        self.camera = KinectCamera(c, config.camera, seed=config.seed, renderer=config.renderer)
        if gui:
            c.configureDebugVisualizer(c.COV_ENABLE_GUI, 0)
            c.resetDebugVisualizerCamera(1.5, 50, -35, (0.35, -0.4, 0.1))
        self.table_id = c.loadURDF(asset_path("table.urdf"), basePosition=(*TABLE_CENTER_XY, 0.0), useFixedBase=True)
        self.slave = UR5Arm(c, "slave", SLAVE_BASE_XY)
        self.master = UR5Arm(c, "master", MASTER_BASE_XY)
        self.bowl_shape = BOWLS[config.bowl]
        self.bowl_xy = config.resolved_bowl_xy
        self.bowl_id = c.loadURDF(asset_path(f"bowl_{config.bowl}.urdf"), basePosition=(*self.bowl_xy, 0.0),
                                  useFixedBase=True)
        c.changeDynamics(self.bowl_id, -1, lateralFriction=0.5)
        self.rng = np.random.default_rng(config.seed)
        pts = pour_positions(self.bowl_shape, self.bowl_xy, GRAIN_COUNTS[config.volume], self.rng)
        self.grain_ids = create_grains(c, pts, phys.grain_maximal_coordinates, phys.grain_sleeping)
        # The table and the bowl never move: the camera draws them once (its cached background layer).
        # Not in a window: hiding bodies for a pass could show there as a flicker.
        self.camera.set_layers(static=[self.table_id, self.bowl_id],
                               moving=[self.slave.body, self.master.body, *self.grain_ids])
        self.camera.layered = self.camera.layered and not gui
        self.freezer = GrainFreezer(c, self.grain_ids, phys.freeze_radius) if phys.freeze_radius > 0 else None
        self.sim_time = 0.0
        self._steps = 0

    def _settle_through(self, cache: SettledCache) -> None:
        """Restore the settled barley from `cache`; on a miss settle a scratch copy of this cell, store it and
        restore that, so that a miss and a later hit are the same simulation."""
        state = cache.load(self.config)
        if state is not None:
            if restore_settled(self, state):
                self.settled_from = f"cache hit {cache.path(self.config)}"
                return
            logger.warning("settled cache: %s did not restore into this cell; settling it again",
                           cache.path(self.config))
            self.close()  # the failed restore may have changed the world: build it again
            self._build()
        with ScoopCell(replace(self.config, renderer="tiny"), settled_cache=False) as scratch:
            state = capture_settled(scratch)
        written = cache.store(self.config, state)
        if not restore_settled(self, state):
            raise RuntimeError("a freshly settled state did not restore into an identical cell: a bug in "
                               "workbench/sim/settled_cache.py (run with WORKBENCH_SETTLED_CACHE=off)")
        self.settled_from = f"cache miss {written or '(not written)'}"

    # --- stepping --------------------------------------------------------------------------------
    def step(self, n: int = 1) -> None:
        every = self.config.physics.freeze_every
        if self.slave.held_ft is not None:  # a restored settled cell: its F/T readings are the physics' again
            self.slave.held_ft = self.master.held_ft = None
        for _ in range(n):
            if self.freezer is not None and self.freezer.active and self._steps % every == 0:
                self.freezer.update(self.slave.spoon_boxes())
            self.client.stepSimulation()
            self._steps += 1
        self.sim_time += n * self.config.physics.time_step

    def settle(self, max_seconds: float = 3.0, speed_tol: float = 0.01) -> float:
        """Step until every grain moves slower than `speed_tol` m/s (or `max_seconds`); returns seconds."""
        dt = self.config.physics.time_step
        steps_per_check = int(round(0.1 / dt))
        elapsed = 0.0
        while elapsed < max_seconds:
            self.step(steps_per_check)
            elapsed += steps_per_check * dt
            if grain_speeds(self.client, self.grain_ids).max() < speed_tol:
                break
        if self.freezer is not None:
            self.freezer.active = True  # freezing a pile still in motion would hold grains in mid-air
        return elapsed

    # --- state -----------------------------------------------------------------------------------
    def grain_positions(self) -> np.ndarray:
        return grain_positions(self.client, self.grain_ids)

    def reset_arms(self, q: np.ndarray = READY_Q) -> None:
        self.slave.reset_q(q)
        self.master.reset_q(q)
        if self.freezer is not None and self.freezer.active:  # a teleported spoon must not wait for the next update
            self.freezer.update(self.slave.spoon_boxes())

    def sense(self, images: bool = True) -> dict[str, np.ndarray | None]:
        """What the robot senses now: the Kinect crop and the slave's joints and wrist wrench.

        Returns:
            rgb (130,130,3) uint8; depth (130,130) float32, metres (0 = no reading); joint_pos (6,)
            float64, rad; ft (6,) float64, gravity-compensated wrench in the sensor frame (N, N m).
            With `images=False` rgb and depth are None and nothing is rendered.
        """
        rgb, depth = self.camera.capture() if images else (None, None)
        return {"rgb": rgb, "depth": depth, "joint_pos": self.slave.get_q(), "ft": self.slave.read_ft()}

    # --- pictures and the GUI window ---------------------------------------------------------------
    def overview_image(self, width: int = 640, height: int = 480) -> np.ndarray:
        """A third-person view of the whole cell, (height, width, 3) uint8."""
        from workbench.sim.render import overview_image

        return overview_image(self.client, width, height)

    def keyboard_events(self) -> dict:
        """The GUI window's key events since the last call (PyBullet's `getKeyboardEvents`)."""
        return self.client.getKeyboardEvents()

    def close(self) -> None:
        if self.client is not None:
            with contextlib.suppress(self.client.error), quiet_c_output():
                self.client.disconnect()
            self.client = None

    def __enter__(self) -> ScoopCell:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def describe(self) -> dict:
        """Plain-data summary (for episode attributes and logs)."""
        return {"bowl": self.config.bowl, "volume": self.config.volume, "position": self.config.position_name,
                "bowl_xy": list(self.bowl_xy), "seed": self.config.seed, "grains": len(self.grain_ids),
                "renderer": self.camera.renderer}


__all__ = ["CellConfig", "PhysicsConfig", "ScoopCell", "NAMED_POSITIONS", "TIME_STEP"]
