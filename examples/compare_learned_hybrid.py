"""User story: compare learned with hybrid execution.

Trains a small DCAE + LSTM on demonstrations at s1 (collected here if absent), then runs both
policies at the demonstrated position and at positions never demonstrated, and writes the report,
results and success heatmap.

    python examples/compare_learned_hybrid.py runs/example_compare
"""

from __future__ import annotations

import sys
from pathlib import Path

from tqdm import tqdm

from learners.data import EpisodeFilter
from learners.jobs import train_dcae_job, train_lstm_job
from learners.train import DCAETrainConfig, LSTMTrainConfig
from workbench.data.collection import collect, experiment_plan
from workbench.eval.evaluation import make_cases, run_cases, write_report


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    demos, dcae, lstm = out / "demos.h5", out / "dcae.pt", out / "lstm.pt"
    collect(experiment_plan(1, repetitions=1), demos, workers=2, progress=tqdm)
    everything = [EpisodeFilter()]
    if not dcae.exists():
        train_dcae_job([demos], everything, "rgb", dcae, train_config=DCAETrainConfig(epochs=6))
    if not lstm.exists():
        train_lstm_job([demos], everything, dcae, lstm, train_config=LSTMTrainConfig(iterations=400))
    cases = make_cases(["learned", "hybrid"], ["s1", "s2", "s5", "grid_0_9", "grid_9_0"], trials=1)
    rows = run_cases(cases, out / "compare", None, lstm, workers=2, progress=tqdm)
    summary = write_report(rows, out / "compare")
    for policy, by_pos in sorted(summary.items()):
        print(f"{policy}: {100 * by_pos['all']['success_rate']:.0f} % success, "
              f"learned share {100 * by_pos['all']['learned_share']:.0f} %")
    print(f"wrote {out / 'compare' / 'report.md'} and {out / 'compare' / 'heatmap.png'}")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "runs/example_compare"))
