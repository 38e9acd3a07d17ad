"""Cell figures: physics speed with the spoon sweeping through the `high` barley, and crop render time.

Baselines, measured in the same run: PyBullet's defaults (contact breaking threshold 0.02 m,
50 solver iterations, no sleeping, reduced-coordinate grains) for physics; rendering the full
640x480 Kinect frame and cutting the crop out of it, for the camera; and for the two-layer crop
(issue 14), the single pass over every body it replaced, timed in alternating rounds in the same cell
with the settled barley and again with the spoon dragging through it.
"""

from __future__ import annotations

import os
import time

import numpy as np
from timing import latency_ms  # benchmarks/ is on the path: `python benchmarks/run.py`

os.environ.setdefault("OMP_NUM_THREADS", "1")


def _sweep_targets(cell, n_ticks: int, period_s: float, tick_s: float) -> list[np.ndarray]:
    """Joint targets that sweep the spoon head 3 cm either side of the bowl centre, cup in the barley."""
    c, arm = cell.client, cell.slave
    _, quat = arm.tcp_pose()  # keep the ready orientation: handle down, cup facing +x
    bx, by = cell.bowl_xy
    z = cell.bowl_shape.floor + 0.045
    targets = []
    for k in range(n_ticks):
        x = bx + 0.03 * np.sin(2 * np.pi * k * tick_s / period_s)
        q = c.calculateInverseKinematics(arm.body, arm.tcp_link, [x, by, z], quat.tolist(),
                                         restPoses=(targets[-1] if targets else arm.get_q()).tolist(),
                                         maxNumIterations=100)
        targets.append(np.array(q[:6]))
    return targets


def _physics_rate(physics, seconds: float) -> tuple[float, int]:
    """Steps per second with the spoon sweeping; returns (steps/s, grains in contact with the spoon)."""
    from workbench.sim.cell import CellConfig, ScoopCell

    with ScoopCell(CellConfig(volume="high", physics=physics, renderer="tiny")) as cell:
        substeps = 4  # targets at 60 Hz, physics at 240 Hz
        tick = substeps * physics.time_step
        n_ticks = int(seconds / tick)
        targets = _sweep_targets(cell, n_ticks, period_s=2.0, tick_s=tick)
        # Lower the spoon into the barley first (not timed).
        cell.slave.set_target(targets[0])
        cell.step(240)
        start = time.perf_counter()
        for q in targets:
            cell.slave.set_target(q)
            cell.step(substeps)
        elapsed = time.perf_counter() - start
        contacts = len({pt[2] for pt in cell.client.getContactPoints(bodyA=cell.slave.body)})
    return n_ticks * substeps / elapsed, contacts


def _render_ms(renderer: str, full_frame: bool, n: int) -> float:
    from workbench.sim.cell import CellConfig, ScoopCell

    with ScoopCell(CellConfig(volume="high", renderer=renderer)) as cell:
        cell.camera.capture(full_frame=full_frame)
        u0, v0 = cell.camera.crop_origin
        start = time.perf_counter()
        for _ in range(n):
            rgb, depth = cell.camera.capture(full_frame=full_frame)
            if full_frame:
                rgb, depth = rgb[v0:v0 + 130, u0:u0 + 130], depth[v0:v0 + 130, u0:u0 + 130]
        return (time.perf_counter() - start) / n * 1000


def _layered_vs_single_ms(n: int, spoon_in_barley: bool) -> tuple[list[float], list[float]]:
    """Crop capture times (ms) with the two-layer render and with the single pass, rounds alternating."""
    from workbench.sim.cell import CellConfig, ScoopCell

    with ScoopCell(CellConfig(volume="high", renderer="tiny")) as cell:
        cam = cell.camera
        targets = _sweep_targets(cell, 8, period_s=8 * 4 / 240, tick_s=4 / 240) if spoon_in_barley else None
        if targets:
            cell.slave.set_target(targets[0])
            cell.step(240)
        times: dict[bool, list[float]] = {True: [], False: []}
        for k in range(n + 1):
            if targets:  # grains moving under the spoon between frames, as in a scoop
                cell.slave.set_target(targets[k % len(targets)])
                cell.step(4)
            for layered in (k % 2 == 0, k % 2 == 1):
                cam.layered = layered
                start = time.perf_counter()
                cam.capture()
                if k:  # the first round draws the background: not counted
                    times[layered].append((time.perf_counter() - start) * 1000)
        cam.layered = True
    return times[True], times[False]


def _moving_layer_parts_ms(n: int) -> dict[str, float]:
    """Where the two-layer crop's time goes with the spoon in the barley: the moving layer's render with parts of
    it hidden (alpha 0: TinyRenderer then shades none of their pixels), median ms of `n`, and the pixels each part
    covers."""
    from workbench.sim.cell import CellConfig, ScoopCell

    with ScoopCell(CellConfig(volume="high", renderer="tiny")) as cell:
        cam = cell.camera
        targets = _sweep_targets(cell, 8, period_s=8 * 4 / 240, tick_s=4 / 240)
        cell.slave.set_target(targets[0])
        cell.step(240)
        side, proj = cam.config.crop, cam.crop_projection
        grain_ids = set(cell.grain_ids)
        grains = [(b, s) for b, s in cam._moving if b in grain_ids]
        arm = [(b, s) for b, s in cam._moving if b not in grain_ids]

        def median_ms(fn) -> float:
            return latency_ms(fn, n, warmup=1)[0]

        out = {"capture": median_ms(cam.capture)}
        cam._show(cam._static, False)
        try:
            out["moving layer"] = median_ms(lambda: cam._render(side, side, proj))
            for name, hidden in (("arm alone", grains), ("grains alone", arm), ("nothing drawn", cam._moving)):
                cam._show(hidden, False)
                try:
                    out[name] = median_ms(lambda: cam._render(side, side, proj))
                    if name != "nothing drawn":
                        out[f"{name}: pixels"] = float((cam._render(side, side, proj)[1] < 1.0).sum())
                finally:
                    cam._show(hidden, True)
        finally:
            cam._show(cam._static, True)
    return out


def run(quick: bool) -> list[dict]:
    from workbench.sim.camera import load_egl
    from workbench.sim.cell import PhysicsConfig

    seconds = 2.0 if quick else 6.0
    fast, contacts = _physics_rate(PhysicsConfig(), seconds)
    default, _ = _physics_rate(PhysicsConfig.pybullet_defaults(), seconds)
    rtf_fast, rtf_default = fast / 240.0, default / 240.0
    figures = [
        {"figure": "physics steps/s, high volume, spoon sweeping", "value": fast, "unit": "steps/s",
         "baseline": default, "ratio": fast / default, "goal": "faster than PyBullet defaults",
         "met": fast > default, "notes": f"{contacts} bodies touching the slave at the end"},
        {"figure": "real-time factor at 240 Hz, high volume, sweeping", "value": rtf_fast, "unit": "x real time",
         "baseline": rtf_default, "ratio": rtf_fast / rtf_default, "goal": ">= 2", "met": rtf_fast >= 2.0},
    ]
    n = 20 if quick else 60
    full = _render_ms("tiny", full_frame=True, n=max(5, n // 4))
    tiny = _render_ms("tiny", full_frame=False, n=n)
    figures.append({"figure": "RGB-D crop render, TinyRenderer, off-axis crop", "value": tiny, "unit": "ms",
                    "baseline": full, "ratio": full / tiny, "goal": "<= 3 ms", "met": tiny <= 3.0,
                    "notes": "baseline: full 640x480 frame, then cropped"})
    for scene, spoon in (("settled barley, arm at the ready pose", False), ("spoon dragging through the barley", True)):
        layered, single = _layered_vs_single_ms(n, spoon)
        lay_med, single_med = float(np.median(layered)), float(np.median(single))
        figures.append({"figure": f"RGB-D crop, TinyRenderer, two layers: {scene}", "value": lay_med, "unit": "ms",
                        "baseline": single_med, "ratio": single_med / lay_med, "goal": "<= 3 ms", "met": lay_med <= 3.0,
                        "notes": f"median of {len(layered)}, min {min(layered):.2f} ms (single pass min "
                                 f"{min(single):.2f} ms); baseline: one pass over every body, same cell, "
                                 f"alternating rounds"})
    parts = _moving_layer_parts_ms(n)
    notes = (f"spoon dragging through the high barley; the moving layer {parts['moving layer']:.2f} ms of it: "
             f"the slave alone {parts['arm alone']:.2f} ms ({parts['arm alone: pixels']:.0f} px of the crop's "
             f"16,900), the 320 grains alone {parts['grains alone']:.2f} ms ({parts['grains alone: pixels']:.0f} "
             f"px), nothing drawn {parts['nothing drawn']:.2f} ms; medians of {n}")
    figures.append({"figure": "RGB-D crop, TinyRenderer, two layers: where the time goes", "value": parts["capture"],
                    "unit": "ms", "goal": "<= 3 ms", "met": parts["capture"] <= 3.0, "notes": notes})
    import pybullet
    from pybullet_utils import bullet_client

    probe = bullet_client.BulletClient(pybullet.DIRECT)
    has_egl = load_egl(probe)
    probe.disconnect()
    if has_egl:
        egl = _render_ms("egl", full_frame=False, n=n)
        figures.append({"figure": "RGB-D crop render, EGL plugin, off-axis crop", "value": egl, "unit": "ms",
                        "baseline": full, "ratio": full / egl, "goal": "<= 3 ms", "met": egl <= 3.0,
                        "notes": "EGL on this machine's renderer (Mesa llvmpipe without a GPU)"})
    return figures
