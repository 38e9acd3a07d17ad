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
@dataclass(frozen=True)
class KeyMap:
    """Keys -> wrench axes (+1 / -1). Translation in the slave's base frame as seen from the operator."""

    axes: dict[str, tuple[int, int]] = field(default_factory=lambda: {
        "w": (0, +1), "s": (0, -1),  # forward / back (+x / -x)
        "a": (1, +1), "d": (1, -1),  # left / right (+y / -y)
        "q": (2, +1), "e": (2, -1),  # up / down
        "j": (3, +1), "l": (3, -1),  # roll
        "i": (4, +1), "k": (4, -1),  # pitch (tilt the spoon)
        "u": (5, +1), "o": (5, -1),  # yaw
    })
    buttons: dict[str, str] = field(default_factory=lambda: {" ": ESTOP, "\r": DONE, "x": DONE})

    def describe(self) -> str:
        names = ["+x", "-x", "+y", "-y", "up", "down", "+roll", "-roll", "+pitch", "-pitch", "+yaw", "-yaw"]
        keys = list(self.axes)
        lines = [f"  {k.upper()}: {n}" for k, n in zip(keys, names, strict=True)]
        lines += ["  SPACE: emergency stop (hold)", "  ENTER or X: finish the demonstration"]
        return "Key map (hold keys in the PyBullet window):\n" + "\n".join(lines)


class KeyboardDevice(Device):
    """PyBullet GUI key events -> operator wrench.

    Args:
        client: the GUI BulletClient (its `getKeyboardEvents`), or
        event_source: any callable returning PyBullet-style `{keycode: state}` dicts (tests inject).
        force: newtons applied per held translation key; torque: N m per held rotation key.
    """

    name = "keyboard"

    def __init__(self, client=None, event_source=None, keymap: KeyMap = KeyMap(), force: float = 15.0,
                 torque: float = 0.8):
        if event_source is None:
            if client is None:
                raise UserError("the keyboard needs a GUI client (a cell built with gui=True) or an event_source")
            event_source = client.getKeyboardEvents
        if force <= 0 or torque <= 0:
            raise UserError(f"keyboard sensitivities must be positive (got force={force}, torque={torque})")
        self.events = event_source
        self.keymap = keymap
        self.scale = np.array([force] * 3 + [torque] * 3)
        self._held: set[str] = set()

    def start(self) -> None:
        print(self.keymap.describe(), flush=True)

    def read(self, view: OperatorView) -> DeviceCommand:
        for code, state in self.events().items():
            key = chr(code) if 0 <= code < 256 else ""
            if state & 1 or state & 2:  # KEY_IS_DOWN / KEY_WAS_TRIGGERED
                self._held.add(key)
            if state & 4:  # KEY_WAS_RELEASED
                self._held.discard(key)
        wrench = np.zeros(6)
        for key in self._held:
            if key in self.keymap.axes:
                axis, sign = self.keymap.axes[key]
                wrench[axis] += sign
        buttons = frozenset(self.keymap.buttons[k] for k in self._held if k in self.keymap.buttons)
        return DeviceCommand(wrench * self.scale, buttons)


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
