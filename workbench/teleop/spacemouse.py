"""3Dconnexion SpaceMouse as the master's input: HID reports -> operator wrench.

Reading the device needs the optional extra (`pip install "scoop-workbench[spacemouse]"`, which
brings hidapi). Report parsing is pure Python and tested on recorded byte reports:

- report id 1: translation x, y, z as little-endian int16 (older devices: 7 bytes), or all six axes
  (newer wireless devices: 13 bytes, translation then rotation);
- report id 2: rotation roll, pitch, yaw as int16 (older devices);
- report id 3: buttons bit field (bit 0 left, bit 1 right).

Axis values span about +/-350 and are scaled to [-1, 1] (as robosuite does). The device's axes are
mapped relative to the window's view: device +y (push away) moves the spoon away from the viewer (+x in
the operator's default frame), device +x to the screen's right (-y), device +z (lift) up.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass

import numpy as np

from workbench.errors import UserError
from workbench.teleop.devices import DONE, ESTOP, Device, DeviceCommand, KeyboardDevice, OperatorView, OrientationHold

AXIS_SCALE = 350.0
VENDOR_IDS = (0x256F, 0x046D)  # 3Dconnexion, Logitech (older SpaceMouse models)
INSTALL_HINT = 'install the SpaceMouse extra: pip install "scoop-workbench[spacemouse]"'
PERMISSION_HINT = ("on Linux, give your user access to the device: a udev rule such as "
                   'KERNEL=="hidraw*", ATTRS{idVendor}=="256f", MODE="0666" in '
                   "/etc/udev/rules.d/99-spacemouse.rules, then replug it")


def _int16(lo: int, hi: int) -> int:
    value = lo | (hi << 8)
    return value - 65536 if value >= 32768 else value


def _axes(data: bytes, start: int) -> np.ndarray:
    raw = [_int16(data[start + 2 * k], data[start + 2 * k + 1]) for k in range(3)]
    return np.clip(np.array(raw, dtype=float) / AXIS_SCALE, -1.0, 1.0)


@dataclass
class SpaceMouseState:
    """The device state assembled from reports: translation, rotation (each in [-1, 1]^3), buttons."""

    translation: np.ndarray
    rotation: np.ndarray
    left: bool = False
    right: bool = False

    @staticmethod
    def zero() -> SpaceMouseState:
        return SpaceMouseState(np.zeros(3), np.zeros(3))


def parse_report(report: bytes | list[int], state: SpaceMouseState) -> SpaceMouseState:
    """Update `state` with one HID report; unknown report ids are ignored. Raises on malformed reports."""
    data = bytes(report)
    if not data:
        raise ValueError("empty SpaceMouse report")
    kind = data[0]
    if kind == 1:
        if len(data) < 7:
            raise ValueError(f"SpaceMouse translation report too short: {len(data)} bytes, need 7")
        state.translation = _axes(data, 1)
        if len(data) >= 13:
            state.rotation = _axes(data, 7)
    elif kind == 2:
        if len(data) < 7:
            raise ValueError(f"SpaceMouse rotation report too short: {len(data)} bytes, need 7")
        state.rotation = _axes(data, 1)
    elif kind == 3:
        if len(data) < 2:
            raise ValueError("SpaceMouse button report too short: 1 byte, need 2")
        state.left, state.right = bool(data[1] & 1), bool(data[1] & 2)
    return state


def state_to_command(state: SpaceMouseState, force: float, torque: float, view_axes=None) -> DeviceCommand:
    """Device axes -> wrench in the cell frame; left button = emergency stop, right = done.

    `view_axes` (forward, right on the table, as `TeleopWindow.view_axes`) makes the cap's push-away move
    the spoon away from the viewer; without it push-away is +x (the operator's default view)."""
    tx, ty, tz = state.translation
    rx, ry, rz = state.rotation
    forward, right = ((np.array([1.0, 0.0, 0.0]), np.array([0.0, -1.0, 0.0])) if view_axes is None
                      else (np.asarray(v, dtype=float) for v in view_axes()))
    up = np.array([0.0, 0.0, 1.0])
    push = (ty * forward + tx * right) * force + tz * force * up
    twist = (ry * forward + rx * right) * torque + rz * torque * up
    wrench = np.concatenate([push, twist])
    buttons = frozenset(b for b, on in ((ESTOP, state.left), (DONE, state.right)) if on)
    return DeviceCommand(wrench, buttons)


def import_hid():
    """The hidapi module, or a UserError naming the extra to install (checked before a window opens)."""
    try:
        import hid  # hidapi
    except ImportError:
        raise UserError(f"the SpaceMouse needs the hidapi library: {INSTALL_HINT}") from None
    return hid


class SpaceMouseDevice(Device):
    """A real SpaceMouse through hidapi, hot-pluggable.

    Without hidapi it raises at once, naming the extra to install. Without a device (or when it is
    unplugged) it says so once, on the terminal and through `status()` in the window, commands no motion
    (the arms hold where they are) and looks for the device again every `retry_s` seconds. In the window
    SPACE (e-stop) and ENTER/X (finish) work as with the keyboard when `event_source` is given.

    Args:
        force: newtons at full deflection (`KeyboardDevice.FORCE_RANGE`); torque: N m at full twist.
        deadband: fraction of full deflection ignored (a resting hand).
        event_source: the window's key events (`TeleopWindow.keyboard_events`), for SPACE / ENTER / X.
        view_axes: the window's (forward, right), so the cap moves the spoon relative to the view.
        hid_module: the `hid` module (tests inject a fake one); clock: seconds (tests inject).
    """

    name = "spacemouse"

    def __init__(self, force: float = 10.0, torque: float = 0.6, deadband: float = 0.05, event_source=None,
                 view_axes=None, hid_module=None, retry_s: float = 1.0, clock=time.monotonic, log=print):
        hid_module = hid_module or import_hid()
        lo, hi = KeyboardDevice.FORCE_RANGE
        if not lo <= force <= hi:
            raise UserError(f"SpaceMouse force {force:g} N is outside {lo:g}-{hi:g} N (full deflection)")
        self._hid_module = hid_module
        self._hid = None
        self.force, self.torque, self.deadband = force, torque, deadband
        self.state = SpaceMouseState.zero()
        self.keys = KeyboardDevice(event_source=event_source) if event_source is not None else None
        self.view_axes = view_axes
        self.hold = OrientationHold()
        self.retry_s, self.clock, self.say = retry_s, clock, log
        self._last_try = -float("inf")
        self.message = ""
        self._open()

    @property
    def connected(self) -> bool:
        return self._hid is not None

    def _tell(self, message: str) -> None:
        if message != self.message:
            self.message = message
            if self.say is not None:
                self.say(message)

    def _open(self) -> None:
        self._last_try = self.clock()
        devices = [d for d in self._hid_module.enumerate() if d.get("vendor_id") in VENDOR_IDS]
        if not devices:
            self._tell("no SpaceMouse found: plug it in (vendor 256f or 046d); the arms hold still meanwhile. "
                       + PERMISSION_HINT)
            return
        device = self._hid_module.device()
        try:
            device.open_path(devices[0]["path"])
        except OSError as err:
            self._tell(f"cannot open the SpaceMouse ({err}): {PERMISSION_HINT}")
            return
        device.set_nonblocking(True)
        self._hid = device
        self.state = SpaceMouseState.zero()
        self._tell("SpaceMouse connected")

    def _lost(self, err: OSError) -> None:
        with contextlib.suppress(OSError):
            self._hid.close()
        self._hid = None
        self.state = SpaceMouseState.zero()
        self._tell(f"SpaceMouse unplugged ({err}): the arms hold still; plug it back in")

    def status(self) -> str:
        """One line for the window."""
        return "SpaceMouse: connected" if self.connected else "SpaceMouse: NOT CONNECTED (plug it in; arms holding)"

    def start(self) -> None:
        print("SpaceMouse: push/pull/lift the cap to move the spoon (relative to the view), twist/tilt to "
              "rotate it; left button or SPACE = emergency stop, right button or ENTER = finish.", flush=True)

    def _poll(self) -> None:
        if not self.connected and self.clock() - self._last_try >= self.retry_s:
            self._open()
        if not self.connected:
            return
        try:
            while True:
                report = self._hid.read(13)
                if not report:
                    break
                parse_report(report, self.state)
        except OSError as err:
            self._lost(err)

    def read(self, view: OperatorView | None) -> DeviceCommand:
        self._poll()
        state = SpaceMouseState(np.where(np.abs(self.state.translation) < self.deadband, 0.0, self.state.translation),
                                np.where(np.abs(self.state.rotation) < self.deadband, 0.0, self.state.rotation),
                                self.state.left, self.state.right)
        command = state_to_command(state, self.force, self.torque, self.view_axes)
        wrench, buttons = command.wrench, set(command.buttons)
        if view is not None:
            wrench[3:] += self.hold.torque(view, active=not state.rotation.any())
        if self.keys is not None:
            keys = self.keys.pressed()
            buttons |= {self.keys.keymap.buttons[k] for k in keys if k in self.keys.keymap.buttons}
        return DeviceCommand(wrench, frozenset(buttons))

    def close(self) -> None:
        if self._hid is not None:
            self._hid.close()
            self._hid = None
