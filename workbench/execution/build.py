"""Building policies from checkpoints: the one place the CLI, the experiments and the examples use."""

from __future__ import annotations

from pathlib import Path

from workbench.errors import UserError
from workbench.execution.learned import DEFAULT_HORIZON_S

POLICIES = ("learned", "planner", "hybrid", "retarget", "lerobot")
# Old names, refused with the new one (results of record made before the rename keep the old name).
RENAMED = {"mixed": "retarget"}


def policy_names() -> tuple[str, ...]:
    """Every policy name `make_policy` builds: POLICIES, then each gated one with its other gates
    ("hybrid-placement", "hybrid-both"; `workbench.execution.gate`)."""
    from workbench.execution.gate import DEFAULT_GATE, GATED_POLICIES, GATES, gated_name

    return POLICIES + tuple(gated_name(p, g) for p in POLICIES if p in GATED_POLICIES for g in GATES
                            if g != DEFAULT_GATE)


# Policies that need a file beside the LSTM besides the checkpoint (hybrid-risk: `workbench eval risk --save`) or
# another checkpoint (lerobot: `--pretrained`, a LeRobot policy): named when asked for, not run by default.
NEEDS_EXTRA = ("hybrid-risk", "lerobot")


def default_policy_names() -> tuple[str, ...]:
    """What `compare` runs by default: every policy but those of NEEDS_EXTRA."""
    return tuple(p for p in policy_names() if p not in NEEDS_EXTRA)


def refuse_renamed(name: str) -> None:
    """UserError naming the new name when `name` is a policy's old one (`RENAMED`)."""
    if name in RENAMED:
        raise UserError(f"the {name} policy is called {RENAMED[name]} now (it retargets a demonstrated scoop to "
                        f"the bowl and runs no LSTM): use {RENAMED[name]}")


def make_policy(name: str, camera, dcae: Path | None = None, lstm: Path | None = None,
                horizon_s: float = DEFAULT_HORIZON_S, persistence: int | None = None, margin: float | None = None,
                bowl: str | None = None, gate: str | None = None, hand_back_patience: int | None = None,
                pretrained: Path | None = None, task: str = ""):
    """A policy by name. `learned` and `hybrid` need the LSTM checkpoint (`dcae` defaults to the one it records);
    `lerobot` (or `lerobot-<type>`, as compare names one) a LeRobot policy's folder, `pretrained=`, and reads the
    language instruction `task` (`workbench.execution.lerobot_policy`).

    The hybrid's gate (`workbench.execution.gate`): `gate=` or the name's suffix ("hybrid-placement"; plain
    "hybrid": confidence); margin, persistence and the watched signals come from the gate file next to the
    LSTM (`workbench eval gate --save`), else the defaults; `margin=` / `persistence=` override them.
    `hand_back_patience`: the hybrid hands a confidence hand-over back after that many calm ticks (None:
    never; measured in benchmarks/hand_back.py).
    """
    from workbench.execution.gate import check_gate, load_settings, split_policy
    from workbench.execution.hybrid import HybridPolicy
    from workbench.execution.learned import LearnedPolicy
    from workbench.execution.planner import PlannerPolicy

    refuse_renamed(name)
    if name == "lerobot" or name.startswith("lerobot-"):
        return _lerobot_policy(name, pretrained, task, horizon_s, gate)
    base, named_gate = split_policy(name)
    if base not in POLICIES:
        raise UserError(f"unknown policy {name!r}: choose one of {', '.join(policy_names())}")
    if gate is not None and named_gate is None:
        raise UserError(f"a gate ({gate}) applies to the hybrid policy, not to {name}: leave --gate out")
    if gate is not None and name != base and check_gate(gate) != named_gate:
        raise UserError(f"policy {name} has the {named_gate} gate, not {gate}: give one of them")
    if hand_back_patience is not None and base != "hybrid":
        raise UserError(f"hand-back applies to the hybrid policy, not to {name}: leave hand_back_patience out")
    if base == "planner":
        return PlannerPolicy(camera, bowl=bowl)
    if lstm is None:
        raise UserError(f"the {name} policy needs an LSTM checkpoint, lstm= (train one with `workbench train lstm`)")
    from learners.predictor import load_predictor

    # MC dropout (8 more passes of the encoder's fully connected head a tick) only where a hybrid's selected
    # gate watches mc_variance: elsewhere nothing reads it. The gate file's fingerprint is checked below.
    watched = load_settings(lstm).signals if base == "hybrid" else None
    predictor = load_predictor(lstm, dcae, threads=1, mc_samples=None if "mc_variance" in (watched or ()) else 0)
    learned = LearnedPolicy(predictor, horizon_s=horizon_s)
    if name == "retarget":  # the demonstrated scoop retargeted to the bowl (workbench.execution.retarget_policy)
        from workbench.execution.retarget_policy import retarget_policy

        return retarget_policy(learned, PlannerPolicy(camera, bowl=bowl), lstm)
    if base == "learned":
        return learned
    settings = load_settings(lstm, predictor.lstm.fingerprint)
    mode = gate or named_gate
    risk = None
    if mode == "risk":
        from workbench.execution.risk_file import load_risk, risk_path

        risk = load_risk(lstm, predictor.lstm.fingerprint)
        if risk is None:
            raise UserError(f"the hybrid's risk gate needs {risk_path(lstm)}: train it on the LSTM's rollouts with "
                            f"`workbench eval risk --lstm {lstm} --rollouts DIR --validation DIR --save`")
    return HybridPolicy(learned, PlannerPolicy(camera, bowl=bowl),
                        persistence=settings.persistence if persistence is None else persistence,
                        margin=settings.margin if margin is None else margin,
                        demonstrated_xy=demonstrated_positions(predictor.lstm.meta),
                        gate=mode, signals=settings.signals, gate_source=settings.source,
                        hand_back_patience=hand_back_patience, risk=risk)


def _lerobot_policy(name: str, pretrained: Path | None, task: str, horizon_s: float, gate: str | None):
    from workbench.execution.lerobot_policy import LeRobotPolicy

    if gate is not None:
        raise UserError(f"a gate ({gate}) applies to the hybrid policy, not to {name}: leave --gate out")
    if pretrained is None:
        raise UserError(f"the {name} policy needs a LeRobot policy, --pretrained DIR (train one with `lerobot-train` "
                        f"on `workbench export lerobot` output)")
    return LeRobotPolicy(pretrained, task=task, horizon_s=horizon_s)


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
