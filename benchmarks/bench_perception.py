"""Perception figures: how far `locate_bowl` puts the bowl centre from the truth, and what a call costs.

Every named position x both bowls is a settled cell built from scratch (quick: s1, s2, s5), rendered by
TinyRenderer. The baseline, measured on the same frames: the centroid of the back-projected pixels of
the bowl's colour, the estimate a first attempt would make. Writes benchmarks/perception_example.png
(the frame with the slave's arm over the bowl; not committed).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from timing import latency_ms  # benchmarks/ is on the path: `python benchmarks/run.py`

os.environ.setdefault("OMP_NUM_THREADS", "1")

HERE = Path(__file__).resolve().parent
EXAMPLE = HERE / "perception_example.png"


def centroid_estimate(rgb: np.ndarray, depth: np.ndarray, camera) -> tuple[float, float]:
    """The naive estimate: the mean world xy of every pixel of the more frequent bowl colour (m)."""
    from workbench.perception.bowl import BOWL_COLOURS, PIXEL_SAMPLE, colour_mask, deproject

    du, dv = PIXEL_SAMPLE[camera.renderer]  # the same pixel convention as locate_bowl: a fair baseline
    masks = [colour_mask(rgb, rule) & (depth > 0) for rule in BOWL_COLOURS.values()]
    mask = max(masks, key=lambda m: int(m.sum()))
    rows, cols = np.nonzero(mask)
    xy = deproject(camera, cols + du, rows + dv, depth[rows, cols])[:, :2].mean(axis=0)
    return float(xy[0]), float(xy[1])


def _naive_error_mm(rgb: np.ndarray, depth: np.ndarray, cell) -> float:
    return float(np.hypot(*np.subtract(centroid_estimate(rgb, depth, cell.camera), cell.bowl_xy))) * 1000


def _ms_per_call(fn, n: int) -> float:
    return latency_ms(fn, n, warmup=1)[0]


def _arm_over_bowl(cell) -> None:
    """The slave's spoon head 10 cm above the rim, over the bowl centre."""
    cell.slave.reset_tcp([*cell.bowl_xy, cell.bowl_shape.floor + cell.bowl_shape.depth + 0.10])


def run(quick: bool) -> list[dict]:
    from workbench.perception.bowl import locate_bowl, perception_error, save_perception_figure
    from workbench.sim.cell import CellConfig, ScoopCell
    from workbench.sim.layout import BOWL_NAMES, NAMED_POSITIONS

    positions = ["s1", "s2", "s5"] if quick else list(NAMED_POSITIONS)
    robust, naive, wrong_colour = [], [], 0
    frame = None
    for bowl in BOWL_NAMES:
        for position in positions:
            with ScoopCell(CellConfig(bowl=bowl, position=position, renderer="tiny", seed=7)) as cell:
                rgb, depth = cell.camera.capture()
                est = locate_bowl(rgb, depth, cell.camera)
                wrong_colour += est.bowl != bowl
                robust.append(perception_error(est, cell) * 1000)
                naive.append(_naive_error_mm(rgb, depth, cell))
                if bowl == "yellow" and position == "s5":
                    n = 10 if quick else 100
                    t_robust = _ms_per_call(lambda: locate_bowl(rgb, depth, cell.camera), n)  # noqa: B023
                    t_naive = _ms_per_call(lambda: centroid_estimate(rgb, depth, cell.camera), n)  # noqa: B023
                if bowl == "yellow" and position == "s1":
                    _arm_over_bowl(cell)
                    frame = cell.camera.capture()
                    occluded = locate_bowl(*frame, cell.camera)
                    occ_robust = perception_error(occluded, cell) * 1000
                    occ_naive = _naive_error_mm(*frame, cell)
                    save_perception_figure(*frame, occluded, cell.camera, EXAMPLE)
    cases = f"{len(positions)} named positions x {len(BOWL_NAMES)} bowls"
    mean, worst, mean0, worst0 = np.mean(robust), np.max(robust), np.mean(naive), np.max(naive)
    notes = (f"high volume, settled, TinyRenderer, Kinect depth noise; detected colour wrong in {wrong_colour} of "
             f"{len(robust)}; baseline: centroid of the back-projected bowl-coloured pixels")
    return [
        {"figure": f"bowl centre error, mean over {cases}", "value": round(mean, 3), "unit": "mm",
         "baseline": round(mean0, 3), "ratio": round(mean0 / mean, 2), "goal": "<= 10 mm",
         "met": bool(mean <= 10.0 and wrong_colour == 0), "notes": notes},
        {"figure": f"bowl centre error, max over {cases}", "value": round(worst, 3), "unit": "mm",
         "baseline": round(worst0, 3), "ratio": round(worst0 / worst, 2), "goal": "<= 10 mm",
         "met": bool(worst <= 10.0), "notes": notes},
        {"figure": "bowl centre error, slave's arm over the bowl (yellow, s1)", "value": round(occ_robust, 3),
         "unit": "mm", "baseline": round(occ_naive, 3), "ratio": round(occ_naive / occ_robust, 2),
         "goal": "<= 10 mm", "met": bool(occ_robust <= 10.0),
         "notes": f"{occluded.pixels} bowl pixels visible, rim coverage {occluded.coverage:.0%}; "
                  f"figure: {EXAMPLE.relative_to(HERE.parent)}"},
        {"figure": "locate_bowl time per 130x130 RGB-D crop", "value": round(t_robust, 2), "unit": "ms",
         "baseline": round(t_naive, 2), "ratio": round(t_robust / t_naive, 2),
         "goal": "<= 33 ms (one Kinect frame at 30 Hz)", "met": bool(t_robust <= 33.0),
         "notes": "median of single calls on one core; baseline: the centroid estimate (ratio = how many times "
                  "slower the robust fit is)"},
    ]
