"""Regenerate the README's result sections from committed result files; never type results by hand.

    python tools/readme.py                        # rewrite README.md's marked sections from docs/results/
    python tools/readme.py --check                # exit 1, naming the section, when README.md is stale
    python tools/readme.py --from runs/demo       # copy a finished demo's small files into docs/results/demo/
    python tools/readme.py --from runs/paper_small   # ... or a finished `experiment paper` folder (either scale)

A marked section is everything between `<!-- results:NAME -->` and `<!-- /results:NAME -->`:

    demo         docs/results/demo/         `workbench demo`: its time, and learned vs hybrid per position
    paper-small  docs/results/paper_small/  `workbench experiment paper --scale small`: Table I
    paper        docs/results/paper/        `workbench experiment paper --scale paper`: Table I at the paper's scale
    paper-phase  docs/results/paper_phase/  the same with `--phase` (the LSTMs with a clock), its own table
    compare      docs/results/compare/NAME/ `workbench compare` runs (`--from runs/X --name NAME`): per policy
                                            over every position, one table per model set
    learners     docs/results/lerobot/comparison/  the paper's LSTM, the force-aware one, ACT and Diffusion Policy on
                                            the same demonstrations: compare folders, rows named by learners.json

    python tools/readme.py --from runs/compare_demo --name demo   # a finished `workbench compare` folder

Each folder holds what `--from` copied (the run's own report files and figures under 300 kB; never
checkpoints, episode files or videos), `provenance.json`: the command, its commit, its time, and where
and when it was copied, and a `README.md` saying what it shows (the run's own; for an `experiment paper`
folder, which writes none, one written here: tests/test_results_of_record.py asks every results folder for
both). Without the folder a section says "not yet regenerated". The default test suite
(tests/test_readme_results.py) fails when the README differs from what this script writes.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import sys
import textwrap
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
RESULTS = ROOT / "docs" / "results"
MAX_FIGURE_BYTES = 300_000  # figures are committed: small ones only
MARK = re.compile(r"(<!-- results:(?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- /results:(?P=name) -->)", re.S)

# What --from copies, by kind of run folder: (relative paths of report files, globs of figures).
KINDS = {
    "demo": (("README.md", "compare/report.md", "compare/results.json", "dcae_eval/dcae_eval.json"),
             ("*.png", "compare/*.png", "dcae_eval/*.png")),
    "paper_small": (("README.md", "table.md", "paper.json"), ("*.png", "*/*.png")),
    "paper": (("README.md", "table.md", "table.json", "results.json", "paper.json", "stages.json", "reproduces.json"),
              ("*.png", "models/*.png")),
    "compare": (("report.md", "results.json", "eval_info.json"), ("*.png",)),
}
# The paper's Fig.-7-style reconstruction figures are results of record: allowed up to this size.
MAX_PAPER_FIGURE_BYTES = 600_000
# What a copied folder shows, for the README.md written into it when the run has none (a demo writes its own).
SHOWS = {
    "paper_small": ("Table I at the small scale", "`workbench experiment paper --scale small`"),
    "paper": ("Table I at the paper's scale", "`workbench experiment paper --scale paper`"),
}


class ReadmeError(Exception):
    """A problem the user fixes: one line naming it and the fix."""


# --- reading a results folder ---------------------------------------------------------------------------
def _provenance(folder: Path) -> dict:
    return json.loads((folder / "provenance.json").read_text())


def _origin(prov: dict) -> str:
    """"`workbench demo --out runs/demo` at commit d94aebd (2026-12-15), 174 s on 2 CPU cores"."""
    runs = prov.get("sessions") or []
    if not runs:
        seconds = prov.get("seconds")
        took = f", {seconds:.0f} s" if isinstance(seconds, (int, float)) else ""
        return f"an older run whose command and commit are unknown (it predates provenance.json){took}"
    first = runs[0]
    command = first.get("command") or "?"
    commit = first.get("commit")
    commit = (commit[:7] + (" with uncommitted changes" if first.get("dirty") else "")) if commit else "unknown"
    if first.get("commit_at_end"):  # a long run outlives commits: the code it imported is the first one's
        commit += f" (HEAD at {first['commit_at_end'][:7]} when it finished)"
    when = (first.get("finished") or "")[:10] or "date unknown"
    seconds = sum(s.get("seconds", 0) for s in runs) or prov.get("seconds")
    took = f", {seconds:.0f} s" if isinstance(seconds, (int, float)) else ""
    if len(runs) > 1:
        took += f" over {len(runs)} sessions (the first {first['seconds']:.0f} s)"
    cores = first.get("cpu_cores")
    on = f" on {cores} CPU cores" if cores else ""
    note = f" ({prov['note']})" if isinstance(prov.get("note"), str) else ""  # e.g. cases reused from another run
    return f"`{command}` at commit {commit} ({when}){took}{on}{note}, {_executor(prov, when)}"


BILATERAL_SINCE = "2026-12-22"  # the day the bilateral executor became the default (docs/execution.md)


def _executor(prov: dict, when: str) -> str:
    """Which executor moved the slave: the provenance's setting, else by date (every run before the bilateral
    executor existed ran through the stiff joint servo)."""
    executor = (prov.get("settings") or {}).get("executor")
    if executor is None:
        executor = "servo" if when < BILATERAL_SINCE else "bilateral"
    if executor == "servo":
        return "through the stiff joint-servo executor (`--executor servo`)"
    return "through the bilateral executor (the default)"


def _prose(text: str) -> str:
    """A paragraph wrapped as the README's are (tables are not)."""
    return textwrap.fill(text, width=105, break_long_words=False, break_on_hyphens=False) + "\n"


def _pct(x: float) -> str:
    return f"{100 * x:.0f} %"


def demo_section(folder: Path, root: Path = ROOT) -> str:
    """The README's demo section from a copied demo folder (or the line saying it is not there yet)."""
    if not (folder / "provenance.json").is_file():
        return _prose("*Not yet regenerated*: no demo results are committed (`docs/results/demo/` is missing). "
                      "After a demo run, `python tools/readme.py --from runs/demo` copies its report, figures and "
                      "provenance there and writes its time and table here.")
    prov = _provenance(folder)
    results = json.loads((folder / "compare" / "results.json").read_text())
    rel = folder.relative_to(root).as_posix()
    lines = [_prose(f"Regenerated from [`{rel}/`]({rel}/README.md), the output of {_origin(prov)}; copied by "
                    f"`python tools/readme.py --from {prov.get('copied_from', '?')}`."),
             "| policy | position | bowl/volume, seed | success | grains/scoop | learned share | fallbacks | "
             "peak force N |", "|---|---|---|---|---|---|---|---|"]
    order = {name: k for k, name in enumerate(("s1", "s2", "s3", "s4", "s5", "s6", "s7"))}
    cases = sorted(results["cases"], key=lambda r: (r["policy"], order.get(r["position"], 99), r["position"],
                                                     r["trial"]))
    for r in cases:
        lines.append(f"| {r['policy']} | {r['position']} | {r['bowl']}/{r['volume']}, {r['seed']} | "
                     f"{'yes' if r['success'] else 'no'} | {r['grains']} | {_pct(r['learned_share'])} | "
                     f"{r['fallbacks']} | {r.get('peak_force', 0):.0f} |")
    for policy, by_pos in sorted(results["summary"].items()):
        s = by_pos["all"]
        lines.append(f"| {policy} | **all** | | {_pct(s['success_rate'])} | {s['grains']:.1f} | "
                     f"{_pct(s['learned_share'])} | {s['fallbacks']} | {s['peak_force']:.0f} |")
    lines += ["", f"The hand-overs and the heatmap: [`{rel}/compare/report.md`]({rel}/compare/report.md)."]
    return "\n".join(lines) + "\n"


def _paper_table_section(folder: Path, root: Path, scale: str) -> str:
    """A Table I section from a copied `experiment paper --scale SCALE` folder (or the line saying it is not there)."""
    if not (folder / "provenance.json").is_file():
        where = folder.relative_to(root) if folder.is_relative_to(root) else folder
        return _prose(f"*Not yet regenerated*: no `experiment paper --scale {scale}` results are committed "
                      f"(`{where.as_posix()}/` is missing). After such a run, `python "
                      f"tools/readme.py --from runs/{folder.name}` copies its table, trials and provenance there "
                      f"and writes them here.")
    prov = _provenance(folder)
    rel = folder.relative_to(root).as_posix()
    stages = prov.get("stages_s") or {}
    cost = f" The stages' wall time summed to {sum(stages.values()) / 60:.0f} min." if stages else ""
    trials = (f" (one row per trial in [`{rel}/results.json`]({rel}/results.json))"
              if (folder / "results.json").is_file() else "")
    table = (folder / "table.md").read_text().strip()
    if table.startswith("# "):  # the file's title: the README's heading says it
        table = table.split("\n", 1)[1].strip()
    table = re.sub(r"^## ", "#### ", table, flags=re.M)  # its sections sit under the README's ### heading
    origin = _prose(f"Regenerated from [`{rel}/table.md`]({rel}/table.md){trials}, the output of {_origin(prov)}."
                    f"{cost}")
    return f"{origin}\n{table}\n"


def paper_small_section(folder: Path, root: Path = ROOT) -> str:
    return _paper_table_section(folder, root, "small")


def paper_section(folder: Path, root: Path = ROOT) -> str:
    """The README's paper-scale Table I from docs/results/paper/ (or the line saying it is not there yet)."""
    return _paper_table_section(folder, root, "paper")


def _interval(s: dict) -> str:
    lo, hi = s["success_ci95"]
    return f"{s['successes']}/{s['trials']} = {_pct(s['success_rate'])} ({100 * lo:.0f}–{100 * hi:.0f} %)"


def _grains_per_success(s: dict, goal: dict) -> str:
    if goal.get("grains_per_success") is None:
        return "–"
    q1, q3 = s["grains_success_iqr"]
    return f"{goal['grains_per_success']:.1f}; {s['grains_success_median']:g} [{q1:g}–{q3:g}]"


def compare_section(folder: Path, root: Path = ROOT) -> str:
    """The README's comparison tables: one per folder of docs/results/compare/ (or the line saying none is)."""
    runs = sorted(d for d in folder.glob("*/") if (d / "provenance.json").is_file()) if folder.is_dir() else []
    if not runs:
        return _prose("*Not yet regenerated*: no comparison is committed (`docs/results/compare/` is empty). After "
                      "a `workbench compare` run, `python tools/readme.py --from runs/X --name NAME` copies its "
                      "report, heatmap and provenance to `docs/results/compare/NAME/` and writes its table here.")
    return comparison_tables(runs, root)


def grid_heldout_section(folder: Path, root: Path = ROOT) -> str:
    """The grid LSTM at held-out positions (docs/results/grid_lstm/heldout/): a comparison's table."""
    if not (folder / "provenance.json").is_file():
        return _prose(f"*Not yet regenerated*: `{folder.relative_to(root).as_posix()}/` holds no comparison.")
    return comparison_tables([folder], root, heading=False)


def comparison_tables(runs: list[Path], root: Path = ROOT, heading: bool = True) -> str:
    """One table per `workbench compare` folder in `runs` (each with results.json, provenance.json)."""
    parts = []
    for run in runs:
        prov = _provenance(run)
        results = json.loads((run / "results.json").read_text())
        rel = run.relative_to(root).as_posix()
        goals = results.get("goals") or {}
        positions = {r["position"] for r in results["cases"]}
        seeds = {r["trial"] for r in results["cases"]}
        # The yield is a yardstick only over enough learned successes (report.MIN_YIELD_SUCCESSES); results written
        # before that rule hold ratios over fewer, which are left out here too.
        from workbench.eval.report import MIN_YIELD_SUCCESSES

        g0 = next(iter(goals.values()), {})
        n_yield = g0.get("learned_successes_at_demonstrated", 0)
        learned_yield = g0.get("learned_grains_at_demonstrated") if n_yield >= MIN_YIELD_SUCCESSES else None
        yield_note = (f"against {learned_yield:.1f} grains per successful learned scoop at the LSTM's demonstrated "
                      f"positions (over {n_yield})" if learned_yield else
                      f"none, {n_yield} successful learned scoop{'' if n_yield == 1 else 's'} at a demonstrated "
                      f"position, fewer than the {MIN_YIELD_SUCCESSES} a ratio needs")
        lines = [f"#### {run.name}", ""] if heading else []
        lines += [_prose(f"Regenerated from [`{rel}/report.md`]({rel}/report.md) ({len(results['cases'])} scoops: "
                        f"{len(positions)} positions x {len(seeds)} seeds, the bowl and volume alternating), the "
                        f"output of {_origin(prov)}. Success: its Wilson 95 % interval; grains per successful scoop: "
                        f"mean; median [IQR]; grains a scoop: the mean over every run, failures included; yield: "
                        f"{yield_note}; reach: cases won / lost against the planner on the same cells and seeds."),
                 "| policy | success | grains per successful scoop | grains a scoop | of the learned yield | "
                 "won / lost vs planner | learned share | hand-overs by reason |", "|---|---|---|---|---|---|---|---|"]
        for policy, by_pos in sorted(results["summary"].items()):
            s, g = by_pos["all"], goals.get(policy, {})
            ratio = "–" if g.get("grains_ratio") is None or learned_yield is None else _pct(g["grains_ratio"])
            reasons = ", ".join(f"{r} {n}" for r, n in s["fallback_reasons"].items()) or "–"
            lines.append(f"| {policy} | {_interval(s)} | {_grains_per_success(s, g)} | {s['grains']:.1f} | {ratio} | "
                         f"{g.get('won_vs_planner', '–')} / {g.get('lost_vs_planner', '–')} | "
                         f"{_pct(s['learned_share'])} | {reasons} |")
        for policy, c in (results.get("payload") or {}).items():
            auroc = "–" if c["auroc"] is None else f"{c['auroc']:.2f}"
            needless = f"{c['needless']} learned success{'' if c['needless'] == 1 else 'es'}"
            lines += ["", _prose(f"The payload check of {policy} against the learned policy's outcome in the same "
                                 f"case: {c['weighed']} scoops weighed, {c['caught']} of the {c['learned_failures']} "
                                 f"learned failures among them sent to the planner, {needless} sent needlessly; "
                                 f"AUROC of the weight for the learned failure {auroc}.").rstrip("\n")]
        if (run / "heatmap.png").is_file():
            lines += ["", f"![success per cell, one panel per policy]({rel}/heatmap.png)"]
        if (run / "grains_heatmap.png").is_file():
            lines += ["", f"Grains per scoop over the grid: [`{rel}/grains_heatmap.png`]({rel}/grains_heatmap.png)."]
        parts.append("\n".join(lines) + "\n")
    return "\n".join(parts)


def learners_section(folder: Path, root: Path = ROOT) -> str:
    """One table of learners compared on the same demonstrations, positions and seeds (issue 31), from the
    `workbench compare` folders under `folder`, each row named by `folder/learners.json` ({"RUN/POLICY": label})."""
    labels_file = folder / "learners.json"
    if not labels_file.is_file():
        return _prose(f"*Not yet regenerated*: `{folder.relative_to(root).as_posix()}/` holds no comparison.")
    labels = json.loads(labels_file.read_text())
    rel = folder.relative_to(root).as_posix()
    lines = ["| learner | success | grains per successful scoop | grains a scoop | peak force N | protective stops | "
             "run |", "|---|---|---|---|---|---|---|"]
    cases = set()
    for key, label in labels.items():
        run, policy = key.rsplit("/", 1)
        results = json.loads((folder / run / "results.json").read_text())
        s, g = results["summary"][policy]["all"], (results.get("goals") or {}).get(policy, {})
        cases |= {(r["position"], r["trial"], r["bowl"], r["volume"], r["seed"]) for r in results["cases"]
                  if r["policy"] == policy}
        lines.append(f"| {label} | {_interval(s)} | {_grains_per_success(s, g)} | {s['grains']:.1f} | "
                     f"{s['peak_force']:.0f} | {s['protective_stops']} | [`{run}`]({rel}/{run}/report.md) |")
    positions = sorted({c[0] for c in cases})
    seeds = len({c[1] for c in cases})
    intro = _prose(f"Regenerated from the `workbench compare` folders under [`{rel}/`]({rel}/README.md) (their "
                   f"provenance.json has each command and commit): every learner at {', '.join(positions)}, the same "
                   f"{seeds} seeds, the bowl and volume alternating; success with its Wilson 95 % interval, grains per "
                   f"successful scoop as mean; median [IQR].")
    return intro + "\n" + "\n".join(lines) + "\n"


SECTIONS = {"demo": lambda: demo_section(RESULTS / "demo"),
            "paper-small": lambda: paper_small_section(RESULTS / "paper_small"),
            "paper": lambda: paper_section(RESULTS / "paper"),
            "paper-phase": lambda: paper_section(RESULTS / "paper_phase"),
            "compare": lambda: compare_section(RESULTS / "compare"),
            "grid-heldout": lambda: grid_heldout_section(RESULTS / "grid_lstm" / "heldout"),
            "learners": lambda: learners_section(RESULTS / "lerobot" / "comparison")}


# --- the README ---------------------------------------------------------------------------------------
def render(text: str) -> str:
    """`text` with every marked section rewritten from docs/results/ (ReadmeError: an unknown section)."""
    def replace(m: re.Match) -> str:
        name = m["name"]
        if name not in SECTIONS:
            raise ReadmeError(f"README.md marks an unknown section results:{name}: use one of {', '.join(SECTIONS)}")
        return m.group(1) + SECTIONS[name]() + m.group(4)
    return MARK.sub(replace, text)


def stale_sections(text: str) -> list[str]:
    """The names of the marked sections whose text differs from what `render` writes."""
    now = {m["name"]: m["body"] for m in MARK.finditer(text)}
    new = {m["name"]: m["body"] for m in MARK.finditer(render(text))}
    return [name for name in now if now[name] != new[name]]


# --- copying a finished run -----------------------------------------------------------------------------
def _kind(run: Path) -> str:
    if (run / "compare" / "results.json").is_file() and (run / "README.md").is_file():
        return "demo"
    if (run / "table.md").is_file() and (run / "paper.json").is_file():
        scale = json.loads((run / "paper.json").read_text()).get("scale")
        name = scale.get("name") if isinstance(scale, dict) else None
        if name not in ("small", "paper"):
            raise ReadmeError(f"--from {run}: paper.json names no known scale (small or paper): rerun it with this "
                              f"workbench")
        return "paper_small" if name == "small" else "paper"
    if (run / "results.json").is_file() and (run / "report.md").is_file() and (run / "provenance.json").is_file():
        sessions = json.loads((run / "provenance.json").read_text()).get("sessions") or [{}]
        if (sessions[0].get("command") or "").startswith("workbench compare"):
            return "compare"
    raise ReadmeError(f"--from {run}: neither a finished demo (README.md, compare/results.json), a finished "
                      f"`experiment paper` folder (table.md, paper.json) nor a finished `workbench compare` folder "
                      f"(report.md, results.json, provenance.json): let the run finish, or give its folder")


def _folder(run: Path, kind: str) -> str:
    """The results folder of a demo or `experiment paper` run: a paper-scale run whose LSTMs depart from the
    paper's (`paper.json`'s "lstm": "phase", "force-aware", ...) gets its own (docs/results/paper_phase/)."""
    if kind != "paper":
        return kind
    lstm = json.loads((run / "paper.json").read_text()).get("lstm")
    return kind if not lstm else f"paper_{lstm.replace('-', '_').replace('+', '_')}"


def copy_run(run: Path, results: Path = RESULTS, name: str | None = None) -> Path:
    """Copy a finished run folder's small files into `results/<kind>/` (a comparison: `results/compare/<name>/`,
    by default the run folder's name), replacing what was there, with provenance.json; returns that folder."""
    sys.path.insert(0, str(ROOT))  # workbench.provenance, when run from a checkout that is not installed
    from workbench.provenance import git_state

    run = Path(run)
    kind = _kind(run)
    reports, figure_globs = KINDS[kind]
    limit = MAX_PAPER_FIGURE_BYTES if kind == "paper" else MAX_FIGURE_BYTES
    if name is not None and kind != "compare":
        raise ReadmeError(f"--name names a comparison's folder under docs/results/compare/; {run} is a {kind} run: "
                          f"leave --name out")
    if name is not None and not re.fullmatch(r"[\w.-]+", name):
        raise ReadmeError(f"--name {name!r}: use letters, digits, '_', '-' or '.' (a folder name)")
    dest = results / "compare" / (name or run.name) if kind == "compare" else results / _folder(run, kind)
    if dest.exists():
        shutil.rmtree(dest)
    copied, skipped = [], []
    for name in reports:
        if (run / name).is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(run / name, dest / name)
            copied.append(name)
    for pattern in figure_globs:
        for fig in sorted(run.glob(pattern)):
            name = fig.relative_to(run).as_posix()
            if fig.stat().st_size > limit:
                skipped.append(f"{name} ({fig.stat().st_size / 1000:.0f} kB > {limit / 1000:.0f} kB)")
                continue
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(fig, dest / name)
            copied.append(name)
    try:
        prov = json.loads((run / "provenance.json").read_text())
    except (OSError, ValueError):
        prov = {"sessions": [], "note": "the run folder has no provenance.json (an older workbench): its command "
                                        "and commit are unknown"}
        finished = re.search(r"Finished in (\d+) s", (run / "README.md").read_text()) if kind == "demo" else None
        if finished:
            prov["seconds"] = float(finished[1])
    prov.update(copied_from=str(run), copied=time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                copied_at_commit=git_state(ROOT)["commit"], files=copied, skipped=skipped)
    dest.mkdir(parents=True, exist_ok=True)
    if kind in SHOWS and "README.md" not in copied:
        (dest / "README.md").write_text(results_readme(kind, prov, dest.name))
        prov["written"] = ["README.md"]
    (dest / "provenance.json").write_text(json.dumps(prov, indent=1) + "\n")
    return dest


def results_readme(kind: str, prov: dict, folder: str) -> str:
    """The README.md of a copied `experiment paper` folder: what it shows, which command and commit made it."""
    title, command = SHOWS[kind]
    section = folder.replace("_", "-")
    if folder != kind:  # a paper-scale run with other LSTMs (`_folder`)
        variant = folder.removeprefix(f"{kind}_")
        title, command = f"{title}, the LSTMs with --{variant}", command[:-1] + f" --{variant}`"
    return (f"# {title}\n\n"
            + _prose(f"What {command} wrote: Table I (`table.md`, `table.json` where the run wrote one), one row "
                     f"per trial (`results.json`), the settings (`paper.json`), each stage's wall time "
                     f"(`stages.json`) and the models' training figures (`models/*.png`; the checkpoints are not "
                     f"copied). The README's section `results:{section}` is regenerated from this folder by "
                     f"`python tools/readme.py`, and docs/paper.md says how to read the table.") + "\n"
            + _prose(f"The output of {_origin(prov)}; copied into docs/results/{folder}/ by `python tools/readme.py "
                     f"--from {prov.get('copied_from', '?')}`, which wrote this file (provenance.json holds the "
                     f"command, commit and machine of every session)."))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python tools/readme.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="only check: exit 1 when a section is stale")
    parser.add_argument("--from", dest="run", type=Path, metavar="DIR",
                        help="first copy a finished run folder (runs/demo, runs/paper_small, runs/paper) into "
                             "docs/results/")
    parser.add_argument("--readme", type=Path, default=README, help="the README to rewrite (default: README.md)")
    parser.add_argument("--name", help="with --from a `workbench compare` folder: its folder under "
                                       "docs/results/compare/ (default: the run folder's name)")
    args = parser.parse_args(argv)
    try:
        if args.name is not None and args.run is None:
            raise ReadmeError("--name goes with --from runs/X (a `workbench compare` folder to copy)")
        if args.run is not None:
            dest = copy_run(args.run, name=args.name)
            print(f"copied {args.run} -> {dest.relative_to(ROOT)}")
        text = args.readme.read_text()
        if args.check:
            stale = stale_sections(text)
            if stale:
                print(f"{args.readme}: sections {', '.join(stale)} differ from docs/results/: run "
                      f"`python tools/readme.py`", file=sys.stderr)
                return 1
            print(f"{args.readme}: every result section is as docs/results/ gives it")
            return 0
        new = render(text)
        if new != text:
            args.readme.write_text(new)
            print(f"rewrote {args.readme}: {', '.join(stale_sections(text))}")
        else:
            print(f"{args.readme}: already up to date")
    except ReadmeError as err:
        print(f"python tools/readme.py: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
