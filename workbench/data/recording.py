"""Recording teleoperated demonstrations into an episode file: the session behind `workbench teleop`.

Each take builds its cell (the first take's seed + k), opens the window for a person, makes the device,
hooks the video, the window's overlay, the real-time pacer and the progress bar onto the physics, records
one demonstration (`workbench.teleop.session.record_demonstration`), stores it (`EpisodeStore`: atomic,
resumable) and says what it gave.

Episode keys are `SOURCE/POSITION/BOWL/VOLUME/seedN`. A replayed log adds `/logDIGEST`, so the same log
replayed in the same cell is stored once; a person's take adds `/INDEX`, since people repeat the same cell
and every take is kept.

What the session says goes to this module's logger (`workbench teleop` shows it on stdout); the keyboard's
key map is printed, since it is the person's instructions, not a report.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

from learners.episodes.spec import DEFAULT_RATE_HZ

if TYPE_CHECKING:  # imported where used: they load the simulator, and `workbench teleop --help` must stay instant
    from workbench.sim.cell import CellConfig
    from workbench.sim.safety import SafetyConfig

DEVICES = ("keyboard", "spacemouse", "scripted", "replay")
PEOPLE = ("keyboard", "spacemouse")  # devices a person holds: a window, real time, every take kept

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class TeleopSettings:
    """What a teleoperation session records.

    Args:
        device: one of DEVICES.
        out: the HDF5 episode file (appended to; resumable).
        cell: the first take's cell; take k has seed `cell.seed + k`.
        safety: the protective stop behind the bilateral controller.
        episodes: takes to record.
        gui: open the PyBullet window (the keyboard is read from it).
        rate_hz: recording rate; max_seconds: the longest take.
        force: newtons per held key (keyboard) or at full deflection (SpaceMouse); None: the device's default.
        replay: the device log a `replay` device plays back.
        record: write a video of each take (`NAME_KK.mp4` when there are several).
        device_log: save each take's device commands for `replay` (numbered as the videos).
        hud_file: also write the window's status text to this file every frame.
        pacing: run a person's device in real time (scripted and replay are never paced).
        progress: a progress bar while a scripted or replayed take records (people watch the window).
        remove_parts: delete the `out.parts/` shards once they are in `out`.
    """

    device: str
    out: Path
    cell: CellConfig
    safety: SafetyConfig
    episodes: int = 1
    gui: bool = False
    rate_hz: float = DEFAULT_RATE_HZ
    max_seconds: float = 60.0
    force: float | None = None
    replay: Path | None = None
    record: Path | None = None
    device_log: Path | None = None
    hud_file: Path | None = None
    pacing: bool = True
    progress: bool = True
    remove_parts: bool = False

    @property
    def people(self) -> bool:
        return self.device in PEOPLE

    @property
    def source(self) -> str:
        """The episodes' `source` attribute: "teleop" for a person, else the device ("scripted", "replay")."""
        return "teleop" if self.people else self.device


def record_teleop(settings: TeleopSettings) -> int:
    """Record `settings.episodes` takes into `settings.out` (skipping those already there, but never a
    person's) and consolidate the file; returns the number of episodes in it."""
    from learners.episodes.store import EpisodeStore
    from workbench.data.env_args import env_args_from_cell, episode_attrs

    s = settings
    store = EpisodeStore(s.out, env_args_from_cell(s.cell, rate_hz=s.rate_hz))
    log_digest = None
    if s.source == "replay":  # keyed by the log's content: the same log replayed in the same cell is stored once
        from workbench.teleop.devices import ReplayDevice

        log_digest = ReplayDevice(s.replay).digest[:16]
    for k in range(s.episodes):
        config = replace(s.cell, seed=s.cell.seed + k)
        key = f"{s.source}/{config.position_name}/{config.bowl}/{config.volume}/seed{config.seed}"
        if log_digest is not None:
            key = f"{key}/log{log_digest}"
        if s.source != "teleop" and store.has(key):
            logger.info(f"[{k + 1}/{s.episodes}] {key}: already recorded, skipped")
            continue
        demo, video, pacer, log = _record_take(s, config, key, k)
        if pacer is not None:
            demo.notes.append(pacer.summary())
            logger.info(f"    {pacer.summary()}")
        if s.source == "teleop":
            key = f"{key}/{len(store)}"  # people repeat the same cell: keep every take
        store.put(key, demo.obs, demo.actions, episode_attrs(config, demo.outcome, s.source))
        _report_take(s, k, demo, video, log)
    store.consolidate(remove_parts=s.remove_parts)
    return len(store)


def _record_take(s: TeleopSettings, config: CellConfig, key: str, k: int):
    """One demonstration in a fresh cell: (the `Demonstration`, its `DemoVideo`, `RealTimePacer` and
    `DeviceLog`, each None when not asked for)."""
    from workbench.progress import SimTimeBar
    from workbench.sim.cell import ScoopCell
    from workbench.teleop.bilateral import BilateralConfig
    from workbench.teleop.devices import DeviceLog
    from workbench.teleop.pacing import RealTimePacer
    from workbench.teleop.session import record_demonstration
    from workbench.viz.cell_video import DemoVideo

    with ScoopCell(config) as cell:  # the physics: a DIRECT world; people watch a window's copy of it
        window = _open_window(s, cell) if s.gui else None
        try:
            device = _device(s, cell, window)
            hooks = []
            video = None
            if s.record is not None:
                video = DemoVideo(_numbered(s.record, k, s.episodes), caption=f"{s.device} {key}")
                hooks.append(video.on_step)
            pacer = None
            if s.people and s.pacing:
                pacer = RealTimePacer(log=lambda line: logger.warning(f"    {line}"))  # the physics fell behind
            if window is not None:
                hooks.append(_overlay(s, window, device, pacer).on_step)
            if pacer is not None:  # sleeps until the wall clock catches up with the physics
                dt = config.physics.time_step
                hooks.append(lambda _cell, _controller, t, pacer=pacer, dt=dt: pacer.pace(t + dt))
            log = DeviceLog(s.device) if s.device_log else None
            logger.info(f"[{k + 1}/{s.episodes}] {key}: recording{' with video' if video else ''}"
                     f"{' in real time' if pacer else ''} ...")
            # A person at the keyboard sees the window; a scripted run (30 s with a video) gets a bar.
            bar = SimTimeBar("    recording", s.max_seconds, disable=not s.progress or s.people)
            hooks.append(lambda _cell, _controller, t, bar=bar: bar.update_to(t))
            try:
                demo = record_demonstration(cell, device, record_hz=s.rate_hz, max_seconds=s.max_seconds,
                                            hooks=hooks, device_log=log,
                                            controller_config=BilateralConfig(safety=s.safety))
            finally:
                bar.close()
                if video is not None:
                    video.close()
        finally:
            if window is not None:
                window.close()
    return demo, video, pacer, log


def _open_window(s: TeleopSettings, cell):
    """The PyBullet window showing `cell`, after the keyboard's key map (it takes ~20 s to open)."""
    from workbench.sim.gui import TeleopWindow
    from workbench.teleop.devices import KeyMap

    if s.device == "keyboard":
        print(KeyMap().describe(), flush=True)  # the person's instructions: always shown
    logger.info("    opening the PyBullet window (~20 s; PyBullet's own key shortcuts are off in it) ...")
    return TeleopWindow(cell)


def _device(s: TeleopSettings, cell, window):
    """The master's input for this take."""
    from workbench.teleop.devices import KeyboardDevice, ReplayDevice
    from workbench.teleop.scripted import ScriptedOperator

    force = {} if s.force is None else {"force": s.force}  # each device has its own default
    if s.device == "keyboard":
        return KeyboardDevice(event_source=window.keyboard_events, view_axes=window.view_axes, announce=False,
                              **force)
    if s.device == "spacemouse":
        from workbench.teleop.spacemouse import SpaceMouseDevice

        keys = {} if window is None else {"event_source": window.keyboard_events, "view_axes": window.view_axes}
        return SpaceMouseDevice(**force, **keys)
    if s.device == "replay":
        return ReplayDevice(s.replay)
    return ScriptedOperator.for_cell(cell, cell.config.seed)


def _overlay(s: TeleopSettings, window, device, pacer):
    """The window's text: the device's keys, the pacer's and the device's status lines."""
    from workbench.teleop.overlay import TeleopOverlay

    help_lines = device.keymap.describe_lines() if hasattr(device, "keymap") else [
        "SPACE: emergency stop (hold)    ENTER or X: finish    1/2/3, V: views"]
    status = [pacer.status] if pacer is not None else []
    if hasattr(device, "status"):
        status.append(device.status)
    return TeleopOverlay(window, help_lines, status, hud_file=s.hud_file)


def _report_take(s: TeleopSettings, k: int, demo, video, log) -> None:
    """Say what the take gave; save its device log."""
    o = demo.outcome
    logger.info(f"    {'success' if o.success else 'failure'}: {o.in_spoon} grains in the spoon, {o.spilled} spilled, "
             f"{demo.num_frames} frames over {demo.duration:.1f} s; peak reflected force "
             f"{abs(demo.reflected[:, 2]).max():.1f} N")
    if video is not None:
        logger.info(f"    wrote video {video.path}")
    if log is not None:
        log_path = _numbered(s.device_log, k, s.episodes)
        log.save(log_path)
        logger.info(f"    wrote device log {log_path}")


def _numbered(base: Path, episode: int, episodes: int) -> Path:
    """A take's video or device log: `base` itself for one take, `NAME_KK.SUFFIX` for several."""
    return base if episodes == 1 else base.with_name(f"{base.stem}_{episode:02d}{base.suffix}")
