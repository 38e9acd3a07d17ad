"""The end-to-end demo (`workbench demo`): teach, plan, learn, execute and compare, on a small default.

1. a few scripted demonstrations at s1 (both bowls, both volumes);
2. a planned augmentation set: a 6x6 grid of bowl positions, each with one bowl/volume combination
   (all four spread over the grid), 10 poses per scoop;
3. a DCAE on the demonstrations + planned images with the paper's 50 epochs, measured by `eval dcae`
   (PSNR, a linear probe of the bowl position on positions the probe was not fit on, reconstructions);
   an LSTM-RNN (and its ensemble) on the demonstrations;
4. learned against hybrid at the demonstrated position and at two it never saw;
5. videos of a learned and a hybrid run; the report, figures and an index in DIR/README.md.
Every step is resumable: rerunning the command reuses what is finished.
"""

from __future__ import annotations

import time
from pathlib import Path

DEMO_POSITIONS = ("s1", "s2", "grid_9_0")  # demonstrated, never demonstrated, far corner of the grid


def run_demo(out: Path, seed: int = 0, workers: int = 2, dcae_epochs: int = 50, lstm_iterations: int = 400,
             device: str = "auto") -> Path:
    from tqdm import tqdm

    from learners.experiments import parse_experiment
    from learners.jobs import train_dcae_job, train_lstm_job
    from learners.train import DCAETrainConfig, LSTMTrainConfig
    from workbench.data.collection import collect, experiment_plan
    from workbench.data.plan_dataset import PlanDatasetConfig, run_dataset
    from workbench.eval.dcae import evaluate_dcae_checkpoint, format_result
    from workbench.eval.evaluation import make_cases, run_cases, write_report

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()

    def say(text: str) -> None:
        print(f"[demo {time.perf_counter() - start:5.0f} s] {text}", flush=True)

    demos, planned = out / "demos.h5", out / "planned.h5"
    say("1/5 scripted bilateral demonstrations at s1 (yellow/green x high/low)")
    print(collect(experiment_plan(1, base_seed=seed, repetitions=1), demos, workers=workers, progress=tqdm).format())

    say("2/5 planned augmentation images: 6x6 grid cells (both bowls, both volumes) x 10 poses")
    run_dataset(PlanDatasetConfig(out=str(planned), grid=6, poses=10, rotations=1, bowl="both", volume="both",
                                  seed=seed), workers=workers)

    spec = parse_experiment("A1r_s1")
    dcae, lstm = out / "dcae.pt", out / "lstm.pt"
    if not dcae.exists():
        say(f"3/5 DCAE on the demonstrations + planned images ({dcae_epochs} epochs)")
        train_dcae_job([demos, planned], spec.dcae_filters(), "rgb", dcae,
                       train_config=DCAETrainConfig(epochs=dcae_epochs, seed=seed, device=device, threads=workers),
                       selection="A1r")
    dcae_eval = out / "dcae_eval"
    if not (dcae_eval / "dcae_eval.json").exists():
        say("   eval dcae: PSNR, bowl-position probe on unseen positions, reconstructions")
        print(format_result(evaluate_dcae_checkpoint(dcae, [planned, demos], dcae_eval)))
    if not lstm.exists():
        say(f"4/5 LSTM-RNN on the demonstrations at s1 ({lstm_iterations} iterations)")
        train_lstm_job([demos], spec.lstm_filters(), dcae, lstm,
                       train_config=LSTMTrainConfig(iterations=lstm_iterations, seed=seed, device=device),
                       selection="A1r_s1")

    say(f"5/5 learned vs hybrid at {', '.join(DEMO_POSITIONS)}")
    compare_dir = out / "compare"
    cases = make_cases(["learned", "hybrid"], list(DEMO_POSITIONS), trials=1, base_seed=seed)
    rows = run_cases(cases, compare_dir, None, lstm, workers=workers, progress=tqdm)
    summary = write_report(rows, compare_dir, title="Demo: learned vs hybrid execution")
    videos = _videos(out, lstm, seed)
    index = _write_index(out, summary, videos, time.perf_counter() - start)
    say(f"done: {index}")
    return index


def _videos(out: Path, lstm: Path, seed: int) -> list[Path]:
    from workbench.execution.build import make_policy
    from workbench.execution.loop import run_episode
    from workbench.sim.cell import CellConfig, ScoopCell
    from workbench.viz.cell_video import RunVideo

    paths = []
    runs = (("learned", {"position": "s1"}, "learned_s1.mp4"), ("hybrid", {"grid_cell": (9, 0)}, "hybrid_grid_9_0.mp4"))
    for policy_name, where, filename in runs:
        path = out / filename
        if path.exists():
            paths.append(path)
            continue
        with ScoopCell(CellConfig(bowl="green", volume="high", seed=seed, **where)) as cell:
            policy = make_policy(policy_name, cell.camera, None, lstm)
            video = RunVideo(path, caption=f"{policy_name} {cell.config.position_name}")
            try:
                result = run_episode(cell, policy, hooks=[video.on_tick])
            finally:
                policy.close()
                video.close()
        result.save_json(path.with_suffix(".json"))
        paths.append(path)
    return paths


def _write_index(out: Path, summary: dict, videos: list[Path], seconds: float) -> Path:
    lines = ["# Scoop Workbench demo", "", f"Finished in {seconds:.0f} s.", "",
             "| policy | success | grains/scoop | learned share | fallbacks |", "|---|---|---|---|---|"]
    for policy, by_pos in sorted(summary.items()):
        s = by_pos["all"]
        lines.append(f"| {policy} | {100 * s['success_rate']:.0f} % | {s['grains']:.1f} | "
                     f"{100 * s['learned_share']:.0f} % | {s['fallbacks']} |")
    lines += ["", "Files:", "- `compare/report.md`, `compare/results.json`, `compare/heatmap.png`: the comparison",
              "- `dcae_reconstruction.png`: originals (top) and reconstructions (bottom), training and held-out",
              "- `dcae_eval/`: `workbench eval dcae` on the planned set and demonstrations: `dcae_eval.json` (PSNR, "
              "linear probes of the bowl position and spoon tip on positions the probe was not fit on), "
              "`reconstructions.png`, `probe.png`",
              "- `dcae_loss.png`, `lstm_loss.png`, `lstm_prediction.png`: training curves",
              "- `demos.h5`, `planned.h5`: the episodes (`workbench dataset info FILE`)",
              *[f"- `{v.name}`: video" for v in videos], ""]
    index = out / "README.md"
    index.write_text("\n".join(lines))
    return index
