"""One UR5 arm in a PyBullet world: joints, position control, the wrist F/T sensor, the tool frame.

The URDF (`urdf/ur5_{master,slave}.urdf`, built by `workbench.sim.asset_builder`) has joints 0-5 revolute,
`ft_joint` (fixed, carries the force-torque sensor), `tool_joint` (the spoon or handle) and
`tcp_joint` (the tool centre point: the spoon head's frame on the slave).
"""

from __future__ import annotations

import math

import numpy as np

from workbench.sim.assets import asset_path
from workbench.sim.geometry import (
    SPOON_CUP_DEPTH,
    SPOON_CUP_HALF_LENGTH,
    SPOON_CUP_HALF_WIDTH,
    SPOON_HANDLE_LENGTH,
    SPOON_HANDLE_SECTION,
    SPOON_WALL,
    UR5_DH_A,
    UR5_DH_ALPHA,
    UR5_DH_D,
    UR5_EFFORT,
    UR5_JOINT_NAMES,
    UR5_LIMIT_LOWER,
    UR5_LIMIT_UPPER,
    UR5_MAX_VELOCITY,
)

# The "ready" pose: shoulder turned to face +x (the DH zero pose points along -x), the spoon's handle
# pointing straight down with its head at about (0.35, 0.11, 0.18) m, the cup opening facing +x.
READY_Q = np.array([math.pi, -1.9, 1.9, -1.57, -math.pi / 2, math.pi / 2])


def dh_forward_kinematics(q: np.ndarray) -> np.ndarray:
    """Flange pose (4x4, base frame) of the UR5 from its DH parameters; q in radians, shape (6,)."""
    T = np.eye(4)
    for i in range(6):
        ct, st = math.cos(q[i]), math.sin(q[i])
        ca, sa = math.cos(UR5_DH_ALPHA[i]), math.sin(UR5_DH_ALPHA[i])
        T = T @ np.array([
            [ct, -st * ca, st * sa, UR5_DH_A[i] * ct],
            [st, ct * ca, -ct * sa, UR5_DH_A[i] * st],
            [0.0, sa, ca, UR5_DH_D[i]],
            [0.0, 0.0, 0.0, 1.0],
        ])
    return T


class UR5Arm:
    """A UR5 loaded into `client` at `base_xy` (on the table top, facing +x).

    Args:
        client: a `pybullet_utils.bullet_client.BulletClient`; every call goes through it.
        role: "slave" (with the spoon) or "master" (with a handle).
        base_xy: base position on the table, metres.
        self_collision: load with self-collision between non-adjacent links (planning worlds).
    """

    NUM_JOINTS = 6
    LOWER = np.array(UR5_LIMIT_LOWER)
    UPPER = np.array(UR5_LIMIT_UPPER)
    MAX_VELOCITY = UR5_MAX_VELOCITY

    def __init__(self, client, role: str, base_xy: tuple[float, float], self_collision: bool = False):
        if role not in ("slave", "master"):
            raise ValueError(f"arm role {role!r} is unknown: use 'slave' or 'master'")
        self.client = client
        # The hot path (several calls a physics step): BulletClient builds a new partial on every attribute access.
        self._get_link_state = client.getLinkState
        self._get_link_states = client.getLinkStates
        self._matrix_from_quaternion = client.getMatrixFromQuaternion
        self.role = role
        flags = client.URDF_USE_INERTIA_FROM_FILE
        if self_collision:
            flags |= client.URDF_USE_SELF_COLLISION | client.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT
        self.base_position = np.array([*base_xy, 0.0])  # the base link's frame (not its centre of mass)
        self.body = client.loadURDF(asset_path(f"ur5_{role}.urdf"), basePosition=self.base_position.tolist(),
                                    useFixedBase=True, flags=flags)
        names = {client.getJointInfo(self.body, j)[1].decode(): j for j in range(client.getNumJoints(self.body))}
        self.joint_indices = [names[f"{n}_joint"] for n in UR5_JOINT_NAMES]
        self.ft_joint = names["ft_joint"]
        self.tool_link = names["tool_joint"]
        self.tcp_link = names["tcp_joint"]
        client.enableJointForceTorqueSensor(self.body, self.ft_joint, True)
        # Links carried by the sensor (it reads their weight): the sensor body, the tool, the TCP frame.
        self._ft_payload = [j for j in range(client.getNumJoints(self.body)) if j >= self.ft_joint]
        self._ft_masses = np.array([client.getDynamicsInfo(self.body, j)[0] for j in self._ft_payload])
        # The sensor's reading of the last settling step, held by a cell restored from the settled cache until
        # its next step (PyBullet computes joint reactions only in a step; a restored world has none yet).
        self.held_ft: np.ndarray | None = None
        self.reset_q(READY_Q)
        # The TCP's fixed pose in the flange frame (the flange is the F/T sensor's frame, the DH model's
        # end): what `tcp_matrix_at` adds to the DH forward kinematics.
        self._flange_to_tcp = np.linalg.inv(self._base_to_flange(READY_Q)) @ self.tcp_matrix()

    # --- joints ----------------------------------------------------------------------------------
    def reset_q(self, q: np.ndarray) -> None:
        """Teleport to joint angles q (rad) at rest, and hold them under position control."""
        q = np.asarray(q, dtype=float)
        for j, v in zip(self.joint_indices, q, strict=True):
            self.client.resetJointState(self.body, j, float(v), 0.0)
        self.set_target(q)

    def set_joint_states(self, q: np.ndarray, qd: np.ndarray) -> None:
        """Teleport the six joints to angles q (rad) moving at qd (rad/s); the motor targets are left alone."""
        for j, v, w in zip(self.joint_indices, q, qd, strict=True):
            self.client.resetJointState(self.body, j, float(v), float(w))

    def joint_state(self, k: int) -> tuple[float, float]:
        """Angle (rad) and speed (rad/s) of joint k (0 = shoulder pan .. 5 = wrist 3)."""
        angle, speed = self.client.getJointState(self.body, self.joint_indices[k])[:2]
        return float(angle), float(speed)

    def set_joint_state(self, k: int, angle: float, speed: float = 0.0) -> None:
        """Teleport joint k alone to `angle` (rad) moving at `speed` (rad/s); no physics step happens."""
        self.client.resetJointState(self.body, self.joint_indices[k], float(angle), float(speed))

    def get_q(self) -> np.ndarray:
        return np.array([s[0] for s in self.client.getJointStates(self.body, self.joint_indices)])

    def get_qd(self) -> np.ndarray:
        return np.array([s[1] for s in self.client.getJointStates(self.body, self.joint_indices)])

    def set_target(self, q: np.ndarray, max_velocity: float | None = None) -> None:
        """Position-control target (rad), clipped to the joint limits; velocity capped at 180 deg/s."""
        q = np.clip(np.asarray(q, dtype=float), self.LOWER, self.UPPER)
        vmax = self.MAX_VELOCITY if max_velocity is None else min(max_velocity, self.MAX_VELOCITY)
        self.client.setJointMotorControlArray(
            self.body, self.joint_indices, self.client.POSITION_CONTROL, targetPositions=q.tolist(),
            forces=list(UR5_EFFORT), positionGains=[0.3] * 6, velocityGains=[1.0] * 6,
        )
        for j in self.joint_indices:
            self.client.changeDynamics(self.body, j, maxJointVelocity=vmax)

    def command(self, q: np.ndarray, qd: np.ndarray) -> None:
        """One control tick's servo command: position target q (rad) with velocity feed-forward qd
        (rad/s). The caller keeps q inside the limits; cheaper than `set_target` (no dynamics change)."""
        self.client.setJointMotorControlArray(
            self.body, self.joint_indices, self.client.POSITION_CONTROL, targetPositions=q.tolist(),
            targetVelocities=qd.tolist(), forces=list(UR5_EFFORT), positionGains=[0.3] * 6, velocityGains=[1.0] * 6,
        )

    def reset_tcp(self, position, quaternion=None, tol: float = 1e-3, rounds: int = 30) -> bool:
        """Teleport the arm so its TCP is at `position` (m, world) and, if given, `quaternion` (xyzw),
        by PyBullet IK repeated from its own answer. Returns whether the position is within `tol` m."""
        target = np.asarray(position, dtype=float)
        for _ in range(rounds):
            kwargs = {} if quaternion is None else {"targetOrientation": list(quaternion)}
            q = self.client.calculateInverseKinematics(self.body, self.tcp_link, target.tolist(),
                                                       maxNumIterations=100, residualThreshold=1e-5, **kwargs)
            self.reset_q(np.array(q[:6]))
            if np.linalg.norm(self.tcp_pose()[0] - target) < tol:
                return True
        return False

    # --- frames ----------------------------------------------------------------------------------
    def link_pose(self, link: int) -> tuple[np.ndarray, np.ndarray]:
        """World position (3,) and quaternion xyzw (4,) of a link's URDF frame."""
        state = self._get_link_state(self.body, link, computeForwardKinematics=True)
        return np.array(state[4]), np.array(state[5])

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The tool centre point: the spoon head frame on the slave, the handle tip on the master."""
        return self.link_pose(self.tcp_link)

    def tcp_velocity(self) -> np.ndarray:
        """The TCP's linear (m/s) and angular (rad/s) velocity, world frame, (6,)."""
        return self.tcp_state()[1]

    def tcp_state(self) -> tuple[np.ndarray, np.ndarray]:
        """`tcp_matrix()` and `tcp_velocity()` from one query of the link (an operator's view, every physics step)."""
        state = self._get_link_state(self.body, self.tcp_link, computeLinkVelocity=1, computeForwardKinematics=True)
        return self._matrix(state[4], state[5]), np.array(state[6] + state[7])

    def _matrix(self, position, quaternion) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = np.array(self._matrix_from_quaternion(quaternion)).reshape(3, 3)
        T[:3, 3] = position
        return T

    def tcp_jacobian(self, q: np.ndarray) -> np.ndarray:
        """The TCP's geometric Jacobian (6,6) at joint angles q (rad): rows linear (m/rad), then angular."""
        zeros = [0.0] * self.NUM_JOINTS
        lin, ang = self.client.calculateJacobian(self.body, self.tcp_link, [0, 0, 0], np.asarray(q).tolist(),
                                                 zeros, zeros)
        return np.vstack([np.array(lin), np.array(ang)])

    def apply_tcp_wrench(self, wrench: np.ndarray) -> None:
        """Push the TCP with a world-frame wrench (N, N m) for the next physics step only."""
        c = self.client
        tcp_pos, _ = self.tcp_pose()
        c.applyExternalForce(self.body, self.tcp_link, wrench[:3].tolist(), tcp_pos.tolist(), c.WORLD_FRAME)
        c.applyExternalTorque(self.body, self.tcp_link, wrench[3:].tolist(), c.WORLD_FRAME)

    def tool_aabb(self) -> tuple[np.ndarray, np.ndarray]:
        """World axis-aligned bounding box of the tool (the spoon or handle): lower and upper corners (3,), m."""
        lower, upper = self.client.getAABB(self.body, self.tool_link)
        return np.array(lower), np.array(upper)

    def spoon_boxes(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """The spoon as two oriented boxes, each (centre (3,), rotation (3, 3), half extents (3,)), world
        frame, m: its handle and the hull of its cup (asset_builder's pieces). Tighter than `tool_aabb`,
        whose box grows to the handle's whole length and more when the spoon tilts."""
        boxes = []
        for link, centre, half in (
                (self.tool_link, (0.0, 0.0, SPOON_HANDLE_LENGTH / 2),
                 (SPOON_HANDLE_SECTION[0] / 2, SPOON_HANDLE_SECTION[1] / 2, SPOON_HANDLE_LENGTH / 2)),
                (self.tcp_link, (0.0, 0.0, (SPOON_CUP_DEPTH - SPOON_WALL) / 2),
                 (SPOON_CUP_HALF_LENGTH + SPOON_WALL, SPOON_CUP_HALF_WIDTH + SPOON_WALL,
                  (SPOON_CUP_DEPTH + SPOON_WALL) / 2))):
            position, quaternion = self.link_pose(link)
            R = np.array(self.client.getMatrixFromQuaternion(quaternion)).reshape(3, 3)
            boxes.append((position + R @ np.array(centre), R, np.array(half)))
        return boxes

    def spoon_visible_share(self, eye) -> float:
        """The share of the spoon's sample points (its handle's middle and outer part, its cup's centre) that a
        camera at ``eye`` (world, m) sees: a ray from the eye to the point meets the spoon first, or nothing (it
        enters the hollow cup). Meant for a world holding this arm alone (`workbench.perception.spoon`'s), where
        what hides the spoon is the arm's own links: the wrist above a spoon that hangs down. The handle's inner
        part is left out: the wrist's collision hull, wider than its picture, overhangs it where a crop shows it."""
        (handle, R, half), (cup, _, _) = self.spoon_boxes()
        axis = R[:, 2] * half[2]  # the handle's +z runs from the wrist to the cup
        points = [handle, handle + 0.6 * axis, cup]
        spoon_links = {self.tool_link, self.tcp_link}
        hits = self.client.rayTestBatch([list(eye)] * len(points), [p.tolist() for p in points])
        return float(np.mean([hit[0] != self.body or hit[1] in spoon_links for hit in hits]))

    def _base_to_flange(self, q: np.ndarray) -> np.ndarray:
        T = dh_forward_kinematics(np.asarray(q, dtype=float))
        T[:3, 3] += self.base_position  # the base faces the world's axes; the DH zero pose points along -x
        return T

    def tcp_matrix_at(self, q: np.ndarray) -> np.ndarray:
        """The TCP's world pose (4x4) at joint angles q (rad, (6,)), by forward kinematics: the world is not
        touched (what a joint target means for the spoon, before the arm gets there)."""
        return self._base_to_flange(q) @ self._flange_to_tcp

    def tcp_matrix(self) -> np.ndarray:
        return self._matrix(*self.tcp_pose())

    # --- force-torque sensor -----------------------------------------------------------------------
    def raw_ft(self) -> np.ndarray:
        """PyBullet's joint reaction at `ft_joint`: minus (external wrench + weight below), sensor frame."""
        if self.held_ft is not None:
            return self.held_ft.copy()
        return np.array(self.client.getJointState(self.body, self.ft_joint)[2])

    def ft_origin(self) -> np.ndarray:
        """The point (world, m) the sensor's torque is about: PyBullet reports a fixed joint's reaction
        torque about the child link's centre of mass (here 18.75 mm beyond the sensor link's frame), not
        about the link frame's origin. Fitted over random poses: residual 1e-5 N m about this point,
        against up to 0.06 N m of pose-dependent torque "bias" about the frame's origin."""
        state = self.client.getLinkState(self.body, self.ft_joint, computeForwardKinematics=True)
        return np.array(state[0])

    def _sensor_frame(self) -> tuple[np.ndarray, np.ndarray]:
        """The sensor's rotation (3, 3), sensor to world, and `ft_origin`, from one query of its link."""
        state = self._get_link_state(self.body, self.ft_joint, computeForwardKinematics=True)
        return np.array(self._matrix_from_quaternion(state[5])).reshape(3, 3), np.array(state[0])

    def payload_gravity_wrench(self) -> np.ndarray:
        """The weight of everything the sensor carries, as a wrench about `ft_origin`, sensor frame."""
        return self._payload_gravity(*self._sensor_frame())

    def _payload_gravity(self, R: np.ndarray, origin: np.ndarray) -> np.ndarray:
        states = self._get_link_states(self.body, self._ft_payload, computeForwardKinematics=True)
        # Every weight points down (0, 0, -g m), so the torque sum is (sum of m (p - origin)) x (0, 0, -g).
        moment = self._ft_masses @ (np.array([state[0] for state in states]) - origin)
        g = 9.81
        force = np.array([0.0, 0.0, -g * float(self._ft_masses.sum())])
        torque = np.array([-g * moment[1], g * moment[0], 0.0])
        return np.concatenate([R.T @ force, R.T @ torque])

    def read_ft(self) -> np.ndarray:
        """External wrench on the tool (Fx, Fy, Fz in N; Tx, Ty, Tz in N m about `ft_origin`), sensor frame.

        Gravity-compensated with the payload's known masses at the current orientation, and with
        PyBullet's sign undone, so pushing the tool along the sensor's +x reads +Fx. Unfiltered:
        it includes the payload's inertial forces while the arm accelerates.
        """
        return -self.raw_ft() - self.payload_gravity_wrench()

    def ft_world(self) -> np.ndarray:
        """`read_ft()`'s force and torque rotated into the world frame (6,)."""
        return self._ft_world(*self._sensor_frame())

    def _ft_world(self, R: np.ndarray, origin: np.ndarray) -> np.ndarray:
        w = -self.raw_ft() - self._payload_gravity(R, origin)
        return np.concatenate([R @ w[:3], R @ w[3:]])

    def wrench_at_tcp(self) -> np.ndarray:
        """`ft_world()` as a world-frame wrench about the TCP point (6,): the bilateral controller's reading of each
        arm, twice a physics step, so the sensor's link is queried once (the same numbers as `ft_world`,
        `ft_origin` and `tcp_pose` called one by one)."""
        R, origin = self._sensor_frame()
        w = self._ft_world(R, origin)
        tcp = self._get_link_state(self.body, self.tcp_link, computeForwardKinematics=True)[4]
        d, f = origin - np.array(tcp), w[:3]
        # d x f written out: np.cross's general code costs more than the rest of this for one pair of 3-vectors
        moment = np.array([d[1] * f[2] - d[2] * f[1], d[2] * f[0] - d[0] * f[2], d[0] * f[1] - d[1] * f[0]])
        return np.concatenate([f, w[3:] + moment])
