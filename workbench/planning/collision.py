"""Collision checking for planning, in a PyBullet world of its own.

`CollisionWorld(PlanningScene(...))` builds a headless DIRECT world (a separate `BulletClient`, so
planning never disturbs a running simulation) holding the slave UR5 with its spoon, the master UR5
at its base (held at a fixed configuration), the table and one bowl. `world.is_valid(q)` answers
"is the slave at joint angles q (rad) free of collisions?" and is the plain callable the planners
take. Grains are not in this world: the spoon may plough through barley.

What counts as a collision (a contact closer than `PlanningScene.margin`):
- the slave against itself, except parent-child link pairs and the pairs that already overlap in
  the reference pose `READY_Q` (the simplified link cylinders overlap around some joints: base and
  shoulder tube, forearm's wrist end and wrist 2); the spoon is one of the slave's links;
- the slave against the table (except the links that stand on it in the reference pose: base and
  shoulder), the bowl and every link of the master.

The bowl's collision shape is a compound of convex slabs (floor and walls, see
`asset_builder.bowl_urdf`), so the spoon may be anywhere in the bowl's interior but never inside
its walls or floor.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from planners import JointLimits, Trajectory, densify
from workbench.errors import UserError
from workbench.sim.arm import READY_Q
from workbench.sim.assets import asset_path
from workbench.sim.geometry import BOWLS, TABLE_CENTER_XY, UR5_JOINT_NAMES
from workbench.sim.layout import MASTER_BASE_XY, SLAVE_BASE_XY, WORKSPACE_CENTER_XY
from workbench.sim.quiet import connect, quiet_c_output


@dataclass(frozen=True)
class PlanningScene:
    """What the planning world contains.

    Args:
        bowl: "yellow" or "green".
        bowl_xy: bowl centre on the table, metres (world frame).
        master_q: the master arm's joint angles, rad (None: the ready pose).
        margin: contacts closer than this count as collisions, metres (0: only penetration).
    """

    bowl: str = "yellow"
    bowl_xy: tuple[float, float] = WORKSPACE_CENTER_XY
    master_q: tuple[float, ...] | None = None
    margin: float = 0.0

    def __post_init__(self) -> None:
        if self.bowl not in BOWLS:
            raise UserError(f"unknown bowl {self.bowl!r}: choose one of {', '.join(BOWLS)}")
        object.__setattr__(self, "bowl_xy", tuple(float(v) for v in self.bowl_xy))
        if len(self.bowl_xy) != 2:
            raise UserError(f"bowl_xy must be (x, y) in metres, got {self.bowl_xy}")
        if self.master_q is not None:
            object.__setattr__(self, "master_q", tuple(float(v) for v in self.master_q))
            if len(self.master_q) != 6:
                raise UserError(f"master_q must have 6 joint angles (rad), got {len(self.master_q)}")
        if not 0.0 <= self.margin <= 0.05:
            raise UserError(f"margin must be in [0, 0.05] m, got {self.margin}")


_SLAVE_GROUP, _OBSTACLE_GROUP = 1, 2


def _load_arm(client, role: str, base_xy: tuple[float, float],
              self_collision: bool) -> tuple[int, list[int], dict[str, int]]:
    flags = client.URDF_USE_SELF_COLLISION | client.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT if self_collision else 0
    body = client.loadURDF(asset_path(f"ur5_{role}.urdf"), basePosition=(*base_xy, 0.0), useFixedBase=True,
                           flags=flags)
    names = {client.getJointInfo(body, j)[12].decode(): j for j in range(client.getNumJoints(body))}
    joints = [names[f"{n}_link"] for n in UR5_JOINT_NAMES]
    return body, joints, names


class CollisionWorld:
    """A planning world: slave (with spoon), master, table and bowl, in a DIRECT client of its own.

    Attributes:
        client: the world's `BulletClient`.
        table, bowl, master: the obstacles' body ids.
        excluded: the (slave link, other) pairs not checked, by name; `excluded_pairs` by index
            (slave link, other body, other link).
        slave: the slave's body id; `joint_indices` its 6 arm joints; `tcp_link` the spoon head.
        scene: the current PlanningScene (bowl position and master pose change with `set_bowl`,
            `set_master_q`).
        checks: how many configurations `is_valid` has checked.
    """

    def __init__(self, scene: PlanningScene = PlanningScene()):
        self.scene = scene
        self.client = connect()
        c = self.client
        # Contacts are reported up to this separation; we only need those closer than the margin.
        c.setPhysicsEngineParameter(contactBreakingThreshold=max(scene.margin, 0.0) + 0.001)
        self.table = c.loadURDF(asset_path("table.urdf"), basePosition=(*TABLE_CENTER_XY, 0.0), useFixedBase=True)
        self.slave, self.joint_indices, names = _load_arm(c, "slave", SLAVE_BASE_XY, self_collision=True)
        self.tcp_link = names["tcp_link"]
        self.tool_link = names["tool_link"]
        self.master, self.master_joints, _ = _load_arm(c, "master", MASTER_BASE_XY, self_collision=False)
        self.bowl = c.loadURDF(asset_path(f"bowl_{scene.bowl}.urdf"), basePosition=(*scene.bowl_xy, 0.0),
                               useFixedBase=True)
        self._link_names = {-1: "base_link", **{j: n for n, j in names.items()}}
        self._body_names = {self.table: "table", self.bowl: "bowl", self.master: "master", self.slave: "slave"}
        self.checks = 0
        # The hot path: BulletClient builds a new partial on every attribute access, so keep these.
        self._reset_joints = c.resetJointStatesMultiDof
        self._detect = c.performCollisionDetection
        self._contact_points = c.getContactPoints
        # Obstacles collide with the slave only (not with each other): less work per check.
        for body in (self.table, self.bowl, self.master):
            for link in range(-1, c.getNumJoints(body)):
                c.setCollisionFilterGroupMask(body, link, _OBSTACLE_GROUP, _SLAVE_GROUP)
        for link in range(-1, c.getNumJoints(self.slave)):
            c.setCollisionFilterGroupMask(self.slave, link, _SLAVE_GROUP, _SLAVE_GROUP | _OBSTACLE_GROUP)
        self.set_master_q(scene.master_q if scene.master_q is not None else READY_Q)
        self._exclude_reference_overlaps()

    # --- scene -----------------------------------------------------------------------------------
    def _exclude_reference_overlaps(self) -> None:
        """Disable the pairs that touch in the reference pose (modelling overlaps, not collisions)."""
        c = self.client
        master_q = self.scene.master_q
        self.set_master_q(READY_Q)
        far_bowl = self.scene.bowl_xy
        self._place_bowl((10.0, 10.0))  # out of the way
        self.set_q(READY_Q)
        c.performCollisionDetection()
        self.excluded: list[tuple[str, str]] = []
        self.excluded_pairs: list[tuple[int, int, int]] = []  # (slave link, other body, its link)
        for pt in c.getContactPoints(bodyA=self.slave):
            if pt[8] >= self.scene.margin:
                continue
            other, la, lb = pt[2], pt[3], pt[4]
            if other in (self.master, self.bowl):
                continue  # never exclude these: the reference pose must simply be clear of them
            c.setCollisionFilterPair(self.slave, other, la, lb, 0)
            if other == self.slave:
                c.setCollisionFilterPair(self.slave, other, lb, la, 0)
            self.excluded.append((self._link_names[la], self._describe(other, lb)))
            self.excluded_pairs.append((la, other, lb))
        self.excluded = sorted(set(self.excluded))
        self.excluded_pairs = sorted(set(self.excluded_pairs))
        self._place_bowl(far_bowl)
        self.set_master_q(master_q if master_q is not None else READY_Q)

    def _describe(self, body: int, link: int) -> str:
        if body == self.slave:
            return self._link_names.get(link, str(link))
        return self._body_names.get(body, str(body)) + ("" if link < 0 else f":{link}")

    def set_bowl(self, bowl_xy: tuple[float, float]) -> None:
        """Move the bowl to `bowl_xy` (metres) on the table."""
        self.scene = replace(self.scene, bowl_xy=tuple(float(v) for v in bowl_xy))
        self._place_bowl(self.scene.bowl_xy)

    def _place_bowl(self, xy: tuple[float, float]) -> None:
        # resetBasePositionAndOrientation places the base's centre of mass, not its URDF frame: add
        # the inertial offset (the bowl's is 8 mm up), or the whole bowl sinks by that much.
        com = self.client.getDynamicsInfo(self.bowl, -1)[3]
        self.client.resetBasePositionAndOrientation(self.bowl, (xy[0] + com[0], xy[1] + com[1], com[2]),
                                                    (0, 0, 0, 1))

    def set_master_q(self, q: np.ndarray) -> None:
        """Hold the master arm at joint angles `q` (rad)."""
        for j, v in zip(self.master_joints, np.asarray(q, dtype=float), strict=True):
            self.client.resetJointState(self.master, j, float(v), 0.0)

    # --- queries ---------------------------------------------------------------------------------
    def set_q(self, q: np.ndarray) -> None:
        """Put the slave at joint angles `q` (6,), rad."""
        values = [[v] for v in np.asarray(q, dtype=float).tolist()]
        if len(values) != 6:
            raise ValueError(f"the slave has 6 joints; got {len(values)} joint angles")
        self._reset_joints(self.slave, self.joint_indices, values)

    def _contacts(self, q: np.ndarray) -> list:
        self.set_q(q)
        self._detect()
        margin = self.scene.margin
        return [pt for pt in self._contact_points(bodyA=self.slave) if pt[8] < margin]

    def is_valid(self, q: np.ndarray) -> bool:
        """True when the slave at `q` (6,) rad touches nothing (see the module docstring)."""
        self.checks += 1
        return not self._contacts(q)

    __call__ = is_valid

    def collisions(self, q: np.ndarray) -> list[str]:
        """Names of the colliding pairs at `q`, e.g. ['tool_link-bowl'] (for reports and debugging)."""
        pairs = {f"{self._link_names.get(pt[3], pt[3])}-{self._describe(pt[2], pt[4])}" for pt in self._contacts(q)}
        return sorted(pairs)

    def tcp_pose(self, q: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Spoon head position (3,) m and quaternion xyzw (4,) at `q` (default: the current joints)."""
        if q is not None:
            self.set_q(q)
        state = self.client.getLinkState(self.slave, self.tcp_link, computeForwardKinematics=True)
        return np.array(state[4]), np.array(state[5])

    def tcp_matrix(self, q: np.ndarray | None = None) -> np.ndarray:
        """Spoon head pose as a 4x4 homogeneous matrix (world frame, metres)."""
        pos, quat = self.tcp_pose(q)
        T = np.eye(4)
        T[:3, :3] = np.array(self.client.getMatrixFromQuaternion(quat)).reshape(3, 3)
        T[:3, 3] = pos
        return T

    def close(self) -> None:
        if self.client is not None:
            with contextlib.suppress(self.client.error), quiet_c_output():
                self.client.disconnect()
            self.client = None

    def __enter__(self) -> CollisionWorld:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def check_trajectory(traj: Trajectory, is_valid: Callable[[np.ndarray], bool], limits: JointLimits,
                     max_step: float = 0.01, tol: float = 1e-6) -> list[str]:
    """Re-check a timed trajectory: position, velocity and acceleration limits, then collisions.

    The samples are joined by straight segments and densified so that no two checked
    configurations are more than `max_step` rad apart.

    Returns:
        Human-readable problems; empty when the trajectory is fine.
    """
    problems = traj.check_limits(limits, tol=tol)
    q = traj.q
    if not is_valid(q[0]):
        return [*problems, f"collision at t={traj.t[0]:.3f} s"]
    for k in range(1, len(traj)):
        if np.linalg.norm(q[k] - q[k - 1]) < 1e-12:
            continue
        segment = densify(q[k - 1:k + 1], max_step)[1:]
        if not all(is_valid(x) for x in segment):
            return [*problems, f"collision between t={traj.t[k - 1]:.3f} s and {traj.t[k]:.3f} s"]
    return problems
