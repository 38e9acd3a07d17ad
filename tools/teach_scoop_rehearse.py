"""Rehearse tools/teach_scoop.plan headless: the same keys, held for the same simulated seconds, through
the keyboard device (no window, no pacing) — to check a plan before teaching it in the real window.

    python tools/teach_scoop_rehearse.py [--plan tools/teach_scoop.plan] [--volume low] [--position s1]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from workbench.sim.cell import CellConfig, ScoopCell
from workbench.teleop.devices import B3G_RETURN, B3G_SHIFT, KeyboardDevice
from workbench.teleop.session import record_demonstration

CODES = {"enter": B3G_RETURN, "space": 32, "shift": B3G_SHIFT}


def read_plan(path: Path) -> list[tuple[list[str], float]]:
    """[(keys, seconds)] from a plan file ("KEYS SECONDS" a line, keys joined by +, "-" for none)."""
    steps = []
    for line in Path(path).read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            keys, seconds = line.split()
            steps.append(([] if keys == "-" else keys.split("+"), float(seconds)))
    return steps


def scheduled_events(steps, dt: float):
    """An event source that presses the plan's keys when a step starts holding them and releases them when
    a step stops holding them (a key held over consecutive steps stays down), one call a physics step."""
    presses: dict[int, dict[int, int]] = {}
    t, held = 0.0, set()
    for keys, seconds in [*steps, ([], 0.0)]:
        step = int(round(t / dt))
        wanted = {k for k in keys if not k.isdigit()}  # view keys: no window here, the view from above stays
        for key, state in [(k, 4) for k in held - wanted] + [(k, 3) for k in wanted - held]:
            code = CODES.get(key, ord(key[0]))
            presses.setdefault(step, {})[code] = state
        held = wanted
        t += seconds
    counter = {"step": 0}

    def events() -> dict:
        counter["step"] += 1
        return presses.get(counter["step"] - 1, {})

    return events


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plan", type=Path, default=Path(__file__).with_name("teach_scoop.plan"))
    parser.add_argument("--volume", default="low")
    parser.add_argument("--position", default="s1")
    parser.add_argument("--force", type=float, default=4.0)
    args = parser.parse_args()
    with ScoopCell(CellConfig(volume=args.volume, position=args.position)) as cell:
        dt = cell.config.physics.time_step
        device = KeyboardDevice(event_source=scheduled_events(read_plan(args.plan), dt), force=args.force,
                                announce=False)
        log = []
        demo = record_demonstration(cell, device, max_seconds=60,
                                    hooks=[lambda c, ctl, t: log.append((t, c.slave.tcp_matrix(), ctl.reflected_wrench))
                                           if int(round(t / dt)) % 48 == 0 else None])
    for t, T, f in log:
        p, handle = T[:3, 3], T[:3, 0]
        tilt = -np.degrees(np.arctan2(handle[0], -handle[2]))  # as the scripted operator's: negative = cup up
        print(f"t={t:5.2f} s  spoon at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m, tilt {tilt:6.1f} deg, "
              f"reflected {np.linalg.norm(f[:3]):4.1f} N")
    o = demo.outcome
    print(f"{'success' if o.success else 'failure'}: {o.in_spoon} grains in the spoon, {o.spilled} spilled, "
          f"{demo.duration:.1f} s; peak reflected force {abs(demo.reflected).max():.1f} N")


if __name__ == "__main__":
    main()
