"""A trained LSTM judged in closed loop: the learned policy at the positions it was taught at.

A one-step loss says how well the LSTM predicts the recording from the recording; the policy runs on its own
predictions, where "next = now" is a fixed point and a small error compounds. So `train lstm --closed-loop N`
(and this function) runs the learned policy N times at each demonstrated position (bowl and volume
alternating, `workbench.eval.evaluation.make_cases`' seeds), through the default executor, and reports its
success beside the training figures. The cases are ordinary comparison cases (`OUT/cases/`), so a rerun resumes.
"""

from __future__ import annotations

import json
from pathlib import Path

from workbench.errors import UserError
from workbench.eval.report import summarize


def closed_loop_folder(lstm: Path) -> Path:
    """Where `closed_loop_success` writes for checkpoint `lstm`: LSTM_closed_loop/ beside it."""
    lstm = Path(lstm)
    return lstm.with_name(f"{lstm.stem}_closed_loop")


def closed_loop_success(lstm: Path, seeds: int, workers: int = 1, progress=None) -> dict:
    """Run the learned policy `seeds` times at each of the LSTM's demonstrated positions; write and return the
    summary (success with its Wilson 95 % interval, per position, beside the one-step figures of training)."""
    from learners.checkpoint import load_lstm
    from workbench.eval.evaluation import make_cases, run_cases

    if seeds < 1:
        raise UserError(f"--closed-loop must be at least 1 scoop a position (got {seeds}); 0 turns it off")
    loaded = load_lstm(lstm)
    positions = [p for p in loaded.meta.get("provenance", {}).get("positions", []) if p != "xy"]
    if not positions:
        raise UserError(f"{lstm} records no named training position to run at (free placements only): run "
                        f"`workbench compare --policies learned --lstm {lstm} --positions ...` instead")
    out = closed_loop_folder(lstm)
    rows = run_cases(make_cases(["learned"], positions, seeds), out, None, Path(lstm), workers=workers,
                     progress=progress)
    training = loaded.meta.get("training", {})
    history = training.get("history", {})
    figures = summarize(rows)["learned"]  # the comparison's own figures of these cases, per position and "all"

    def block(f: dict) -> dict:
        return {"success": f["successes"], "n": f["trials"], "wilson95": f["success_ci95"],
                "protective_stops": f["protective_stops"], "peak_force": f["peak_force"]}

    summary = {"lstm": str(lstm), "one_step_joint_mae_rad": training.get("one_step_joint_mae_rad"),
               "final_held_out_loss": (history.get("held_out_loss") or [None])[-1],
               "closed_loop": block(figures["all"]),
               "by_position": {p: block(figures[p]) for p in positions}}
    (out / "closed_loop.json").write_text(json.dumps(summary, indent=1))
    return summary


def format_summary(summary: dict) -> str:
    """One line: closed-loop success and its interval beside the one-step error."""
    c = summary["closed_loop"]
    lo, hi = c["wilson95"]
    where = ", ".join(f"{p} {b['success']}/{b['n']}" for p, b in summary["by_position"].items())
    mae = summary["one_step_joint_mae_rad"]
    one_step = f"; one-step joint error {mae:.4f} rad" if mae is not None else ""
    return (f"closed loop: {c['success']}/{c['n']} scoops succeed (Wilson 95 % {lo:.0%}-{hi:.0%}; {where}), "
            f"{c['protective_stops']} protective stops, peak {c['peak_force']:.0f} N{one_step}")
