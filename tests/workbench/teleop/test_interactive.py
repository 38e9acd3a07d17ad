"""Teleoperation for people, without a display: key codes, the window's settings, views, real-time
pacing (a fake clock), no drift at rest, decoupled motion, the SpaceMouse's hot-plug."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.sim.gui import VIEWS, WINDOW_OFF, camera_frame, configure_window
from workbench.teleop.bilateral import BilateralController
from workbench.teleop.devices import (
    B3G_DOWN_ARROW,
    B3G_LEFT_ARROW,
    B3G_RETURN,
    B3G_RIGHT_ARROW,
    B3G_SHIFT,
    B3G_UP_ARROW,
    DONE,
    ESTOP,
    DeviceCommand,
    KeyboardDevice,
    KeyMap,
    key_name,
)
from workbench.teleop.pacing import RealTimePacer
from workbench.teleop.session import operator_view


def _rotation_deg(T0: np.ndarray, T: np.ndarray) -> float:
    R = T0[:3, :3].T @ T[:3, :3]
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0))))


# --- keys ------------------------------------------------------------------------------------------------
def test_key_codes_are_pybullets():
    import pybullet as p

    assert (B3G_RETURN, B3G_SHIFT) == (p.B3G_RETURN, p.B3G_SHIFT) == (65309, 65306)
    assert (B3G_LEFT_ARROW, B3G_RIGHT_ARROW, B3G_UP_ARROW, B3G_DOWN_ARROW) == (
        p.B3G_LEFT_ARROW, p.B3G_RIGHT_ARROW, p.B3G_UP_ARROW, p.B3G_DOWN_ARROW)
    names = {p.B3G_RETURN: "enter", p.B3G_LEFT_ARROW: "left", p.B3G_RIGHT_ARROW: "right", p.B3G_UP_ARROW: "up",
             p.B3G_DOWN_ARROW: "down", p.B3G_SHIFT: "shift", 32: "space", ord("w"): "w", ord("W"): "w",
             ord("1"): "1", p.B3G_F1: ""}
    assert {code: key_name(code) for code in names} == names


def test_every_key_of_the_map_is_a_key_pybullet_reports():
    keymap = KeyMap()
    reported = {key_name(code) for code in [*range(33, 127), 32, *range(65280, 65310)]}
    assert set(keymap.motions) | set(keymap.buttons) | {keymap.boost_key} <= reported


def test_enter_by_its_pybullet_code_finishes_even_as_a_bare_release():
    for events in ({B3G_RETURN: 3}, {B3G_RETURN: 4}, {B3G_RETURN: 6}, {ord("x"): 4}):
        assert KeyboardDevice(event_source=lambda events=events: events).read(None).buttons == {DONE}
    assert KeyboardDevice(event_source=lambda: {32: 1}).read(None).buttons == {ESTOP}


def test_arrows_move_as_wasd_and_shift_pushes_harder():
    keyboard = KeyboardDevice(event_source=dict, force=4.0)
    for arrow, letter in (("up", "w"), ("down", "s"), ("left", "a"), ("right", "d")):
        np.testing.assert_allclose(keyboard.motion_wrench({arrow})[0], keyboard.motion_wrench({letter})[0])
    np.testing.assert_allclose(keyboard.motion_wrench({"w"})[0][:3], [4.0, 0, 0])  # the default view: W = +x
    np.testing.assert_allclose(keyboard.motion_wrench({"a"})[0][:3], [0, 4.0, 0])
    np.testing.assert_allclose(keyboard.motion_wrench({"w", "shift"})[0][:3], [12.0, 0, 0])
    strong = KeyboardDevice(event_source=dict, force=15.0)
    np.testing.assert_allclose(strong.motion_wrench({"w", "shift"})[0][:3], [15.0, 0, 0])  # capped


def test_keys_follow_the_view():
    beside = camera_frame(*VIEWS["beside"])  # from +y, looking along -y
    keyboard = KeyboardDevice(event_source=dict, view_axes=lambda: (np.array([0.0, -1.0, 0.0]), beside["right"]))
    np.testing.assert_allclose(keyboard.motion_wrench({"w"})[0][:3], [0, -4.0, 0], atol=1e-9)  # away = -y
    np.testing.assert_allclose(keyboard.motion_wrench({"d"})[0][:3], [-4.0, 0, 0], atol=1e-9)  # screen right = -x
    behind = camera_frame(0.8, -90.0, -40.0, (0.5, 0, 0))  # yaw -90 looks along +x
    assert behind["forward"][0] > 0.7 and abs(behind["forward"][1]) < 1e-9


def test_keyboard_force_outside_the_decoupled_range_is_refused():
    with pytest.raises(ValueError, match="0.5-15 N"):
        KeyboardDevice(event_source=dict, force=30.0)


def test_the_window_turns_pybullets_shortcuts_off():
    class FakeClient:
        def __init__(self):
            self.calls = []

        def __getattr__(self, name):
            return name  # COV_ENABLE_... flags by name

        def configureDebugVisualizer(self, flag, value):  # noqa: N802 - PyBullet's name
            self.calls.append((flag, value))

    client = FakeClient()
    configure_window(client)
    assert ("COV_ENABLE_KEYBOARD_SHORTCUTS", 0) in client.calls
    assert set(WINDOW_OFF) == {flag for flag, value in client.calls if value == 0}


# --- pacing ----------------------------------------------------------------------------------------------
class FakeClock:
    def __init__(self):
        self.now = 100.0
        self.slept = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.slept.append(seconds)
        self.now += seconds


def test_pacer_sleeps_when_the_physics_runs_ahead():
    clock = FakeClock()
    pacer = RealTimePacer(clock=clock, sleep=clock.sleep)
    dt = 1 / 240
    for k in range(240 * 3):  # each step costs 1 ms of wall time: 4x faster than real time
        clock.now += 0.001
        pacer.pace((k + 1) * dt)
    assert clock.now - 100.0 == pytest.approx(3.0, abs=0.01)  # three simulated seconds took three wall seconds
    assert pacer.factor == pytest.approx(1.0, abs=0.02) and not pacer.behind
    assert "real time" in pacer.status() and pacer.lines == []


def test_pacer_says_when_the_physics_cannot_keep_up_and_does_not_catch_up_later():
    clock = FakeClock()
    lines = []
    pacer = RealTimePacer(clock=clock, sleep=clock.sleep, log=lines.append)
    dt = 1 / 240
    for k in range(240 * 4):  # 10 ms a step: 0.42x real time
        clock.now += 0.010
        pacer.pace((k + 1) * dt)
    assert pacer.factor == pytest.approx(dt / 0.010, rel=0.02) and pacer.behind
    assert pacer.status().startswith("SLOWER THAN REAL TIME: 0.42x")
    assert lines and "0.42x real time" in lines[0]
    assert "0.42x overall" in pacer.summary()
    for k in range(240 * 4, 240 * 5):  # then fast again (1 ms a step): paced, no burst to make up the lag
        clock.now += 0.001
        pacer.pace((k + 1) * dt)
    assert max(clock.slept) < 0.01 and pacer.factor <= 1.0 + 1e-6


# --- the master at rest and in motion --------------------------------------------------------------------
def test_the_wrist_sensor_reads_no_torque_at_rest_in_any_pose(cell_factory):
    cell = cell_factory(volume="low", bowl_xy=(0.55, 0.1), settle=False)
    rng = np.random.default_rng(0)
    for _ in range(4):  # PyBullet gives the reaction torque about the sensor link's centre of mass
        cell.reset_arms(np.array([2.84, -1.75, 1.74, -1.64, -1.44, 1.01]) + rng.uniform(-0.6, 0.6, 6))
        cell.step(240)
        for arm in (cell.master, cell.slave):
            assert np.abs(arm.read_ft()[3:]).max() < 2e-3  # was up to 0.06 N m about the link frame's origin
            assert np.abs(arm.read_ft()[:3]).max() < 1e-2


def test_the_master_holds_still_with_no_input(cell_factory):
    cell = cell_factory(volume="low")
    controller = BilateralController(cell)
    for push in ([15, 0, 0, 0, 0, 0], [0, -15, 5, 0, 0, 0.5], [0, 0, 0, 0, -0.6, 0]):  # a move and a tilt first
        for _ in range(120):
            controller.step(DeviceCommand(np.array(push, dtype=float)))
            cell.step()
    for _ in range(240):  # let go
        controller.step(DeviceCommand.idle())
        cell.step()
    start = cell.slave.tcp_matrix()
    for _ in range(int(10.0 / cell.config.physics.time_step)):  # 10 s simulated, no key held
        controller.step(DeviceCommand.idle())
        cell.step()
    end = cell.slave.tcp_matrix()
    assert np.linalg.norm(end[:3, 3] - start[:3, 3]) < 0.001  # was 19 mm before the fix
    assert _rotation_deg(start, end) < 1.0  # was 26 deg (18 deg from the ready pose)
    assert np.linalg.norm(controller.reflected_wrench[:3]) < 0.05  # was ~1 N "in free air"


@pytest.mark.parametrize("force", [KeyboardDevice.FORCE_RANGE[0], 4.0, KeyboardDevice.FORCE_RANGE[1]])
def test_translation_keys_do_not_turn_the_spoon(cell_factory, force):
    cell = cell_factory(volume="low", bowl_xy=(0.55, 0.1), settle=False)
    events = iter([{}] * 120 + [{ord("a"): 3}] + [{}] * 240 + [{ord("a"): 4}])
    keyboard = KeyboardDevice(event_source=lambda: next(events, {}), force=force)
    controller = BilateralController(cell)
    start, worst = cell.slave.tcp_matrix(), 0.0
    for _ in range(120 + 240 + 120):
        controller.step(keyboard.read(operator_view(cell, controller, 0.0)))
        cell.step()
        worst = max(worst, _rotation_deg(start, cell.slave.tcp_matrix()))
    moved = cell.slave.tcp_pose()[0] - start[:3, 3]
    assert moved[1] > 0.4 * force / 45.0  # A moved it along +y ...
    assert worst < 2.0  # ... without turning it


# --- the SpaceMouse comes and goes ------------------------------------------------------------------------
class FakeHid:
    """hidapi's module: `plugged` says whether a SpaceMouse is there; reports are queued."""

    def __init__(self):
        self.plugged = False
        self.reports: list[list[int]] = []
        self.fail = False

    def enumerate(self):
        return [{"vendor_id": 0x256F, "path": b"/dev/hidraw0"}] if self.plugged else []

    def device(self):
        hid = self

        class Device:
            def open_path(self, path):
                pass

            def set_nonblocking(self, flag):
                pass

            def read(self, n):
                if hid.fail:
                    raise OSError("read error")
                return hid.reports.pop(0) if hid.reports else []

            def close(self):
                pass

        return Device()


def test_spacemouse_hot_plug_is_explained_and_holds_the_arms():
    from workbench.teleop.spacemouse import SpaceMouseDevice

    hid, clock, said = FakeHid(), FakeClock(), []
    mouse = SpaceMouseDevice(hid_module=hid, clock=clock, log=said.append, event_source=lambda: {32: 1})
    assert not mouse.connected and "no SpaceMouse found: plug it in" in said[-1]
    assert "NOT CONNECTED" in mouse.status()
    command = mouse.read(None)
    assert not command.wrench.any() and command.buttons == {ESTOP}  # SPACE in the window still e-stops
    hid.plugged = True
    hid.reports.append([1, 0, 0, 0xAF, 0x00, 0, 0, 0, 0, 0, 0, 0, 0])  # push the cap away (+y) halfway
    clock.now += 1.5  # it looks again every second
    command = mouse.read(None)
    assert mouse.connected and said[-1] == "SpaceMouse connected"
    np.testing.assert_allclose(command.wrench[:3], [5.0, 0, 0])  # away from the viewer: +x, 10 N x 0.5
    hid.fail = True  # unplugged mid-demonstration
    command = mouse.read(None)
    assert not mouse.connected and "unplugged" in said[-1] and not command.wrench[:3].any()
