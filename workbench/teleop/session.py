"""One teleoperated demonstration: device -> bilateral controller -> physics, recorded at a fixed rate."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from learners.episodes.frames import FrameBuffer
from learners.episodes.spec import DEFAULT_RATE_HZ
from workbench.errors import UserError
from workbench.sim.outcome import ScoopOutcome, scoop_outcome
from workbench.teleop.bilateral import BilateralConfig, BilateralController
from workbench.teleop.devices import DONE, Device, DeviceLog, OperatorView


@dataclass
class Demonstration:
    """A recorded demonstration. Arrays follow docs/episode_format.md.

    Attributes:
        obs: rgb (T,130,130,3) uint8, depth (T,130,130) float32, joint_pos / master_joint_pos /
            ft (T,6) float32.
        actions: (T,6) next slave joint targets.
        outcome: the grain count after lift-and-hold.
        duration: simulated seconds of the demonstration.
        reflected: (T,6) the force fed back to the master at each frame (world frame).
        slave_force: (T,6) the slave's unfiltered contact wrench at each frame (world frame).
        tracking: (T,2) master-slave TCP error (m, deg) at each frame.
        estop_ticks: physics steps spent in emergency stop.
        safety: the protective stop's record (`ForceGuard.summary`): force_limit, peak_force (N),
            time_above_limit (s), protective_stops (t, force_n, force, tcp each).
    """

    obs: dict[str, np.ndarray]
    actions: np.ndarray
    outcome: ScoopOutcome
    duration: float
    reflected: np.ndarray
    slave_force: np.ndarray
    tracking: np.ndarray
    estop_ticks: int = 0
    notes: list[str] = field(default_factory=list)
    safety: dict = field(default_factory=dict)

    @property
    def num_frames(self) -> int:
        return len(self.actions)


def operator_view(cell, controller: BilateralController, t: float) -> OperatorView:
    arm = cell.slave
    pose, velocity = arm.tcp_state()
    return OperatorView(t=t, tcp_pose=pose, tcp_velocity=velocity,
                        reflected_wrench=controller.reflected_wrench, bowl_xy=cell.bowl_xy)


def record_demonstration(cell, device: Device, record_hz: float = DEFAULT_RATE_HZ, max_seconds: float = 30.0,
                         controller_config: BilateralConfig | None = None,
                         hooks: Sequence[Callable[[object, BilateralController, float], None]] = (),
                         device_log: DeviceLog | None = None) -> Demonstration:
    """Run one demonstration until the device presses DONE (or `max_seconds`), then score it.

    Args:
        cell: a settled ScoopCell.
        device: the operator's device (keyboard, SpaceMouse, scripted, replay).
        record_hz: frames per second recorded (default 10: ~120 frames for a 12 s scoop, as the paper).
        hooks: each is called after every physics step with (cell, controller, t): GUI overlays, video.
        device_log: if given, every command is appended to it (for replay).
    """
    if record_hz <= 0:
        raise UserError(f"record rate must be positive (got {record_hz} Hz)")
    dt = cell.config.physics.time_step
    steps_per_frame = max(1, int(round(1.0 / (record_hz * dt))))
    controller = BilateralController(cell, controller_config or BilateralConfig())
    frames = FrameBuffer(rate_hz=record_hz)  # scheduled here, every `steps_per_frame` physics steps
    reflected, slave_force, tracking = [], [], []
    estop_ticks = 0
    device.start()
    max_steps = int(max_seconds / dt)
    step = 0
    try:
        for step in range(max_steps):
            t = step * dt
            view = operator_view(cell, controller, t)
            command = device.read(view)
            if device_log is not None:
                device_log.append(command)
            if step % steps_per_frame == 0:
                rgb, depth = cell.camera.capture()
                frames.add(rgb, depth, cell.slave.get_q(), cell.master.get_q(), cell.slave.read_ft(), t=t)
                reflected.append(controller.reflected_wrench.copy())
                slave_force.append(controller.slave_wrench())
                tracking.append(controller.tracking_error())
            if DONE in command.buttons:
                break
            controller.step(command)
            device.feedback(controller.reflected_wrench)
            estop_ticks += int(controller.estopped)
            cell.step()
            for hook in hooks:
                hook(cell, controller, t)
    finally:
        device.close()
    duration = (step + 1) * dt
    if not len(frames):
        raise RuntimeError("the demonstration ended before its first frame: nothing was recorded")
    obs, actions = frames.to_episode()
    obs["reflected_force"] = np.array(reflected, dtype=np.float32)
    outcome = scoop_outcome(cell)
    notes = list(getattr(device, "log", []))
    return Demonstration(obs=obs, actions=actions, outcome=outcome, duration=duration,
                         reflected=np.array(reflected), slave_force=np.array(slave_force),
                         tracking=np.array(tracking), estop_ticks=estop_ticks, notes=notes,
                         safety=controller.guard.summary())
