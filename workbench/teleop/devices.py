"""Master input devices behind one small interface (in the spirit of robosuite's and LeRobot's).

A device turns what the operator does into a `DeviceCommand`: a 6-DoF wrench the operator applies
to the master's handle (forces in N, torques in N m, world frame) and a set of pressed buttons.
It receives the reflected force back through `feedback()`, as LeRobot's `send_feedback` does.

Devices: `KeyboardDevice` (PyBullet GUI keys), `SpaceMouseDevice` (workbench/teleop/spacemouse.py),
`ScriptedOperator` (workbench/teleop/scripted.py) and `ReplayDevice` (a recorded device log).
"""

from __future__ import annotations

import hashlib
import json
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from workbench.errors import MissingFileError, UserError

# Buttons every device may report.
ESTOP = "estop"  # freeze both arms until released
DONE = "done"  # the operator says the demonstration is over


@dataclass(frozen=True)
class DeviceCommand:
    """What the operator does in one control tick.

    Attributes:
        wrench: (6,) force (N) and torque (N m) applied to the master's handle, world frame.
        buttons: names of the buttons held or pressed this tick.
    """

    wrench: np.ndarray
    buttons: frozenset[str] = frozenset()

    @staticmethod
    def idle() -> DeviceCommand:
        return DeviceCommand(np.zeros(6))


@dataclass(frozen=True)
class OperatorView:
    """What an operator can perceive at a tick: time, the slave's spoon pose, the reflected force.

    Attributes:
        t: seconds since the start of the demonstration.
        tcp_pose: (4,4) slave spoon-head pose in the slave's base frame (what the operator watches).
        tcp_velocity: (6,) its linear (m/s) and angular (rad/s) velocity.
        reflected_wrench: (6,) force fed back to the master (N, N m), world frame.
        bowl_xy: the bowl's centre, slave base frame (a person sees where the bowl is).
    """

    t: float
    tcp_pose: np.ndarray
    tcp_velocity: np.ndarray
    reflected_wrench: np.ndarray
    bowl_xy: tuple[float, float]


class Device(ABC):
    """A master input device. `read` is called once per control tick."""

    name: str = "device"

    def start(self) -> None:  # noqa: B027 - optional hook
        """Open the device; print instructions for people."""

    @abstractmethod
    def read(self, view: OperatorView) -> DeviceCommand:
        """The operator's command for this tick."""

    def feedback(self, reflected_wrench: np.ndarray) -> None:  # noqa: B027 - optional hook
        """The reflected force (N, N m, world frame) the master renders this tick."""

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release the device."""


# --- keyboard ----------------------------------------------------------------------------------------
# PyBullet's key codes (pybullet.B3G_*; tests check them against the module): letters and digits come as
# their ASCII codes, Enter as B3G_RETURN, not "\r".
B3G_LEFT_ARROW, B3G_RIGHT_ARROW, B3G_UP_ARROW, B3G_DOWN_ARROW = 65295, 65296, 65297, 65298
B3G_SHIFT, B3G_RETURN = 65306, 65309
KEY_IS_DOWN, KEY_WAS_TRIGGERED, KEY_WAS_RELEASED = 1, 2, 4
SPECIAL_KEYS = {B3G_RETURN: "enter", 13: "enter", 10: "enter", 32: "space", B3G_LEFT_ARROW: "left",
                B3G_RIGHT_ARROW: "right", B3G_UP_ARROW: "up", B3G_DOWN_ARROW: "down", B3G_SHIFT: "shift"}


def key_name(code: int) -> str:
    """PyBullet key code -> the name the key map uses ("w", "enter", "left", ...); "" for unmapped codes."""
    if code in SPECIAL_KEYS:
        return SPECIAL_KEYS[code]
    return chr(code).lower() if 33 <= code < 127 else ""


# Motion directions: translations are relative to the screen (forward = into the screen, projected on the
# table), rotations about the same frame's axes: roll about forward, pitch about left, yaw about up.
FORWARD, BACK, LEFT, RIGHT, UP, DOWN = "forward", "back", "left", "right", "up", "down"
ROTATIONS = ("+roll", "-roll", "+pitch", "-pitch", "+yaw", "-yaw")


@dataclass(frozen=True)
class KeyMap:
    """Keys -> motions and buttons. Translation keys move the spoon relative to the current view: W (or UP)
    away from the viewer, A (or LEFT) to the screen's left, Q up. In the operator's default view (behind
    the slave, looking along +x) that is +x, +y and +z of the slave's base frame."""

    motions: dict[str, str] = field(default_factory=lambda: {
        "w": FORWARD, "up": FORWARD, "s": BACK, "down": BACK,
        "a": LEFT, "left": LEFT, "d": RIGHT, "right": RIGHT,
        "q": UP, "e": DOWN,
        "j": "+roll", "l": "-roll",  # about the view's forward axis
        "i": "+pitch", "k": "-pitch",  # tilt the spoon: I tilts the cup away, K toward you
        "u": "+yaw", "o": "-yaw",
    })
    buttons: dict[str, str] = field(default_factory=lambda: {"space": ESTOP, "enter": DONE, "x": DONE})
    boost_key: str = "shift"  # held: translation force x `boost`
    boost: float = 3.0

    def describe_lines(self) -> list[str]:
        """The key map as short lines (the terminal and the window both show them)."""
        return ["W/S or UP/DOWN: away / toward you    A/D or LEFT/RIGHT: left / right",
                f"Q/E: up / down    SHIFT: push harder (x{self.boost:g})",
                "I/K: tilt the cup away / toward you    J/L: roll    U/O: yaw",
                "1/2/3: view behind / above / beside    V: next view    C: Kinect inset",
                "SPACE: emergency stop (hold)    ENTER or X: finish"]

    def describe(self) -> str:
        return "Key map (keys act in the PyBullet window, relative to its view):\n" + "\n".join(
            "  " + line for line in self.describe_lines())


def _default_view_axes() -> tuple[np.ndarray, np.ndarray]:
    return np.array([1.0, 0.0, 0.0]), np.array([0.0, -1.0, 0.0])  # behind the slave, looking along +x


class KeyboardDevice(Device):
    """PyBullet GUI key events -> operator wrench.

    A held translation key pushes the handle along the view's axis with `force` newtons; while no rotation
    key is held the keyboard holds the spoon's orientation as a hand on the handle would (a bounded
    spring toward the orientation it had when the last rotation key was released), so translation does
    not turn the spoon.

    Args:
        client: the GUI BulletClient (its `getKeyboardEvents`), or
        event_source: any callable returning PyBullet-style `{keycode: state}` dicts (tests inject).
        force: newtons per held translation key, `FORCE_RANGE` (0.5-15 N); the free speed is force / damping:
            4 N (the default) -> 8.9 cm/s, 12 N (SHIFT) -> 27 cm/s;
        torque: N m per held rotation key.
        view_axes: callable -> (forward, right) unit vectors in the world (the window's camera); default:
            the operator's view along +x.
    """

    name = "keyboard"
    # N: translation keys turn the spoon < 2 deg over this range (a 1 s hold from the ready pose: 0.00 deg
    # at 0.5 N, 0.22 at 4 N, 0.72 at 15 N; 3.9 deg at 20 N and 56 at 30 N, where a second's hold reaches
    # the workspace's edge).
    # SHIFT's boost is capped at its top.
    FORCE_RANGE = (0.5, 15.0)

    def __init__(self, client=None, event_source=None, keymap: KeyMap = KeyMap(), force: float = 4.0,
                 torque: float = 0.6, view_axes=None, hold: OrientationHold | None = None, announce: bool = True):
        if event_source is None:
            if client is None:
                raise UserError("the keyboard needs a GUI client (a cell built with gui=True) or an event_source")
            event_source = client.getKeyboardEvents
        if force <= 0 or torque <= 0:
            raise UserError(f"keyboard sensitivities must be positive (got force={force}, torque={torque})")
        lo, hi = self.FORCE_RANGE
        if not lo <= force <= hi:
            raise UserError(f"keyboard force {force:g} N is outside {lo:g}-{hi:g} N: above {hi:g} N a held key "
                            "reaches the workspace's edge within a second and the spoon starts to turn")
        self.events = event_source
        self.keymap = keymap
        self.force, self.torque = force, torque
        self.view_axes = view_axes or _default_view_axes
        self.hold = hold or OrientationHold()
        self.announce = announce
        self._held: set[str] = set()

    def start(self) -> None:
        if self.announce:  # `workbench teleop` prints the map itself, before the window takes its ~20 s to open
            print(self.keymap.describe(), flush=True)

    def pressed(self) -> set[str]:
        """Key names held now (a key pressed and released between two reads counts for one read, also when
        PyBullet reports only its release)."""
        tapped = set()
        for code, state in self.events().items():
            key = key_name(code)
            if not key:
                continue
            seen_down = key in self._held
            if state & (KEY_IS_DOWN | KEY_WAS_TRIGGERED):
                self._held.add(key)
            if state & KEY_WAS_RELEASED:
                self._held.discard(key)
                # A press and its release between two polls: PyBullet may report only the release.
                if state & KEY_WAS_TRIGGERED or not seen_down:
                    tapped.add(key)
        return self._held | tapped

    def motion_wrench(self, keys: set[str]) -> tuple[np.ndarray, bool]:
        """The wrench the held keys ask for (world frame) and whether any rotation key is held."""
        forward, right = (np.asarray(v, dtype=float) for v in self.view_axes())
        up = np.array([0.0, 0.0, 1.0])
        left = -right
        directions = {FORWARD: forward, BACK: -forward, LEFT: left, RIGHT: right, UP: up, DOWN: -up}
        axes = {"roll": forward, "pitch": left, "yaw": up}
        force, torque = np.zeros(3), np.zeros(3)
        motions = {self.keymap.motions[k] for k in keys if k in self.keymap.motions}
        for motion in motions:
            if motion in directions:
                force += directions[motion]
            else:
                torque += (1.0 if motion[0] == "+" else -1.0) * axes[motion[1:]]
        newtons = min(self.force * self.keymap.boost, self.FORCE_RANGE[1]) if self.keymap.boost_key in keys \
            else self.force
        return np.concatenate([force * newtons, torque * self.torque]), bool(torque.any())

    def read(self, view: OperatorView | None) -> DeviceCommand:
        keys = self.pressed()
        wrench, rotating = self.motion_wrench(keys)
        if view is not None:
            wrench[3:] += self.hold.torque(view, active=not rotating)
        buttons = frozenset(self.keymap.buttons[k] for k in keys if k in self.keymap.buttons)
        return DeviceCommand(wrench, buttons)


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """Axis-angle vector (rad) of a rotation matrix."""
    cos = np.clip((np.trace(R) - 1) / 2, -1.0, 1.0)
    angle = np.arccos(cos)
    if angle < 1e-9:
        return np.zeros(3)
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / (2 * np.sin(angle))
    return axis * angle


@dataclass(frozen=True)
class HandGains:
    """An operator's arm on the handle: a bounded spring-damper toward a target pose (N/m, N s/m, N;
    N m/rad, N m s/rad, N m). The defaults are the scripted demonstrator's, so a model that takes its
    place pushes as the demonstrations were pushed."""

    stiffness: float = 700.0
    damping: float = 15.0
    max_force: float = 20.0
    rot_stiffness: float = 5.0
    rot_damping: float = 0.15
    max_torque: float = 1.5


DEMONSTRATOR_HAND = HandGains()  # the scripted demonstrator's hand, and the default of a hand in its place


def _bounded(vector: np.ndarray, limit: float) -> np.ndarray:
    norm = np.linalg.norm(vector)
    return vector * (limit / norm) if norm > limit else vector


def hand_wrench(view: OperatorView, target: np.ndarray, R_target: np.ndarray, gains: HandGains = DEMONSTRATOR_HAND,
                feedforward: np.ndarray | None = None) -> np.ndarray:
    """The wrench (6,) an operator's hand puts on the handle to bring the spoon (`view.tcp_pose`) to `target`
    (3,) m with orientation `R_target` (3,3): spring on the error, damping on the spoon's velocity, plus
    `feedforward` (6,) (the push that keeps a moving target's pace), force and torque each bounded."""
    ff = np.zeros(6) if feedforward is None else np.asarray(feedforward, dtype=float)
    force = gains.stiffness * (target - view.tcp_pose[:3, 3]) - gains.damping * view.tcp_velocity[:3] + ff[:3]
    err = rotation_vector(R_target @ view.tcp_pose[:3, :3].T)
    torque = gains.rot_stiffness * err - gains.rot_damping * view.tcp_velocity[3:] + ff[3:]
    return np.concatenate([_bounded(force, gains.max_force), _bounded(torque, gains.max_torque)])


class OrientationHold:
    """A hand holding the handle's orientation: while `active`, a bounded spring-damper torque toward the
    spoon's orientation at the moment it became active (N m / rad, N m s / rad, N m)."""

    def __init__(self, stiffness: float = 20.0, damping: float = 0.3, max_torque: float = 1.5):
        self.stiffness, self.damping, self.max_torque = stiffness, damping, max_torque
        self.reference: np.ndarray | None = None

    def torque(self, view: OperatorView, active: bool = True) -> np.ndarray:
        R = view.tcp_pose[:3, :3]
        if not active:
            self.reference = None
            return np.zeros(3)
        if self.reference is None:
            self.reference = R.copy()
        torque = self.stiffness * rotation_vector(self.reference @ R.T) - self.damping * view.tcp_velocity[3:]
        norm = np.linalg.norm(torque)
        return torque * (self.max_torque / norm) if norm > self.max_torque else torque


# --- replay ------------------------------------------------------------------------------------------
class DeviceLog:
    """Records every command of a session, to replay it later (`--replay LOG.json`)."""

    def __init__(self, device_name: str):
        self.device_name = device_name
        self.wrenches: list[list[float]] = []
        self.buttons: list[list[str]] = []

    def append(self, command: DeviceCommand) -> None:
        self.wrenches.append([float(v) for v in command.wrench])  # full precision: replays exactly
        self.buttons.append(sorted(command.buttons))

    def save(self, path: Path) -> None:
        Path(path).write_text(json.dumps({"device": self.device_name, "wrenches": self.wrenches,
                                          "buttons": self.buttons}))


class ReplayDevice(Device):
    """Replays a `DeviceLog` tick by tick; after its end the operator lets go and presses DONE."""

    name = "replay"

    def __init__(self, path: Path):
        path = Path(path)
        if not path.is_file():
            raise MissingFileError(f"device log {path} does not exist: record one with DeviceLog "
                                    "(`workbench teleop` writes one on request)")
        try:
            data = json.loads(path.read_text())
            self.wrenches = np.asarray(data["wrenches"], dtype=float).reshape(-1, 6)
            self.buttons = [frozenset(b) for b in data["buttons"]]
        except (ValueError, KeyError, TypeError) as err:
            raise UserError(f"{path} is not a device log ({err}); logs are written by DeviceLog") from None
        self.tick = 0
        # The log's content (not its file name or formatting): the same commands give the same digest, so a
        # replayed log is recorded once (`workbench teleop --device replay` keys its episode by it).
        canonical = json.dumps({"wrenches": self.wrenches.tolist(), "buttons": [sorted(b) for b in self.buttons]})
        self.digest = hashlib.sha256(canonical.encode()).hexdigest()

    def read(self, view: OperatorView) -> DeviceCommand:
        if self.tick >= len(self.wrenches):
            return DeviceCommand(np.zeros(6), frozenset({DONE}))
        command = DeviceCommand(self.wrenches[self.tick].copy(), self.buttons[self.tick])
        self.tick += 1
        return command
