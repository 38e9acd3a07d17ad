"""Building policies from checkpoints: the one place the CLI, the experiments and the examples use."""

from __future__ import annotations

from pathlib import Path

from workbench.errors import UserError
from workbench.execution.learned import DEFAULT_HORIZON_S

POLICIES = ("learned", "planner", "hybrid")


def make_policy(name: str, camera, dcae: Path | None = None, lstm: Path | None = None,
                horizon_s: float = DEFAULT_HORIZON_S, persistence: int = 3, margin: float | None = None,
                bowl: str | None = None):
    """A policy by name. `learned` and `hybrid` need the LSTM checkpoint (`dcae` defaults to the one it records)."""
    from workbench.execution.hybrid import DEFAULT_MARGIN, HybridPolicy
    from workbench.execution.learned import LearnedPolicy
    from workbench.execution.planner import PlannerPolicy

    if name not in POLICIES:
        raise UserError(f"unknown policy {name!r}: choose one of {', '.join(POLICIES)}")
    if name == "planner":
        return PlannerPolicy(camera, bowl=bowl)
    if lstm is None:
        raise UserError(f"the {name} policy needs an LSTM checkpoint, lstm= (train one with `workbench train lstm`)")
    from learners.predictor import load_predictor

    # MC-dropout off in the loop: novelty and surprise suffice, and 8 extra decoder passes cost ~3 ms a tick.
    predictor = load_predictor(lstm, dcae, threads=1, mc_samples=0)
    learned = LearnedPolicy(predictor, horizon_s=horizon_s)
    if name == "learned":
        return learned
    return HybridPolicy(learned, PlannerPolicy(camera, bowl=bowl), persistence=persistence,
                        margin=DEFAULT_MARGIN if margin is None else margin,
                        demonstrated_xy=demonstrated_positions(predictor.lstm.meta))


def demonstrated_positions(meta: dict) -> list[tuple[float, float]]:
    """Bowl positions (m) of an LSTM's training episodes, from its checkpoint's provenance.

    The recorded `bowl_xy` list ([x, y] per training position, metres) when the checkpoint has it, else
    each position name resolved by `workbench.sim.layout.position_xy` ('xy', a free placement, names no
    place and is skipped).
    """
    from workbench.sim.layout import position_xy

    provenance = meta.get("provenance", {})
    if provenance.get("bowl_xy"):
        return [(float(x), float(y)) for x, y in provenance["bowl_xy"]]
    return [position_xy(name) for name in provenance.get("positions", []) if name != "xy"]
