"""Reproducing the paper's experiments 1-3 and its Table I, with a hybrid row set beside it.

Steps, each resumable (a finished step's outputs are reused when the command is run again):
1. demonstrations: experiment 2's set (every position, bowl x volume) by the scripted operator;
2. planned images: the grid augmentation set (experiment 3);
3. DCAEs: A1 (s1, RGB and depth: experiment 1), A4 (s4), A1A4 (s1+s4: experiment 2's columns),
   A1-A7r (every position + planned images: experiment 3);
4. LSTMs for the six columns of Table I;
5. trials of the learned and hybrid policies at s1 and s4 for each column the paper filled in.

A folder holds one reproduction: `DIR/paper.json` records its scale (all but `workers`, which does not
change a result) and seed, and a rerun with another `--scale` or `--seed` is refused naming the
difference (the steps' own resumes check their inputs too: demonstrations by seed, planned images by
configuration, trials by checkpoint fingerprints).

A cell of the table is ○ when at least half of its trials succeed (at least 5 grains in the spoon
after lift-and-hold), × otherwise, – where the paper did not test it.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

from workbench.errors import UserError
from workbench.resume import describe, differences, normalized

COLUMNS = ("A1-A7r_s1", "A1-A7r_s1s4", "A1-A7r_s4", "A1_s1", "A4_s4", "A1A4_s1s4")
ROWS = ("s1", "s4")
# Table I: which (row, column) cells the paper filled in ("-" elsewhere).
TESTED = {("s1", "A1-A7r_s1"), ("s1", "A1-A7r_s1s4"), ("s1", "A1_s1"), ("s1", "A1A4_s1s4"),
          ("s4", "A1-A7r_s1s4"), ("s4", "A1-A7r_s4"), ("s4", "A4_s4"), ("s4", "A1A4_s1s4")}
PAPER_TABLE = {("s1", "A1-A7r_s1"): "○", ("s1", "A1-A7r_s1s4"): "○", ("s1", "A1_s1"): "○",
               ("s1", "A1A4_s1s4"): "×", ("s4", "A1-A7r_s1s4"): "×", ("s4", "A1-A7r_s4"): "×",
               ("s4", "A4_s4"): "○", ("s4", "A1A4_s1s4"): "×"}


@dataclass(frozen=True)
class Scale:
    """Sizes of a reproduction. `paper` is the paper's; `small` runs in well under an hour on 2 cores."""

    name: str
    repetitions: int  # demonstrations per position x bowl x volume (paper: 5 -> 140)
    grid: int
    poses: int
    rotations: int
    dcae_epochs: int
    lstm_iterations: int
    trials: int
    workers: int = 2

    @staticmethod
    def named(name: str) -> Scale:
        if name == "paper":
            return Scale("paper", repetitions=5, grid=10, poses=45, rotations=3, dcae_epochs=50,
                         lstm_iterations=3000, trials=4)
        if name == "small":
            return Scale("small", repetitions=1, grid=3, poses=6, rotations=3, dcae_epochs=8,
                         lstm_iterations=600, trials=2)
        raise UserError(f"unknown scale {name!r}: use small or paper")


def _symbol(success_rate: float) -> str:
    return "○" if success_rate >= 0.5 else "×"


def format_table(results: dict[tuple[str, str], float], title: str, rates: bool = True) -> list[str]:
    """Markdown rows of Table I from {(row, column): success rate} (`rates`: show them in brackets)."""
    lines = [f"| {title} | " + " | ".join(COLUMNS) + " |", "|---|" + "---|" * len(COLUMNS)]
    for row in ROWS:
        cells = []
        for col in COLUMNS:
            if (row, col) not in TESTED:
                cells.append("–")
            elif (row, col) in results:
                rate = results[(row, col)]
                cells.append(f"{_symbol(rate)} ({100 * rate:.0f} %)" if rates else _symbol(rate))
            else:
                cells.append("?")
        lines.append(f"| position {row} | " + " | ".join(cells) + " |")
    return lines


def write_table(learned: dict, hybrid: dict, out: Path, notes: list[str]) -> Path:
    paper = {k: (1.0 if v == "○" else 0.0) for k, v in PAPER_TABLE.items()}
    lines = ["# Results of scooping using DCAE and LSTM-RNN (Table I, reproduced)", "",
             "Cells: ○ when at least half of the trials succeed (>= 5 grains in the spoon after lifting "
             "5 cm and holding 1 s), × otherwise, – not tested (as in the paper); the success rate in brackets.",
             "", "## Paper", "", *format_table(paper, "paper", rates=False), "", "## Learned (DCAE + LSTM-RNN)", "",
             *format_table(learned, "learned"), "", "## Hybrid (learned, planner fallback)", "",
             *format_table(hybrid, "hybrid"), "", "## Notes", "", *[f"- {n}" for n in notes], ""]
    out.write_text("\n".join(lines))
    return out


class PaperReproduction:
    """Runs the steps into `out_dir` (see the module docstring)."""

    def __init__(self, out_dir: Path, scale: Scale, seed: int = 0, device: str = "auto", gate: str | None = None):
        from workbench.execution.gate import DEFAULT_GATE, check_gate

        self.out = Path(out_dir)
        self.scale, self.seed, self.device = scale, seed, device
        self.gate = check_gate(gate or DEFAULT_GATE)  # the hybrid rows' gate (their case stamps record it)
        self._check_settings()
        self.out.mkdir(parents=True, exist_ok=True)
        self._write_settings()
        self.demos = self.out / "demos.h5"
        self.planned = self.out / "planned.h5"
        self.models = self.out / "models"
        self.models.mkdir(exist_ok=True)

    def settings(self) -> dict:
        """What determines this reproduction's outputs (JSON-normalised): the scale but its workers, the seed."""
        return normalized({"scale": {k: v for k, v in asdict(self.scale).items() if k != "workers"},
                           "seed": self.seed})

    def _check_settings(self) -> None:
        """Refuse a folder made with other settings, or by an older workbench that did not record them."""
        path = self.out / "paper.json"
        if path.is_file():
            try:
                stored = json.loads(path.read_text())
            except ValueError:
                stored = None
            diffs = (differences(stored, self.settings()) if isinstance(stored, dict)
                     else ["paper.json is unreadable"])
        elif any((self.out / name).exists() for name in ("demos.h5", "planned.h5", "models")):
            diffs = ["no paper.json: made by an older workbench"]
        else:
            return
        if diffs:
            raise UserError(f"{self.out} holds a reproduction made with other settings ({describe(diffs)}): use "
                            f"another --out, or the --scale and --seed it was made with")

    def _write_settings(self) -> None:
        tmp = self.out / f"paper.json.{os.getpid()}.tmp"
        tmp.write_text(json.dumps(self.settings(), indent=1))
        os.replace(tmp, self.out / "paper.json")

    def say(self, text: str) -> None:
        print(f"[paper/{self.scale.name}] {text}", flush=True)

    # --- data ----------------------------------------------------------------------------------------
    def collect(self) -> None:
        from tqdm import tqdm

        from workbench.data.collection import collect, experiment_plan

        plan = experiment_plan(2, base_seed=self.seed, repetitions=self.scale.repetitions)
        self.say(f"1/5 demonstrations: {len(plan)} (experiment 2's set) -> {self.demos}")
        summary = collect(plan, self.demos, workers=self.scale.workers, progress=tqdm)
        self.say(summary.format().splitlines()[0])

    def plan_images(self) -> None:
        from workbench.data.plan_dataset import PlanDatasetConfig, run_dataset

        s = self.scale
        self.say(f"2/5 planned images: {s.grid}x{s.grid} cells x {s.poses} poses x {s.rotations} rotations")
        report = run_dataset(PlanDatasetConfig(out=str(self.planned), grid=s.grid, poses=s.poses,
                                               rotations=s.rotations, seed=self.seed), workers=s.workers)
        self.say(f"   {report.get('images_in_file', '?')} images in {self.planned}")

    # --- models ---------------------------------------------------------------------------------------
    def dcae(self, name: str, modality: str = "rgb") -> Path:
        from learners.experiments import parse_experiment
        from learners.jobs import train_dcae_job
        from learners.train import DCAETrainConfig

        out = self.models / f"dcae_{name}_{modality}.pt"
        if out.exists():
            return out
        spec = parse_experiment(f"{name}_s1")
        data = [self.demos] + ([self.planned] if spec.dcae_planner_images else [])
        self.say(f"3/5 DCAE {name} ({modality}) on {', '.join(p.name for p in data)}")
        train_dcae_job(data, spec.dcae_filters(), modality, out,
                       train_config=DCAETrainConfig(epochs=self.scale.dcae_epochs, seed=self.seed, device=self.device),
                       selection=name)
        return out

    def lstm(self, column: str, modality: str = "rgb") -> Path:
        from learners.experiments import parse_experiment
        from learners.jobs import train_lstm_job
        from learners.train import LSTMTrainConfig

        out = self.models / f"lstm_{column}_{modality}.pt"
        if out.exists():
            return out
        spec = parse_experiment(column)
        dcae = self.dcae(column.split("_")[0], modality)
        self.say(f"4/5 LSTM {column} ({modality})")
        train_lstm_job([self.demos], spec.lstm_filters(), dcae, out,
                       train_config=LSTMTrainConfig(iterations=self.scale.lstm_iterations, seed=self.seed,
                                                    device=self.device, threads=1, workers=self.scale.workers),
                       selection=column)
        return out

    # --- trials ---------------------------------------------------------------------------------------
    def trials(self, column: str, policy: str, modality: str = "rgb") -> dict[str, float]:
        from tqdm import tqdm

        from workbench.eval.evaluation import make_cases, run_cases, summarize

        rows = [r for (r, c) in TESTED if c == column]
        lstm = self.lstm(column, modality)
        out = self.out / "trials" / f"{column}_{modality}"
        cases = make_cases([policy], sorted(rows), self.scale.trials, base_seed=self.seed + 77)
        results = run_cases(cases, out, None, lstm, workers=self.scale.workers, progress=tqdm)
        summary = summarize(results)[policy]
        return {row: summary[row]["success_rate"] for row in rows}

    def run(self) -> Path:
        from workbench.execution.gate import gated_name

        self.collect()
        self.plan_images()
        learned, hybrid = {}, {}
        for column in COLUMNS:
            self.say(f"5/5 trials for {column}")
            for row, rate in self.trials(column, "learned").items():
                learned[(row, column)] = rate
            for row, rate in self.trials(column, gated_name("hybrid", self.gate)).items():
                hybrid[(row, column)] = rate
        # Experiment 1: RGB- against depth-DCAE at one position.
        depth = self.trials("A1_s1", "learned", modality="depth")
        notes = [f"scale {self.scale.name}: {self.scale.repetitions * 28} demonstrations, planned grid "
                 f"{self.scale.grid}x{self.scale.grid} x {self.scale.poses} poses x {self.scale.rotations} rotations, "
                 f"DCAE {self.scale.dcae_epochs} epochs, LSTM {self.scale.lstm_iterations} iterations, "
                 f"{self.scale.trials} trials per cell; the hybrid rows with the {self.gate} gate",
                 f"experiment 1, A1_s1 at s1: RGB-DCAE {100 * learned[('s1', 'A1_s1')]:.0f} % against "
                 f"depth-DCAE {100 * depth['s1']:.0f} % success",
                 "reconstruction figures (Fig. 7 layout): models/*_reconstruction.png"]
        table = write_table(learned, hybrid, self.out / "table.md", notes)
        (self.out / "table.json").write_text(json.dumps(
            {"learned": {f"{r}|{c}": v for (r, c), v in learned.items()},
             "hybrid": {f"{r}|{c}": v for (r, c), v in hybrid.items()}, "depth_A1_s1": depth}, indent=1))
        self.say(f"wrote {table}")
        return table
