"""The end-to-end demo (`workbench demo`): teach, plan, learn, execute and compare, on a small default.

1. a few scripted demonstrations at s1 (both bowls, both volumes);
2. a planned augmentation set: a 6x6 grid of bowl positions, each with one bowl/volume combination
   (all four spread over the grid), 10 poses per scoop; and a 3x3 probe set between its cells;
3. a DCAE on the demonstrations + planned images with the paper's 50 epochs and the bowl-position
   objective, measured by `eval dcae` (PSNR, a linear probe of the bowl position on positions neither the
   probe nor the DCAE trained on, reconstructions);
   an LSTM-RNN (and its ensemble) on the demonstrations, with a clock input and the contact force predicted;
4. learned against hybrid at the demonstrated position and at two it never saw, and the learned policy at the
   demonstrated position over every bowl x volume;
5. videos of a learned and a hybrid run; the report, figures and an index in DIR/README.md.
Every step is resumable: rerunning the command reuses what is finished.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

from learners.configs import LSTMConfig

logger = logging.getLogger(__name__)  # each step's line (`workbench demo` shows them on stdout)

DEMO_POSITIONS = ("s1", "s2", "grid_9_0")  # demonstrated, never demonstrated, far corner of the grid
TAUGHT_TRIALS = 4  # the learned policy's seeds at s1, one per bowl x volume
# The demo's LSTM: `train lstm --phase --force --force-output-only --scheduled-sampling 0.5` (a clock; the contact
# force predicted, not read; trained on its own predictions: on the demo's data 20/20 at s1 against 17/20 without,
# screening seeds, docs/results/execution/levers/demo_phfoss).
DEMO_LSTM = LSTMConfig(phase_input=True, force_dim=3, force_input=False)
DEMO_SCHEDULED_SAMPLING = 0.5


def run_demo(out: Path, seed: int = 0, workers: int = 2, dcae_epochs: int = 50, lstm_iterations: int = 3000,
             device: str = "auto", gate: str | None = None) -> Path:
    from tqdm import tqdm

    from learners.configs import RECOMMENDED_POSITION_WEIGHT
    from learners.experiments import parse_experiment
    from learners.jobs import train_dcae_job, train_lstm_job
    from learners.train import DCAETrainConfig, LSTMTrainConfig
    from workbench.cores import free_cores
    from workbench.data.collection import collect, experiment_plan
    from workbench.data.plan_config import PlanDatasetConfig
    from workbench.data.plan_dataset import run_dataset
    from workbench.eval.dcae import evaluate_dcae_checkpoint, format_result
    from workbench.eval.evaluation import make_cases, run_cases, write_report
    from workbench.execution.gate import gated_name
    from workbench.provenance import git_state

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    start, code = time.perf_counter(), git_state()

    def say(text: str) -> None:
        logger.info(f"[demo {time.perf_counter() - start:5.0f} s] {text}")

    demos, planned = out / "demos.h5", out / "planned.h5"
    say("1/5 scripted bilateral demonstrations at s1 (yellow/green x high/low)")
    logger.info(collect(experiment_plan(1, base_seed=seed, repetitions=1), demos, workers=workers,
                        progress=tqdm).format())

    say("2/5 planned augmentation images: 6x6 grid cells (both bowls, both volumes) x 10 poses")
    run_dataset(PlanDatasetConfig(out=str(planned), grid=6, poses=10, rotations=1, bowl="both", volume="both",
                                  seed=seed), workers=workers)

    # The DCAE learns the bowl's position from its training crops' labels, so its probe is fair only at positions
    # it never trained on: a 3x3 grid's cells lie between the 6x6 grid's (~5 poses each, ~20 s).
    probe_set = out / "probe.h5"
    say("   probe set: 3x3 grid cells between the 6x6 grid's, for eval dcae only (the DCAE never sees them)")
    run_dataset(PlanDatasetConfig(out=str(probe_set), grid=3, poses=5, rotations=1, bowl="both", volume="both",
                                  seed=seed + 1), workers=workers)

    spec = parse_experiment("A1r_s1")
    dcae, lstm = out / "dcae.pt", out / "lstm.pt"
    if not dcae.exists():
        say(f"3/5 DCAE on the demonstrations + planned images ({dcae_epochs} epochs)")
        train_dcae_job([demos, planned], spec.dcae_filters(), "rgb", dcae,
                       train_config=DCAETrainConfig(epochs=dcae_epochs, seed=seed, device=device,
                                                    position_weight=RECOMMENDED_POSITION_WEIGHT,
                                                    threads=free_cores()[1]),
                       selection="A1r")
    else:  # a rerun says what it reuses instead of skipping a step silently
        say(f"3/5 DCAE: reusing {dcae} (delete it to train again)")
    dcae_eval = out / "dcae_eval"
    if not (dcae_eval / "dcae_eval.json").exists():
        say("   eval dcae: PSNR, bowl-position probe on unseen positions, reconstructions")
        logger.info(format_result(evaluate_dcae_checkpoint(dcae, [planned, demos, probe_set], dcae_eval)))
    if not lstm.exists():
        say(f"4/5 LSTM-RNN on the demonstrations at s1 ({lstm_iterations} iterations; with a clock, predicting the "
            f"contact force, trained on its own predictions)")
        # The demo's departures from the paper's LSTM, each measured (docs/learners.md, "Executing the learned skill
        # where it was taught"): a clock input (steps since the scoop began; without it the closed loop settles in the
        # bowl) and the contact force predicted, not read, which the executor's hand pushes against; and a training
        # departure, scheduled sampling (its own predictions among its inputs).
        train_lstm_job([demos], spec.lstm_filters(), dcae, lstm, model_config=DEMO_LSTM,
                       train_config=LSTMTrainConfig(iterations=lstm_iterations, seed=seed, device=device,
                                                    threads=1, workers=workers,
                                                    scheduled_sampling=DEMO_SCHEDULED_SAMPLING),
                       selection="A1r_s1")
    else:
        say(f"4/5 LSTM-RNN: reusing {lstm} (delete it to train again)")

    say(f"5/5 learned vs hybrid at {', '.join(DEMO_POSITIONS)}; learned at s1 over {TAUGHT_TRIALS} seeds")
    compare_dir = out / "compare"
    hybrid = gated_name("hybrid", gate)  # "hybrid" with the default (confidence) gate
    # The learned policy where it was taught, over every bowl x volume (the first of them is the table's s1 case).
    cases = (make_cases(["learned", hybrid], list(DEMO_POSITIONS), trials=1, base_seed=seed)
             + make_cases(["learned"], ["s1"], trials=TAUGHT_TRIALS, base_seed=seed)[1:])
    rows = run_cases(cases, compare_dir, None, lstm, workers=workers, progress=tqdm)
    summary = write_report(rows, compare_dir, title="Demo: learned vs hybrid execution")
    say(f"   wrote {compare_dir / 'report.md'}; videos of two of its runs next")
    videos = _videos(out, lstm, cases, rows, say, hybrid)
    index = _write_index(out, summary, videos, time.perf_counter() - start, code)
    say(f"done: {index}")
    return index


VIDEO_CASES = (("learned", "s1"), ("hybrid", "grid_9_0"))  # the demonstrated position; the far corner


def _videos(out: Path, lstm: Path, cases: list, rows: list[dict], say,
            hybrid: str = "hybrid") -> list[tuple[Path, str]]:
    """Videos of two of the report's own runs: the very case (policy, position, bowl, volume, seed, loop)
    played again with a camera attached, so `learned_s1.mp4` is the report's learned s1 row. Returns
    (video, what it shows) pairs; a replay whose outcome differs from the report's row says so."""
    from dataclasses import asdict

    from workbench.execution.build import make_policy
    from workbench.execution.learned import DEFAULT_HORIZON_S
    from workbench.execution.loop import LoopConfig, run_episode
    from workbench.sim.cell import CellConfig, ScoopCell
    from workbench.sim.safety import SafetyConfig
    from workbench.viz.cell_video import RunVideo

    loop = LoopConfig(safety=SafetyConfig())  # as run_cases ran the report's cases
    videos = []
    for k, (policy_name, position) in enumerate(VIDEO_CASES):
        policy_name = hybrid if policy_name == "hybrid" else policy_name
        case = next(c for c in cases if (c.policy, c.position) == (policy_name, position))
        row = report_row(rows, case)
        path = out / f"{policy_name}_{position}.mp4"
        log = path.with_suffix(".json")
        what = f"{policy_name} at {position}, {case.bowl}/{case.volume}, seed {case.seed}"
        if path.exists() and _logged_case(log) == asdict(case):  # an older demo filmed another cell
            videos.append((path, _describe(what, _logged_outcome(log), row)))
            continue
        say(f"   video {k + 1}/{len(VIDEO_CASES)}: {path.name}, the report's {what} run again with a camera "
            f"(~30 s; rendering the third-person view is most of it)")
        with ScoopCell(CellConfig(**case.cell_kwargs())) as cell:
            policy = make_policy(policy_name, cell.camera, None, lstm, horizon_s=DEFAULT_HORIZON_S)
            video = RunVideo(path, caption=f"{policy_name} {position} {case.bowl}/{case.volume} seed {case.seed}",
                             progress_s=loop.max_seconds)
            try:
                result = run_episode(cell, policy, loop, hooks=[video.on_tick])
            finally:
                policy.close()
                video.close()
        result.info["case"] = asdict(case)
        result.save_json(log)
        outcome = {"success": result.outcome.success, "grains": result.outcome.in_spoon}
        videos.append((path, _describe(what, outcome, row)))
    return videos


def report_row(rows: list[dict], case) -> dict:
    """The report's row of `case` itself: its policy, position and trial (the demo runs the learned policy at s1
    over several trials, so policy and position alone name several rows)."""
    return next(r for r in rows if (r["policy"], r["position"], r["trial"]) == (case.policy, case.position, case.trial))


def _logged_case(log: Path) -> dict | None:
    import json

    try:
        return json.loads(log.read_text()).get("info", {}).get("case")
    except (OSError, ValueError, AttributeError):
        return None


def _logged_outcome(log: Path) -> dict:
    import json

    outcome = json.loads(log.read_text())["outcome"]
    return {"success": outcome["success"], "grains": outcome["in_spoon"]}


def _describe(what: str, outcome: dict, row: dict) -> str:
    """A video's line in the index: the case, its outcome, and whether it is the report's."""
    got = f"{'success' if outcome['success'] else 'failure'}, {outcome['grains']} grains"
    if (outcome["success"], outcome["grains"]) == (row["success"], row["grains"]):
        return f"{what}: the report's run ({got})"
    report = f"{'success' if row['success'] else 'failure'}, {row['grains']} grains"
    return f"{what}: the report's case run again, with another outcome ({got}; the report: {report})"


def _write_index(out: Path, summary: dict, videos: list[tuple[Path, str]], seconds: float,
                 code: dict | None = None) -> Path:
    from workbench.data.shards import parts_note
    from workbench.provenance import append_session

    sessions = append_session(out, seconds, code)
    if len(sessions) == 1:
        finished = f"Finished in {seconds:.0f} s."
    else:
        total = sum(s["seconds"] for s in sessions)
        finished = (f"Finished in {total:.0f} s over {len(sessions)} sessions: the first took "
                    f"{sessions[0]['seconds']:.0f} s; this one resumed from the finished steps and took "
                    f"{seconds:.0f} s.")
    lines = ["# Scoop Workbench demo", "", finished, "",
             "| policy | success | by position (successes/seeds) | grains/scoop | learned share | fallbacks |",
             "|---|---|---|---|---|---|"]
    for policy, by_pos in sorted(summary.items()):
        s = by_pos["all"]
        positions = ", ".join(f"{pos} {f['successes']}/{f['trials']}" for pos, f in by_pos.items() if pos != "all")
        lines.append(f"| {policy} | {100 * s['success_rate']:.0f} % | {positions} | {s['grains']:.1f} | "
                     f"{100 * s['learned_share']:.0f} % | {s['fallbacks']} |")
    lines += ["", "Files:", "- `compare/report.md`, `compare/results.json`, `compare/heatmap.png`: the comparison",
              "- `dcae_reconstruction.png`: originals (top) and reconstructions (bottom) of the demo's DCAE "
              "(`dcae.pt`), training and held-out crops, each row labelled with its PSNR",
              "- `dcae_eval/`: `workbench eval dcae` on the planned set and demonstrations: `dcae_eval.json` (PSNR, "
              "linear probes of the bowl position and spoon tip on positions the probe was not fit on), "
              "`reconstructions.png`, `probe.png`",
              "- `dcae_loss.png`, `lstm_loss.png`, `lstm_prediction.png`: training curves",
              "- `demos.h5`, `planned.h5`: the episodes (`workbench dataset info FILE`, "
              "`workbench dataset video FILE --episode N --out EP.mp4`)",
              *[f"- `{path.name}`: video of {what}; the bar is the slave's contact force, low-passed as the "
                f"protective stop sees it" for path, what in videos]]
    notes = [note for note in (parts_note(out / "demos.h5", flag=False), parts_note(out / "planned.h5", flag=False))
             if note]
    lines += [f"- {note}" for note in notes] + [""]
    index = out / "README.md"
    index.write_text("\n".join(lines))
    return index
