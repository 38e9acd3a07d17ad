"""Teleoperation figures: free-motion tracking, force reflection in contact, demonstration throughput.

Baselines, measured in the same run: the slave following the master's measured joints instead of
the admittance's reference (tracking); no force reflection (contact); one worker (throughput).
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")


def _tracking(shared_reference: bool) -> tuple[float, float]:
    from workbench.sim.cell import CellConfig, ScoopCell
    from workbench.teleop import bilateral
    from workbench.teleop.diagnostics import free_motion_tracking

    with ScoopCell(CellConfig(volume="low"), settle=False) as cell:
        if not shared_reference:  # the naive coupling: slave target = the master's measured joints
            original = bilateral.BilateralController.step

            def naive_step(self, command):
                original(self, command)
                self.slave.command(self.master.get_q(), self.master.get_qd())

            bilateral.BilateralController.step = naive_step
            try:
                worst_m, worst_deg, _ = free_motion_tracking(cell)
            finally:
                bilateral.BilateralController.step = original
        else:
            worst_m, worst_deg, _ = free_motion_tracking(cell)
    return worst_m * 1000, worst_deg


def _press(reflection: float):
    from workbench.sim.cell import CellConfig, ScoopCell
    from workbench.sim.safety import SafetyConfig
    from workbench.teleop.bilateral import BilateralConfig
    from workbench.teleop.diagnostics import press_into_bowl

    # The protective stop lifted (as in tests/workbench/teleop): without reflection the slave would otherwise
    # stop at 150 N, and this figure is about what the reflected force does to the master.
    config = BilateralConfig(force_reflection=reflection, safety=SafetyConfig(force_limit=1e6))
    with ScoopCell(CellConfig(volume="low", bowl_xy=(0.35, 0.11))) as cell:
        return press_into_bowl(cell, push_n=12.0, config=config)


def _throughput(n: int, workers: int) -> float:
    """Seconds per demonstration recording `n` experiment-2 demonstrations (half high, half low)."""
    from workbench.data.collection import collect, experiment_plan

    plan = experiment_plan(2)
    picked = [p for p in plan if p.volume == "high"][: n // 2] + [p for p in plan if p.volume == "low"][: n - n // 2]
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        collect(picked, Path(tmp) / "demos.h5", workers=workers)
        return (time.perf_counter() - start) / n


def run(quick: bool) -> list[dict]:
    mm, deg = _tracking(shared_reference=True)
    mm0, deg0 = _tracking(shared_reference=False)
    on, off = _press(1.0), _press(0.0)
    figures = [
        {"figure": "master-slave tracking, free motion, worst position error", "value": mm, "unit": "mm",
         "baseline": mm0, "ratio": mm0 / mm, "goal": "< 2 mm", "met": mm < 2.0,
         "notes": "baseline: slave follows the master's measured joints"},
        {"figure": "master-slave tracking, free motion, worst orientation error", "value": deg, "unit": "deg",
         "baseline": deg0, "ratio": deg0 / deg, "goal": "< 1 deg", "met": deg < 1.0},
        {"figure": "reflected vs measured slave force in contact (12 N push)", "value": 100 * on.reflection_error,
         "unit": "% error", "goal": "within 10 %", "met": on.reflection_error < 0.1,
         "notes": f"reflected {on.reflected_n:.2f} N, measured {on.measured_n:.2f} N (1 s mean)"},
        {"figure": "master height wobble in contact, last second", "value": on.z_wobble_mm, "unit": "mm p-p",
         "goal": "no sustained oscillation (< 0.5 mm)", "met": on.z_wobble_mm < 0.5,
         "notes": f"reflected force std {on.reflected_std_n:.2f} N"},
        {"figure": "master stops at the bowl: final height with / without reflection", "value": on.master_z,
         "unit": "m", "baseline": off.master_z, "goal": "master stops (higher than without reflection)",
         "met": on.master_z > off.master_z + 0.02},
    ]
    n = 2 if quick else 4
    one = _throughput(n, workers=1)
    two = _throughput(n, workers=2)
    total_min = 140 * two / 60
    figures.append({"figure": "experiment 2 demonstrations (140), 2 workers, extrapolated", "value": total_min,
                    "unit": "min", "baseline": 140 * one / 60, "ratio": one / two, "goal": "<= 20 min",
                    "met": total_min <= 20, "notes": f"from {n} demonstrations (half high, half low volume)"})
    return figures
