"""Position-force bilateral teleoperation between the master and slave UR5s.

Per physics step (240 Hz):
1. The operator's wrench (from a device) acts on the master's handle as an external force, at the
   master's TCP point (the same point, relative to the flange, as the slave's spoon head).
2. The master's wrist F/T sensor measures it (gravity-compensated): F_h.
3. Admittance on the master TCP:  M a + D v = F_h + k_f F_e, where F_e is the slave's filtered
   contact wrench (world frame, moved to the TCP point). The TCP twist v maps to joint velocities
   through the damped least-squares inverse of the master's Jacobian.
4. Safety: joint velocities capped at 180 deg/s, targets inside the joint limits, the TCP kept in a
   workspace box (velocity components leaving the box are removed), an e-stop that freezes both arms,
   and the protective stop (`workbench.sim.safety`): the slave's filtered contact force above
   `safety.force_limit` (150 N) holds both arms where the slave is, backs the spoon off along the
   contact force over `backoff_s` (the operator's input ignored meanwhile), then hands control back.
5. The master's admittance produces the reference joint trajectory; the master's servo and the
   slave's servo both track it (position control with velocity feed-forward), so in free motion the
   slave is where the master is, and in contact the slave is held back while the reflected force
   holds the master back too.

So when the spoon meets the bowl or the barley, F_e opposes the operator's push, the master slows or
stops in that direction, and the operator feels it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from learners.episodes.force import FORCE_CUTOFF_HZ, LowPass
from workbench.errors import UserError
from workbench.sim.safety import ForceGuard, SafetyConfig
from workbench.teleop.devices import ESTOP, DeviceCommand


@dataclass(frozen=True)
class BilateralConfig:
    """Gains and limits. Units: kg, N s/m, kg m^2, N m s/rad; seconds; metres."""

    mass: float = 1.5
    damping: float = 45.0  # 20 N of push -> 0.44 m/s steady speed
    # Above the handle's own inertia about the TCP, which the wrist F/T reads as a reaction whenever the arm
    # accelerates: at 0.02 kg m^2 that reading fed back into the admittance and grew into a two-step
    # limit cycle (joints flipping +-0.55 rad/s every step, the F/T swinging +-20 N), whose one-sided
    # average turned the idle spoon 18 deg and moved it 18 mm in 10 s, and whose ripple through the
    # slave's 5 Hz filter showed as ~1 N "reflected" in free air. At 0.05 it is stable (0.03-0.1 measured).
    # (The other half of the drift was the F/T's torque taken about the wrong point: `UR5Arm.ft_origin`.)
    inertia: float = 0.05
    angular_damping: float = 0.6  # 0.6 N m -> 1 rad/s
    force_reflection: float = 1.0  # k_f
    # Contact damping: D grows with the reflected force, D (1 + |F_e| / contact_force_scale). A hand
    # stiffens on contact; without it a stiff bowl and a light admittance bounce.
    contact_force_scale: float = 1.0  # N
    # ... and relaxes over this time constant when the contact ends, so a push that built up against
    # the contact does not fling the arm away the moment it comes free.
    contact_release_s: float = 0.3
    ft_cutoff_hz: float = FORCE_CUTOFF_HZ  # low-pass on the slave F/T: at 15 Hz the stiff spoon-bowl contact chattered
    # Deadband on the admittance's input (operator + reflected wrench): smaller pushes do not move the
    # master, so sensor noise and a resting hand are not integrated into a drift. Soft: a push just above
    # it moves as if it were that much smaller (no jump).
    deadband_force: float = 0.2  # N
    deadband_torque: float = 0.01  # N m
    dls_lambda: float = 0.02  # damped least squares regulariser
    max_joint_velocity: float = np.pi  # 180 deg/s
    workspace_min: tuple[float, float, float] = (0.15, -0.45, 0.005)  # slave base frame, TCP
    workspace_max: tuple[float, float, float] = (0.80, 0.45, 0.60)
    safety: SafetyConfig = SafetyConfig()  # the protective stop (force limit, N)

    def __post_init__(self):
        for name in ("mass", "damping", "inertia", "angular_damping", "ft_cutoff_hz"):
            if getattr(self, name) <= 0:
                raise UserError(f"BilateralConfig.{name} must be positive (got {getattr(self, name)})")
        if self.deadband_force < 0 or self.deadband_torque < 0:
            raise UserError(f"BilateralConfig deadbands must be >= 0 (got {self.deadband_force} N, "
                            f"{self.deadband_torque} N m)")
        if not 0 <= self.force_reflection <= 2:
            raise UserError(f"force_reflection {self.force_reflection} is outside [0, 2]: 1 reflects the full force")


def deadband(wrench: np.ndarray, force: float, torque: float) -> np.ndarray:
    """Shrink the force and the torque of a (6,) wrench by `force` N and `torque` N m (zero below them)."""
    out = np.array(wrench, dtype=float)
    for sl, band in ((slice(0, 3), force), (slice(3, 6), torque)):
        norm = np.linalg.norm(out[sl])
        out[sl] *= max(0.0, 1.0 - band / norm) if norm > 0 else 0.0
    return out


class BilateralController:
    """Couples `cell.master` and `cell.slave`. Call `step(command)` once per physics step."""

    def __init__(self, cell, config: BilateralConfig = BilateralConfig()):
        self.cell = cell
        self.config = config
        self.dt = cell.config.physics.time_step
        self.master, self.slave = cell.master, cell.slave
        self.master_offset = self.master.base_position - self.slave.base_position
        self.twist = np.zeros(6)  # master TCP twist (v, w), world frame
        self.q_cmd = self.master.get_q()
        self._contact = LowPass(config.ft_cutoff_hz, size=6)  # the slave's contact wrench, what is reflected
        self.estopped = False
        self.last_qd_cmd = np.zeros(6)
        self._stiffen = 1.0
        self.guard = ForceGuard(self.slave, self.dt, config.safety)
        self._backoff: list[np.ndarray] = []  # reference joint angles still to go in a back-off
        self._t = 0.0
        # A world that has not been stepped yet has no F/T reading (PyBullet reports zeros), and the gravity
        # compensation would turn that into the handle's weight as a push (3.4 N up on the first tick).
        self._master_sensed = bool(np.any(self.master.raw_ft()))
        self.slave.reset_q(self.q_cmd)

    @property
    def protective_stopped(self) -> bool:
        """True while a protective stop holds or backs the arms off."""
        return bool(self._backoff)

    def _protective_stop(self) -> None:
        """Hold both arms where the slave is, and plan the back-off along the contact force."""
        self.guard.record_stop(self._t)
        self.twist[:] = 0.0
        self._stiffen = 1.0
        hold = self.slave.get_q()  # the reference ran ahead into the contact: stop where the spoon is
        target = self.guard.backoff_target(hold)
        n = max(1, int(round(self.guard.config.backoff_s / self.dt)))
        self._backoff = [hold] * 2 + [hold + (k + 1) / n * (target - hold) for k in range(n)]

    # --- sensing -------------------------------------------------------------------------------------
    def _wrench_at_tcp(self, arm) -> np.ndarray:
        """The arm's F/T reading as a world-frame wrench about its TCP point."""
        return arm.wrench_at_tcp()

    def slave_wrench(self) -> np.ndarray:
        """Unfiltered slave contact wrench at the spoon head, world frame (N, N m)."""
        return self._wrench_at_tcp(self.slave)

    @property
    def reflected_wrench(self) -> np.ndarray:
        """What the master renders: k_f times the filtered slave wrench (N, N m, world frame)."""
        return self.config.force_reflection * self._contact.value

    # --- control -------------------------------------------------------------------------------------
    def _apply_operator(self, wrench: np.ndarray) -> None:
        self.master.apply_tcp_wrench(wrench)

    def _jacobian(self, q: np.ndarray) -> np.ndarray:
        return self.master.tcp_jacobian(q)

    def _workspace_clip(self, v: np.ndarray) -> np.ndarray:
        pos = self.master.tcp_pose()[0] - self.master.base_position
        lo, hi = np.array(self.config.workspace_min), np.array(self.config.workspace_max)
        v = v.copy()
        v[:3][(pos <= lo) & (v[:3] < 0)] = 0.0
        v[:3][(pos >= hi) & (v[:3] > 0)] = 0.0
        return v

    def step(self, command: DeviceCommand) -> None:
        """Apply the operator's command for one physics step and set both arms' targets.

        Call before `cell.step()`: the external force lasts one simulation step.
        """
        cfg = self.config
        fe = self.slave_wrench()
        self._contact.update(fe, self.dt)
        self._t += self.dt
        if self.guard.update(fe[:3]) and not self._backoff:
            self._protective_stop()
        if self._backoff:  # held or backing off: the operator's input waits
            q_next = self._backoff.pop(0)
            self.last_qd_cmd = (q_next - self.q_cmd) / self.dt if len(self._backoff) else np.zeros(6)
            self.q_cmd = q_next
            self.master.command(q_next, self.last_qd_cmd)
            self.slave.command(q_next, self.last_qd_cmd)
            return
        if ESTOP in command.buttons:
            self.estopped = True
            self.twist[:] = 0.0
            self.master.command(self.q_cmd, np.zeros(6))
            self.slave.command(self.q_cmd, np.zeros(6))
            return
        self.estopped = False
        self._apply_operator(command.wrench)
        fh = self._wrench_at_tcp(self.master) if self._master_sensed else np.zeros(6)
        self._master_sensed = True
        total = deadband(fh + self.reflected_wrench, cfg.deadband_force, cfg.deadband_torque)
        stiffen = 1.0 + np.linalg.norm(self.reflected_wrench[:3]) / cfg.contact_force_scale
        if stiffen < self._stiffen:
            stiffen = self._stiffen + (stiffen - self._stiffen) * min(1.0, self.dt / cfg.contact_release_s)
        self._stiffen = stiffen
        # Admittance: semi-implicit Euler on M a + D v = F (translation and rotation separately).
        for sl, mass, damping in ((slice(0, 3), cfg.mass, cfg.damping * stiffen),
                                  (slice(3, 6), cfg.inertia, cfg.angular_damping * stiffen)):
            self.twist[sl] = (self.twist[sl] + self.dt / mass * total[sl]) / (1.0 + self.dt * damping / mass)
        self.twist = self._workspace_clip(self.twist)
        J = self._jacobian(self.q_cmd)
        qd = J.T @ np.linalg.solve(J @ J.T + cfg.dls_lambda**2 * np.eye(6), self.twist)
        peak = np.abs(qd).max()
        if peak > cfg.max_joint_velocity:  # scale, keeping the direction of motion
            qd *= cfg.max_joint_velocity / peak
            self.twist = J @ qd
        q_next = np.clip(self.q_cmd + qd * self.dt, self.master.LOWER, self.master.UPPER)
        self.last_qd_cmd = (q_next - self.q_cmd) / self.dt
        self.q_cmd = q_next
        # Both servos track the admittance's reference. Feeding the slave the master's measured joints
        # instead stacks the two servos' lags: 3.3 mm worst free-motion error in a scripted approach
        # (6.8 mm with one step of prediction), against 0.6 mm with the shared reference.
        self.master.command(q_next, self.last_qd_cmd)
        self.slave.command(q_next, self.last_qd_cmd)

    # --- figures -------------------------------------------------------------------------------------
    def tracking_error(self) -> tuple[float, float]:
        """Master-slave TCP error relative to their bases: (metres, degrees)."""
        Tm, Ts = self.master.tcp_matrix(), self.slave.tcp_matrix()
        dp = np.linalg.norm(Tm[:3, 3] - self.master_offset - Ts[:3, 3])
        R = Tm[:3, :3].T @ Ts[:3, :3]
        angle = np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0)))
        return float(dp), float(angle)
