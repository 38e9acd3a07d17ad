"""`workbench compare`: learned vs hybrid vs planner over the named positions and the grid."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from workbench.cli import arg_types
from workbench.cli.help import examples
from workbench.cli.learner_options import add_learner, check_learner
from workbench.cli.paths import csv_list, input_file, output_dir
from workbench.cli.safety_options import add_executor, add_force_limit, safety_from_args
from workbench.errors import UserError
from workbench.execution.build import default_policy_names, policy_names, refuse_renamed
from workbench.sim.layout import NAMED_POSITIONS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("compare", help="compare learned / hybrid / planner execution over positions and the grid",
                       description="Run each policy at each position (named and grid cells) for N seeds; write "
                                   "report.md, results.json, eval_info.json (lerobot-eval's fields: n_episodes, seeds, "
                                   "pc_success with its Wilson interval, per-episode rows, eval_s) and heatmap.png. "
                                   "Resumable: a finished run is kept when "
                                   "everything that determines it (policy, checkpoint fingerprints, seed, cell, "
                                   "loop) is unchanged; one with other inputs is refused (or rerun: --overwrite).",
                       **examples("workbench compare --policies learned,hybrid,planner --lstm runs/demo/lstm.pt "
                                  "--positions s1,s2,s5 --grid-step 3 --trials 2 --out runs/compare",
                                  "workbench compare --policies planner --positions s1,grid_3_7 --out runs/planner",
                                  "workbench compare --policies learned,lerobot --lstm runs/demo/lstm.pt --pretrained "
                                  "runs/lerobot/act runs/lerobot/diffusion --positions s1 --seeds 8 --out runs/cmp"
                                  "   # in LeRobot's environment: learned, lerobot-act, lerobot-diffusion"))
    p.add_argument("--policies", default=",".join(default_policy_names()),
                   help=f"comma-separated, of {', '.join(policy_names())} (hybrid: the confidence gate; "
                        f"hybrid-placement, hybrid-both, hybrid-payload, hybrid-risk: the other gates; lerobot: each "
                        f"--pretrained LeRobot policy, named lerobot-<type>; default: all but hybrid-risk, which needs "
                        f"the LSTM's risk model, `workbench eval risk`, and lerobot)")
    p.add_argument("--positions", default=",".join(NAMED_POSITIONS),
                   help="comma-separated named positions and/or grid_I_J cells (default: s1..s7)")
    p.add_argument("--grid-step", type=int, default=0, metavar="K",
                   help="add every K-th grid cell in each direction (1 = all 100 cells; default: none)")
    p.add_argument("--seeds", "--trials", dest="seeds", type=int, default=2, metavar="N",
                   help="independent seeds per policy and position, the same for every policy (default: 2; "
                        "--trials is the old name)")
    p.add_argument("--dcae", type=Path, help="DCAE checkpoint (default: the LSTM's)")
    p.add_argument("--lstm", type=Path, help="LSTM checkpoint (needed for learned and hybrid)")
    p.add_argument("--pretrained", type=Path, nargs="+", metavar="DIR",
                   help="lerobot: LeRobot policies (lerobot-train output folders), each run as lerobot-<its type> "
                        "(lerobot-act, lerobot-diffusion); needs LeRobot's environment (docs/interop.md)")
    p.add_argument("--workers", type=int, default=2, help="parallel processes (default: 2)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local processes, or Ray actors (an optional extra; RAY_ADDRESS for a cluster; default: local)")
    p.add_argument("--cell-per-case", action="store_true",
                   help="build and settle a cell for every scoop instead of once per position and seed, the policies "
                        "forked from it (the same results; for a debugger, or where fork misbehaves; Linux forks)")
    p.add_argument("--seed", type=arg_types.seed, default=0,
                   help="base seed: trial k at the i-th position runs with seed + 1000 k + i (default: 0)")
    add_force_limit(p)
    add_learner(p)
    add_executor(p)
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--rerun", metavar="POLICIES",
                   help="comma-separated policies whose finished cases are run again (after changing a policy's "
                        "code: a case's stamp records its inputs, not the code); their old case files are moved "
                        "to OUT/replaced/TIME/ first, so an interrupted rerun resumes without --rerun")
    p.add_argument("--overwrite", action="store_true",
                   help="rerun the cases of OUT that were run with other inputs (checkpoints, seed, cell, loop) "
                        "instead of refusing")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from workbench.eval.evaluation import grid_positions, make_cases, run_cases, write_report
    from workbench.execution.gate import split_policy
    from workbench.provenance import append_session, git_state
    from workbench.text import plural

    names = policy_names()
    policies = csv_list(args.policies, "--policies", ",".join(names))
    for name in policies:
        refuse_renamed(name)
        if name not in names:
            raise UserError(f"unknown policy {name!r}: choose from {', '.join(names)}")
    policies, pretrained = _lerobot_policies(policies, args.pretrained)
    if any(p != "planner" and p not in pretrained for p in policies) and args.lstm is None:
        raise UserError("learned and hybrid need --lstm LSTM.pt (train one with `workbench train lstm`)")
    for name in ("dcae", "lstm"):
        input_file(getattr(args, name), f"--{name}", f"train it with `workbench train {name}`")
    check_learner(args.learner, args.lstm)
    # With --grid-step the named positions may be left out (--positions ''); otherwise none is no comparison.
    positions = ([t.strip() for t in args.positions.split(",") if t.strip()] if args.grid_step
                 else csv_list(args.positions, "--positions", "s1,s4,grid_3_7"))
    if args.grid_step:
        positions += [p for p in grid_positions(args.grid_step) if p not in positions]
    cases = make_cases(policies, positions, args.seeds, base_seed=args.seed)
    rerun = [] if args.rerun is None else csv_list(args.rerun, "--rerun", "retarget")
    for name in rerun:
        if name not in policies:
            raise UserError(f"--rerun {name}: not among the compared policies ({', '.join(policies)})")
    safety = safety_from_args(args)
    modes = {split_policy(p)[1] for p in policies} - {None}
    notes = _validation_overlap(args.lstm, positions, modes) if modes else []
    output_dir(args.out)
    if rerun:
        moved = _move_aside([c for c in cases if c.policy in rerun], args.out)
        print(f"--rerun: moved {plural(moved, 'finished case')} of {', '.join(rerun)} to {args.out / 'replaced'}")
    print(f"{len(cases)} scoops: {', '.join(policies)} x {plural(len(positions), 'position')} x "
          f"{plural(args.seeds, 'seed')} -> {args.out}")
    for note in notes:
        print(f"note: {note}")
    started, code = time.perf_counter(), git_state()
    rows = run_cases(cases, args.out, args.dcae, args.lstm, workers=args.workers, progress=tqdm,
                     overwrite=args.overwrite, safety=safety, backend=args.backend,
                     executor=args.executor, pretrained=pretrained, share_cells=not args.cell_per_case)
    seconds = time.perf_counter() - started
    summary = write_report(rows, args.out, notes=notes, eval_s=seconds, demonstrated_xy=_demonstrated(args.lstm))
    # The command, its commit and time, one entry per session (a resumed comparison keeps the earlier ones):
    # what docs/results/compare/ cites and the README's comparison section is regenerated from.
    append_session(args.out, seconds, code, workers=args.workers, backend=args.backend, cases=len(cases))
    width = max(len(p) for p in summary)
    for policy, by_pos in sorted(summary.items()):
        s = by_pos["all"]
        lo, hi = s["success_ci95"]
        reasons = ", ".join(f"{r} {n}" for r, n in s["fallback_reasons"].items()) or "none"
        print(f"{policy:{width}s} success {s['successes']}/{s['trials']} = {100 * s['success_rate']:.0f} % "
              f"(95 % {100 * lo:.0f}-{100 * hi:.0f} %)  grains {s['grains']:.1f}  learned share "
              f"{100 * s['learned_share']:.0f} %  fallbacks: {reasons}  peak force {s['peak_force']:.0f} N  "
              f"protective stops {s['protective_stops']}")
    for name in ("report.md", "results.json", "eval_info.json", "heatmap.png"):
        print(f"wrote {args.out / name}")
    return 0


def _lerobot_policies(policies: list[str], folders: list[Path] | None) -> tuple[list[str], dict[str, Path]]:
    """`policies` with "lerobot" replaced by one lerobot-<type> per --pretrained folder, and {that name: folder}."""
    if not folders:
        if "lerobot" in policies:
            raise UserError("the lerobot policy needs --pretrained DIR [DIR ...] (train one with `lerobot-train` on "
                            "`workbench export lerobot` output; docs/interop.md)")
        return policies, {}
    if "lerobot" not in policies:
        raise UserError("--pretrained is for the lerobot policy: add lerobot to --policies, or leave --pretrained out")
    from workbench.execution.lerobot_policy import pretrained_type, require_lerobot

    named: dict[str, Path] = {}
    for folder in folders:
        name = f"lerobot-{pretrained_type(folder)}"
        if name in named:
            raise UserError(f"--pretrained {named[name]} and {folder} are both {name}: compare them in separate --out "
                            f"folders")
        named[name] = folder
    require_lerobot()
    at = policies.index("lerobot")
    return policies[:at] + list(named) + policies[at + 1:], named


def _move_aside(cases: list, out: Path) -> int:
    """Move the finished case files of `cases` to OUT/replaced/TIME/ (kept, not deleted); returns how many."""
    found = [out / "cases" / f"{c.name}.json" for c in cases]
    found = [f for f in found if f.is_file()]
    if found:
        base = out / "replaced" / time.strftime("%Y%m%d-%H%M%S")
        dest, k = base, 0
        while dest.exists():  # two reruns in one second
            k += 1
            dest = base.with_name(f"{base.name}-{k}")
        dest.mkdir(parents=True)
        for f in found:
            f.rename(dest / f.name)
    return len(found)


def _demonstrated(lstm: Path | None) -> list[tuple[float, float]] | None:
    """The LSTM's demonstrated bowl positions (its provenance), where the learned yield is measured."""
    if lstm is None:
        return None
    from learners.checkpoint import read_checkpoint
    from workbench.execution.build import demonstrated_positions

    return demonstrated_positions(read_checkpoint(lstm, "lstm"))


def _validation_overlap(lstm: Path | None, positions: list[str], modes: set[str]) -> list[str]:
    """Which gate settings the hybrids of `modes` run, and a note when they were chosen on positions this comparison
    runs too (then those rows are not an independent test of the gate)."""
    from workbench.execution.gate import load_settings

    lines = []
    if modes & {"confidence", "both"}:
        settings = load_settings(lstm)
        lines.append(f"hybrid confidence gate: {settings.describe()}")
        shared = [p for p in positions if p in settings.selected_on]
        if shared:
            lines.append(f"the gate was selected on {', '.join(shared)}, which this comparison runs too: there the "
                         f"hybrid rows are not an independent test (select on other positions: `workbench eval gate`)")
    if "risk" in modes and lstm is not None:
        from workbench.execution.risk_file import load_risk, risk_path

        model = load_risk(lstm)
        if model is not None:
            lines.append(f"hybrid risk gate: {risk_path(lstm)}, threshold {model.threshold:.3g}")
            fitted = set(model.info.get("training_positions", [])) | set(model.info.get("validation_positions", []))
            shared = [p for p in positions if p in fitted]
            if shared:
                lines.append(f"the risk model was fitted or calibrated on {', '.join(shared)}, which this comparison "
                             f"runs too: there the hybrid-risk rows are not an independent test")
    return lines
