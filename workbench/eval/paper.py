"""Reproducing the paper's experiments 1-3 and its Table I, with a hybrid row set beside it.

Steps, each resumable (a finished step's outputs are reused when the command is run again):
1. demonstrations: experiment 2's set (every position, bowl x volume) by the scripted operator;
2. planned images: the grid augmentation set (experiment 3), over both bowls and both volumes (each
   cell one combination, the paper's 100 x 45 x 3 in total);
3. DCAEs: A1 (s1, RGB and depth: experiment 1), A4 (s4), A1A4 (s1+s4: experiment 2's columns),
   A1-A7r (every position + planned images: experiment 3); docs/paper.md says how each name is read;
4. LSTMs for the six columns of Table I;
5. trials of the learned, hybrid and retarget policies at s1 and s4 for each cell the paper filled in
   (the bowl x volume combinations spread over a cell's trials), and the learned policy with the
   depth-DCAE at s1 (experiment 1).

Outputs: `table.md` (the paper's table, ours, the hybrid and retarget rows, with Wilson 95 % intervals),
`table.json`, `results.json` (one row per trial), `stages.json` (wall time per stage, summed over the
sittings that did the work) and the models' figures (`models/*_reconstruction.png`, `*_loss.png`).

A folder holds one reproduction: `DIR/paper.json` records its scale (all but `workers`, which does not
change a result) and seed, and a rerun with another `--scale` or `--seed` is refused naming the
difference (the steps' own resumes check their inputs too: demonstrations by seed, planned images by
configuration, trials by checkpoint fingerprints).

A cell of the table is ○ when at least half of its trials succeed (at least 5 grains in the spoon
after lift-and-hold), × otherwise, – where the paper did not test it (`workbench.eval.paper_table`: the
cells, table.md, the trial rows counted and compared with the committed ones).
"""

from __future__ import annotations

import json
import logging
import os
import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path

from workbench.errors import UserError
from workbench.eval.paper_table import COLUMNS, TESTED, count_cells, failure_notes, trial_differences, write_table
from workbench.eval.stats import wilson_interval
from workbench.resume import describe, differences, normalized

logger = logging.getLogger(__name__)  # each step's line (`workbench experiment paper` shows them on stdout)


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
                         lstm_iterations=3000, trials=5)
        if name == "small":
            return Scale("small", repetitions=1, grid=3, poses=6, rotations=3, dcae_epochs=8,
                         lstm_iterations=600, trials=2)
        raise UserError(f"unknown scale {name!r}: use small or paper")


# Where each scale's results of record are committed (tools/readme.py copies a finished run there).
COMMITTED = {"paper": "paper", "small": "paper_small"}


class PaperReproduction:
    """Runs the steps into `out_dir` (see the module docstring)."""

    def __init__(self, out_dir: Path, scale: Scale, seed: int = 0, device: str = "auto", gate: str | None = None,
                 force: bool = False, phase: bool = False):
        from workbench.execution.gate import DEFAULT_GATE, check_gate
        from workbench.provenance import git_state

        self.out = Path(out_dir)
        self.scale, self.seed, self.device = scale, seed, device
        self.gate = check_gate(gate or DEFAULT_GATE)  # the hybrid rows' gate (their case stamps record it)
        self.force = force  # force-aware LSTMs (LSTMConfig.force_dim 3) in place of the paper's
        self.phase = phase  # LSTMs with a clock (LSTMConfig.phase_input) in place of the paper's
        self._started = time.perf_counter()  # the session's seconds in provenance.json count from here
        self._code = git_state()  # and its commit is the one it started on
        self._check_settings()
        self.out.mkdir(parents=True, exist_ok=True)
        self._write_settings()
        self.demos = self.out / "demos.h5"
        self.planned = self.out / "planned.h5"
        self.models = self.out / "models"
        self.models.mkdir(exist_ok=True)

    def settings(self) -> dict:
        """What determines this reproduction's outputs (JSON-normalised): the scale but its workers, the seed."""
        settings = {"scale": {k: v for k, v in asdict(self.scale).items() if k != "workers"}, "seed": self.seed}
        departures = [name for name, on in (("force-aware", self.force), ("phase", self.phase)) if on]
        if departures:  # absent for the paper's LSTMs, so folders made before the options stay valid
            settings["lstm"] = "+".join(departures)
        return normalized(settings)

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

    def lstm_name(self) -> str:
        """The learned rows' LSTM in words: the paper's, or what it adds."""
        adds = [what for what, on in (("the contact force in input and output (--force)", self.force),
                                      ("a clock, the steps since the scoop began, as an input (--phase)", self.phase))
                if on]
        return "the paper's LSTM-RNN" + (" with " + " and ".join(adds) if adds else "")

    def titles(self) -> dict[str, str]:
        """The learned row set's heading, naming its LSTM when it is not the paper's."""
        if not (self.force or self.phase):
            return {}
        added = " and ".join(name for name, on in (("force", self.force), ("a clock", self.phase)) if on)
        return {"learned": f"Learned (DCAE + LSTM-RNN with {added}), departing from the paper's method"}

    def departures(self, trials: list[dict]) -> str:
        """The table's note on what every row departs from the paper by. The executor is the trials' own (a trial
        row without one ran before the bilateral executor existed: through the stiff joint servo)."""
        executors = sorted({t.get("executor", "servo") for t in trials})
        how = {"bilateral": "the learned target pushes the master's handle through the force-reflecting bilateral "
                            "controller every physics step, as the demonstrations were made (executor bilateral; the "
                            "paper's slave followed the predicted joints)",
               "servo": "as in the paper, the slave's stiff joint servo steps to each predicted target (executor "
                        "servo, 30 Hz)"}
        execution = "; ".join(how.get(e, f"executor {e}") for e in executors)
        return ("departures from the paper, every row: the DCAE is the paper's (reconstruction only, no bowl-position "
                f"head); the LSTM is {self.lstm_name()}; {execution}; a protective stop (150 N) stands behind every "
                "run")

    def say(self, text: str) -> None:
        logger.info(f"[paper/{self.scale.name}] {text}")

    @contextmanager
    def stage(self, name: str):
        """Add the wall time of the block to ``stages.json[name]`` (summed over sittings: a resumed stage
        that finds its outputs adds ~0 s, so the sum is what the stage cost)."""
        start = time.perf_counter()
        try:
            yield
        finally:
            path = self.out / "stages.json"
            stages = json.loads(path.read_text()) if path.is_file() else {}
            stages[name] = round(stages.get(name, 0.0) + time.perf_counter() - start, 1)
            tmp = path.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_text(json.dumps(stages, indent=1))
            os.replace(tmp, path)

    # --- data ----------------------------------------------------------------------------------------
    def collect(self) -> None:
        from tqdm import tqdm

        from workbench.data.collection import collect, experiment_plan

        plan = experiment_plan(2, base_seed=self.seed, repetitions=self.scale.repetitions)
        self.say(f"1/5 demonstrations: {len(plan)} (experiment 2's set) -> {self.demos}")
        with self.stage("1 demonstrations"):
            summary = collect(plan, self.demos, workers=self.scale.workers, progress=tqdm)
        self.say(summary.format().splitlines()[0])

    def plan_images(self) -> None:
        from workbench.data.plan_config import PlanDatasetConfig
        from workbench.data.plan_dataset import run_dataset

        s = self.scale
        self.say(f"2/5 planned images: {s.grid}x{s.grid} cells x {s.poses} poses x {s.rotations} rotations, "
                 f"both bowls and volumes (one combination a cell)")
        # Both bowls and volumes, as the trials use them: each cell one combination, so the total stays the
        # paper's 100 x 45 x 3 (docs/paper.md).
        with self.stage("2 planned images"):
            report = run_dataset(PlanDatasetConfig(out=str(self.planned), grid=s.grid, poses=s.poses,
                                                   rotations=s.rotations, bowl="both", volume="both",
                                                   seed=self.seed), workers=s.workers)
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
        with self.stage(f"3 DCAE {name} ({modality})"):
            train_dcae_job(data, spec.dcae_filters(), modality, out,
                           train_config=DCAETrainConfig(epochs=self.scale.dcae_epochs, seed=self.seed,
                                                        device=self.device), selection=name)
        return out

    def lstm(self, column: str, modality: str = "rgb") -> Path:
        from learners.configs import LSTMConfig
        from learners.experiments import parse_experiment
        from learners.jobs import train_lstm_job
        from learners.train import LSTMTrainConfig

        variant = ("_force" if self.force else "") + ("_phase" if self.phase else "")
        out = self.models / f"lstm_{column}_{modality}{variant}.pt"
        if out.exists():
            return out
        spec = parse_experiment(column)
        dcae = self.dcae(column.split("_")[0], modality)
        self.say(f"4/5 LSTM {column} ({modality})")
        with self.stage(f"4 LSTM {column} ({modality})"):
            train_lstm_job([self.demos], spec.lstm_filters(), dcae, out,
                           model_config=(LSTMConfig(force_dim=3 if self.force else 0, phase_input=self.phase)
                                         if variant else None),
                           train_config=LSTMTrainConfig(iterations=self.scale.lstm_iterations, seed=self.seed,
                                                        device=self.device, threads=1, workers=self.scale.workers),
                           selection=column)
        return out

    # --- trials ---------------------------------------------------------------------------------------
    def trials(self, column: str, row_sets: dict[str, str], modality: str = "rgb") -> list[dict]:
        """The trial rows in ``column``'s tested cells (run or reused) of each policy of ``row_sets`` ({row set in
        the table: policy}), row set by row set. One run for them all: the policies at a cell share its settle
        (`workbench.eval.evaluation.run_case_group`)."""
        from tqdm import tqdm

        from workbench.eval.evaluation import make_cases, run_cases
        from workbench.execution.loop import LoopConfig

        rows = [r for (r, c) in TESTED if c == column]
        lstm = self.lstm(column, modality)
        out = self.out / "trials" / f"{column}_{modality}"
        cases = make_cases(list(row_sets.values()), sorted(rows), self.scale.trials, base_seed=self.seed + 77)
        with self.stage(f"5 trials {column} ({modality})"):
            results = run_cases(cases, out, None, lstm, workers=self.scale.workers, progress=tqdm)
        return [{"column": column, "modality": modality, "row": r["position"], "position": r["position"],
                 "executor": LoopConfig.executor,
                 "policy": r["policy"], "bowl": r["bowl"], "volume": r["volume"], "seed": r["seed"],
                 "success": bool(r["success"]), "grains": int(r["grains"]),
                 "peak_force": round(float(r.get("peak_force", 0.0)), 2),
                 "protective_stops": int(r.get("protective_stops", 0)),
                 "learned_share": float(r["learned_share"]), "fallbacks": int(r["fallbacks"]), "row_set": row_set}
                for row_set, policy in row_sets.items() for r in results if r["policy"] == policy]

    def policies(self) -> dict[str, str]:
        """{row set in the table: the evaluated policy name}."""
        from workbench.execution.gate import gated_name

        return {"learned": "learned", "hybrid": gated_name("hybrid", self.gate), "retarget": "retarget"}

    def run(self) -> Path:
        self.collect()
        self.plan_images()
        trials: list[dict] = []
        for column in COLUMNS:
            self.say(f"5/5 trials for {column}")
            trials += self.trials(column, self.policies())
        # Experiment 1: RGB- against depth-DCAE at one position.
        trials += self.trials("A1_s1", {"learned (depth)": "learned"}, modality="depth")
        return self.write_outputs(trials)

    def write_outputs(self, trials: list[dict]) -> Path:
        counts = count_cells(trials)
        table = write_table(counts, self.out / "table.md",
                            [*table_notes(self.scale, self.gate, counts), self.departures(trials),
                             *failure_notes(trials, counts)], self.titles())
        (self.out / "table.json").write_text(json.dumps(
            {policy: {f"{r}|{c}": {"successes": k, "trials": n, "success_rate": k / n,
                                   "success_ci95": list(wilson_interval(k, n))} for (r, c), (k, n) in cells.items()}
             for policy, cells in counts.items()}, indent=1))
        (self.out / "results.json").write_text(json.dumps(trials, indent=1))
        self._write_provenance()
        self.say(f"wrote {table}")
        self.check_against_committed(trials)
        return table

    def _write_provenance(self) -> None:
        """provenance.json: this folder's sessions (command, commit, seconds, CPU), its settings, the wall time
        per stage (stages.json, summed over sittings), the GPU and torch."""
        import torch

        from workbench.provenance import append_session

        stages_path = self.out / "stages.json"
        stages = json.loads(stages_path.read_text()) if stages_path.is_file() else {}
        gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
        append_session(self.out, time.perf_counter() - self._started, self._code, settings=self.settings(),
                       gate=self.gate, stages_s=stages, stages_total_s=round(sum(stages.values()), 1),
                       machine={"gpu": gpu, "torch": torch.__version__})

    def check_against_committed(self, trials: list[dict], committed: Path | None = None) -> list[str]:
        """Compare every trial with the committed results of the same settings (docs/results/paper/ for the
        paper scale): same seeds must give the same table. Prints and returns the differences (empty: it
        reproduces), and writes them to DIR/reproduces.json; silent when nothing comparable is committed."""
        from workbench.provenance import CHECKOUT

        committed = committed or CHECKOUT / "docs" / "results" / COMMITTED[self.scale.name]
        try:
            reference = json.loads((committed / "results.json").read_text())
            settings = json.loads((committed / "provenance.json").read_text())["settings"]
        except (OSError, ValueError, KeyError):
            return []
        if differences(settings, self.settings()):
            return []
        differ = trial_differences(reference, trials)
        (self.out / "reproduces.json").write_text(json.dumps(
            {"committed": str(committed), "trials": len(trials), "differences": differ}, indent=1))
        if differ:
            self.say(f"DIFFERS from the committed {committed}: {len(differ)} of {len(trials)} trials, e.g. "
                     + "; ".join(differ[:3]))
        else:
            self.say(f"reproduces the committed {committed}: all {len(trials)} trials identical")
        return differ


def table_notes(scale: Scale, gate: str, counts: dict) -> list[str]:
    """The notes under table.md: the scale, the gate, experiment 1's RGB against depth, where the figures are."""
    depth = counts.get("learned (depth)", {}).get(("s1", "A1_s1"), (0, 0))
    rgb = counts.get("learned", {}).get(("s1", "A1_s1"), (0, 0))
    s = scale
    return [f"scale {s.name}: {s.repetitions * 28} demonstrations, planned grid {s.grid}x{s.grid} x {s.poses} "
            f"poses x {s.rotations} rotations (both bowls and volumes), DCAE {s.dcae_epochs} epochs, LSTM "
            f"{s.lstm_iterations} iterations, {s.trials} trials per cell (the bowl x volume combinations spread "
            f"over them); the hybrid rows with the {gate} gate",
            f"experiment 1, A1_s1 at s1: RGB-DCAE {rgb[0]}/{rgb[1]} against depth-DCAE {depth[0]}/{depth[1]} successes",
            "reconstruction figures (Fig. 7 layout) and loss curves: models/*_reconstruction.png, models/*_loss.png"]
