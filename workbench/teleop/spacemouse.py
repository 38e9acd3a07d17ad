"""3Dconnexion SpaceMouse as the master's input: HID reports -> operator wrench.

Reading the device needs the optional extra (`pip install "scoop-workbench[spacemouse]"`, which
brings hidapi). Report parsing is pure Python and tested on recorded byte reports:

- report id 1: translation x, y, z as little-endian int16 (older devices: 7 bytes), or all six axes
  (newer wireless devices: 13 bytes, translation then rotation);
- report id 2: rotation roll, pitch, yaw as int16 (older devices);
- report id 3: buttons bit field (bit 0 left, bit 1 right).

Axis values span about +/-350 and are scaled to [-1, 1] (as robosuite does). The device's axes are
mapped to the cell's frame: device +y (push away) is +x (forward), device +x is -y, device +z (lift)
is up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.teleop.devices import DONE, ESTOP, Device, DeviceCommand, OperatorView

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


def state_to_command(state: SpaceMouseState, force: float, torque: float) -> DeviceCommand:
    """Device axes -> wrench in the cell frame; left button = emergency stop, right = done."""
    tx, ty, tz = state.translation
    rx, ry, rz = state.rotation
    wrench = np.array([ty * force, -tx * force, tz * force, ry * torque, -rx * torque, rz * torque])
    buttons = frozenset(b for b, on in ((ESTOP, state.left), (DONE, state.right)) if on)
    return DeviceCommand(wrench, buttons)


class SpaceMouseDevice(Device):
    """A real SpaceMouse through hidapi. Errors say which extra to install or which permission is missing."""

    name = "spacemouse"

    def __init__(self, force: float = 25.0, torque: float = 1.2, deadband: float = 0.05):
        try:
            import hid  # hidapi
        except ImportError:
            raise RuntimeError(f"the SpaceMouse needs the hidapi library: {INSTALL_HINT}") from None
        devices = [d for d in hid.enumerate() if d.get("vendor_id") in VENDOR_IDS]
        if not devices:
            raise RuntimeError("no SpaceMouse found: plug it in (vendor 256f or 046d); " + PERMISSION_HINT)
        self._hid = hid.device()
        try:
            self._hid.open_path(devices[0]["path"])
        except OSError as err:
            raise RuntimeError(f"cannot open the SpaceMouse ({err}): {PERMISSION_HINT}") from None
        self._hid.set_nonblocking(True)
        self.force, self.torque, self.deadband = force, torque, deadband
        self.state = SpaceMouseState.zero()

    def start(self) -> None:
        print("SpaceMouse: push/pull/lift the cap to move the spoon, twist/tilt to rotate it; "
              "left button = emergency stop, right button = finish.", flush=True)

    def read(self, view: OperatorView) -> DeviceCommand:
        while True:
            report = self._hid.read(13)
            if not report:
                break
            parse_report(report, self.state)
        state = SpaceMouseState(np.where(np.abs(self.state.translation) < self.deadband, 0.0, self.state.translation),
                                np.where(np.abs(self.state.rotation) < self.deadband, 0.0, self.state.rotation),
                                self.state.left, self.state.right)
        return state_to_command(state, self.force, self.torque)

    def close(self) -> None:
        self._hid.close()
