"""Running a cell in PyBullet's GUI window in real time."""

from __future__ import annotations

import time


def gui_is_open(client) -> bool:
    try:
        return client.getConnectionInfo()["isConnected"] == 1
    except Exception:  # noqa: BLE001 - a closed window makes every call fail
        return False


def run_gui_until_closed(cell, on_tick=None) -> None:
    """Step the cell at real time until the window closes; `on_tick(cell)` runs every step."""
    dt = cell.config.physics.time_step
    next_time = time.perf_counter()
    try:
        while gui_is_open(cell.client):
            if on_tick is not None:
                on_tick(cell)
            cell.step()
            next_time += dt
            time.sleep(max(0.0, next_time - time.perf_counter()))
    except KeyboardInterrupt:
        pass
