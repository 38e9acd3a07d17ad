"""Bilateral teleoperation: devices, force reflection, tracking, the scripted operator."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.sim.safety import SafetyConfig
from workbench.teleop.bilateral import BilateralConfig, BilateralController
from workbench.teleop.devices import DONE, ESTOP, DeviceCommand, DeviceLog, KeyboardDevice, ReplayDevice
from workbench.teleop.diagnostics import free_motion_tracking, press_into_bowl
from workbench.teleop.scripted import ScriptedOperator, spoon_orientation
from workbench.teleop.session import operator_view, record_demonstration
from workbench.teleop.spacemouse import SpaceMouseState, parse_report, state_to_command


def _drive(cell, controller, wrench, seconds):
    for _ in range(int(seconds / cell.config.physics.time_step)):
        controller.step(DeviceCommand(np.asarray(wrench, dtype=float)))
        cell.step()


def test_free_motion_tracking_is_within_2mm_and_1deg(cell_factory):
    cell = cell_factory(volume="low", settle=False)
    worst_m, worst_deg, moved = free_motion_tracking(cell)
    assert worst_m < 0.002 and worst_deg < 1.0
    assert moved > 0.05  # the operator's push really moved the arms


def test_pressing_the_spoon_into_the_bowl_slows_and_stops_the_master(cell_factory):
    # The bowl right under the ready spoon; the operator pushes down with 12 N.
    with_reflection = press_into_bowl(cell_factory(volume="low", bowl_xy=(0.35, 0.11)))
    # Without reflection the slave presses on past 150 N: the protective stop is lifted to show it.
    without = press_into_bowl(cell_factory(volume="low", bowl_xy=(0.35, 0.11)),
                              config=BilateralConfig(force_reflection=0, safety=SafetyConfig(force_limit=1e6)))
    # With reflection the master stops where the spoon met the bowl; without, it keeps going down.
    assert with_reflection.master_speed < 0.01
    assert without.master_z < with_reflection.master_z - 0.02
    # In steady contact the reflected force balances the push and matches the slave's, within 10 %;
    # and the contact does not oscillate.
    assert with_reflection.reflected_n == pytest.approx(12.0, rel=0.1)
    assert with_reflection.reflection_error < 0.1
    assert with_reflection.z_wobble_mm < 0.5


def test_estop_freezes_both_arms(cell_factory):
    cell = cell_factory(volume="low", settle=False)
    controller = BilateralController(cell)
    _drive(cell, controller, [15, 0, 0, 0, 0, 0], 0.3)
    q = cell.master.get_q()
    for _ in range(120):
        controller.step(DeviceCommand(np.array([15.0, 0, 0, 0, 0, 0]), frozenset({ESTOP})))
        cell.step()
    assert np.abs(cell.master.get_q() - q).max() < 0.01
    assert controller.estopped


def test_joint_speed_never_exceeds_180_deg_per_s(cell_factory):
    cell = cell_factory(volume="low", settle=False)
    controller = BilateralController(cell)
    for _ in range(240):
        controller.step(DeviceCommand(np.array([200.0, 200.0, 0, 0, 0, 20.0])))  # a brutal push
        cell.step()
        assert np.abs(controller.last_qd_cmd).max() <= np.pi + 1e-9


def test_injected_key_events_move_the_master_as_the_key_map_says(cell_factory):
    cell = cell_factory(volume="low", settle=False)
    events = iter([{ord("w"): 3}] + [{}] * 200 + [{ord("w"): 4, ord("q"): 3}] + [{}] * 200)
    keyboard = KeyboardDevice(event_source=lambda: next(events, {}))
    controller = BilateralController(cell)
    start = cell.master.tcp_pose()[0]
    for t in range(201):
        controller.step(keyboard.read(operator_view(cell, controller, t)))
        cell.step()
    after_w = cell.master.tcp_pose()[0]
    for t in range(201):
        controller.step(keyboard.read(operator_view(cell, controller, t)))
        cell.step()
    after_q = cell.master.tcp_pose()[0]
    assert after_w[0] - start[0] > 0.03 and abs(after_w[2] - start[2]) < 0.01  # W: forward (+x)
    assert after_q[2] - after_w[2] > 0.03 and abs(after_q[0] - after_w[0]) < 0.01  # Q (W released): up


def test_keyboard_buttons_and_bad_sensitivity():
    keyboard = KeyboardDevice(event_source=lambda: {ord(" "): 1, 13: 1})
    command = keyboard.read(None)
    assert command.buttons == {ESTOP, DONE}
    with pytest.raises(ValueError, match="positive"):
        KeyboardDevice(event_source=dict, force=0)
    with pytest.raises(ValueError, match="gui=True"):
        KeyboardDevice()


def test_spacemouse_reports_parse():
    state = SpaceMouseState.zero()
    # Old-style split reports: translation (id 1) x=+350, y=-175, z=0; rotation (id 2) yaw=+700 (clipped).
    parse_report([1, 0x5E, 0x01, 0x51, 0xFF, 0x00, 0x00], state)
    parse_report([2, 0x00, 0x00, 0x00, 0x00, 0xBC, 0x02], state)
    np.testing.assert_allclose(state.translation, [1.0, -0.5, 0.0])
    np.testing.assert_allclose(state.rotation, [0.0, 0.0, 1.0])
    # New-style 13-byte report with all six axes, then buttons.
    parse_report([1, 0, 0, 0xAF, 0x00, 0, 0, 0xA2, 0xFE, 0, 0, 0, 0], state)
    np.testing.assert_allclose(state.translation, [0.0, 0.5, 0.0])
    np.testing.assert_allclose(state.rotation, [-1.0, 0.0, 0.0])
    parse_report([3, 0b10], state)
    command = state_to_command(state, force=20.0, torque=1.0)
    np.testing.assert_allclose(command.wrench, [10.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    assert command.buttons == {DONE}
    with pytest.raises(ValueError, match="too short"):
        parse_report([1, 0, 0], state)


def test_spacemouse_without_hidapi_names_the_extra(monkeypatch):
    import builtins

    from workbench.teleop.spacemouse import SpaceMouseDevice

    real_import = builtins.__import__

    def no_hid(name, *args, **kwargs):
        if name == "hid":
            raise ImportError("no hid")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_hid)
    with pytest.raises(ValueError, match=r"scoop-workbench\[spacemouse\]"):
        SpaceMouseDevice()


def test_spoon_orientation_tilts_the_cup_up():
    assert spoon_orientation(0.0)[:, 2] == pytest.approx([1.0, 0.0, 0.0])  # cup faces forward
    assert spoon_orientation(-np.pi / 2)[:, 2] == pytest.approx([0.0, 0.0, 1.0], abs=1e-9)  # cup faces up


@pytest.mark.parametrize("bowl,volume,position,seed", [("yellow", "high", "s1", 0), ("green", "low", "s4", 2)])
def test_scripted_operator_scoops(cell_factory, tmp_path, bowl, volume, position, seed):
    cell = cell_factory(bowl=bowl, volume=volume, position=position, seed=seed)
    operator = ScriptedOperator.for_cell(cell, seed)
    log = DeviceLog("scripted")
    demo = record_demonstration(cell, operator, device_log=log)
    assert demo.outcome.success, demo.outcome
    assert 70 <= demo.num_frames <= 160  # ~10 s at 10 Hz
    assert demo.obs["rgb"].shape == (demo.num_frames, 130, 130, 3)
    np.testing.assert_allclose(demo.actions[:-1], demo.obs["joint_pos"][1:])
    assert any("felt" in line or "reached" in line for line in demo.notes)
    log.save(tmp_path / "log.json")
    assert len(ReplayDevice(tmp_path / "log.json").wrenches) > 0


def test_scripted_operator_varies_with_the_seed(cell_factory):
    a = ScriptedOperator(seed=1, floor_z=0.008, rim_z=0.058).style
    b = ScriptedOperator(seed=2, floor_z=0.008, rim_z=0.058).style
    assert a != b and a == ScriptedOperator(seed=1, floor_z=0.008, rim_z=0.058).style


def test_replaying_a_device_log_reproduces_the_demonstration(cell_factory, tmp_path):
    first = cell_factory(volume="low", seed=5)
    log = DeviceLog("scripted")
    demo = record_demonstration(first, ScriptedOperator.for_cell(first, 5), device_log=log,
                                max_seconds=3.0)
    log.save(tmp_path / "log.json")
    second = cell_factory(volume="low", seed=5)
    replay = record_demonstration(second, ReplayDevice(tmp_path / "log.json"), max_seconds=3.0)
    np.testing.assert_allclose(replay.obs["joint_pos"][: demo.num_frames], demo.obs["joint_pos"], atol=1e-6)


def test_replay_of_a_missing_or_bad_log_is_explained(tmp_path):
    with pytest.raises(FileNotFoundError, match="record one with DeviceLog"):
        ReplayDevice(tmp_path / "nope.json")
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(ValueError, match="not a device log"):
        ReplayDevice(tmp_path / "bad.json")
