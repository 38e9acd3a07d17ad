"""The hybrid's gate modes and the gate settings selected for an LSTM checkpoint.

Modes (`GATES`) say what may hand a scoop from the learned policy to the planner before its scoop is over;
the force check and the protective stop hand over in every mode (they are safety, not placement), and so does
the payload check at the learned scoop's end (`workbench.execution.payload`: an empty spoon is scooped again
by the planner):

    confidence  the learned confidence signals alone, through one `learners.confidence.HandoverGate`
                (the default)
    placement   the placement rule alone: at the first tick, a perceived bowl farther than 2 cm from
                every demonstrated position
    both        the two (the hybrid before the modes existed)
    payload     neither: the learned policy scoops to its end, and only the payload check (and safety) hands over
    risk        the learned risk model alone (`learners.risk`, trained on the LSTM's own rollouts by
                `workbench eval risk`, which writes it beside the checkpoint: `lstm.pt` -> `lstm.risk.json`): hands
                over once P(this scoop fails | what it sensed so far) passes the model's calibrated threshold

A policy that gates is named `hybrid` (the default mode) or `hybrid-placement`, `hybrid-both`, `hybrid-payload`,
`hybrid-risk` (`gated_name`, `split_policy`), so a comparison runs the modes side by side as policies of their own.

The gate's margin, persistence and watched signals are selected on validation positions by
`workbench eval gate` (`workbench.eval.gate`), which writes them next to the LSTM checkpoint
(`settings_path`: `lstm.pt` -> `lstm.gate.json`), tied to the checkpoint's fingerprint. `load_settings`
reads them (the defaults, margin 2 and persistence 3 over every signal, when there is no such file).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from workbench.errors import UserError

GATES = ("confidence", "placement", "both", "payload", "risk")
DEFAULT_GATE = "confidence"
GATED_POLICIES = ("hybrid",)  # the policies `gate` applies to
# Thresholds are high quantiles of the signals on held-out demonstrations, fed the true inputs. In
# closed loop the signals run higher even where the policy works: measured 1.0-1.5x at a demonstrated
# position, 3-4x at a bowl far from every demonstration. Without a selection the hand-over needs 2x for 3 ticks.
DEFAULT_MARGIN = 2.0
DEFAULT_PERSISTENCE = 3
# The learned signals a gate may watch (mc_variance: make_policy turns MC dropout on for a gate that watches
# it; the force is the hybrid's own safety check, not a gate signal).
LOOP_SIGNALS = ("novelty", "surprise", "feature_novelty", "ensemble", "mc_variance")
FORMAT = "scoop-workbench/gate"


def split_policy(name: str) -> tuple[str, str | None]:
    """("hybrid", "placement") for "hybrid-placement", ("hybrid", "confidence") for "hybrid", (name, None)
    for a policy without a gate."""
    base, _, gate = name.partition("-")
    if base in GATED_POLICIES:
        if gate and gate not in GATES:
            raise UserError(f"unknown gate {gate!r} in policy {name!r}: use {base}, "
                            + ", ".join(f"{base}-{g}" for g in GATES if g != DEFAULT_GATE))
        return base, gate or DEFAULT_GATE
    return name, None


def gated_name(base: str, gate: str | None) -> str:
    """The policy name of `base` with `gate` ("hybrid" for the default gate)."""
    if gate is None or gate == DEFAULT_GATE:
        return base
    check_gate(gate)
    return f"{base}-{gate}"


def check_gate(gate: str) -> str:
    if gate not in GATES:
        raise UserError(f"unknown gate {gate!r}: use one of {', '.join(GATES)}")
    return gate


@dataclass(frozen=True)
class GateSettings:
    """The confidence gate's parameters and where they came from.

    Attributes:
        margin: a signal counts as low confidence above margin x its calibrated threshold.
        persistence: consecutive low-confidence prediction ticks before the hand-over.
        signals: the signals the gate watches; None: every calibrated signal the predictor emits.
        source: "default" or the gate file's path.
        selected_on: the validation positions the values were chosen on (empty for the defaults).
    """

    margin: float = DEFAULT_MARGIN
    persistence: int = DEFAULT_PERSISTENCE
    signals: tuple[str, ...] | None = None
    source: str = "default"
    selected_on: tuple[str, ...] = field(default=())

    def stamp(self, gate: str) -> dict:
        """What of these settings determines a `gate`-mode run (for a compare case's stamp)."""
        out = {"mode": gate}
        if gate in ("confidence", "both"):
            out.update(margin=self.margin, persistence=self.persistence,
                       signals=None if self.signals is None else list(self.signals))
        return out

    def describe(self) -> str:
        watched = "every learned signal" if self.signals is None else " + ".join(self.signals)
        shown = ", ".join(self.selected_on[:4]) + (", …" if len(self.selected_on) > 4 else "")
        where = ("the defaults (no gate file next to the LSTM: select one with `workbench eval gate`)"
                 if self.source == "default" else
                 f"{self.source}, selected on {len(self.selected_on)} validation positions ({shown})")
        return f"margin {self.margin:g}x, persistence {self.persistence}, watching {watched}; from {where}"


def settings_path(lstm: str | Path) -> Path:
    """Where `workbench eval gate --save` puts the settings of an LSTM checkpoint: beside it, `NAME.gate.json`."""
    return Path(lstm).with_suffix(".gate.json")


def load_settings(lstm: str | Path | None, fingerprint: str | None = None) -> GateSettings:
    """The gate settings of an LSTM checkpoint (the defaults when it has no gate file).

    `fingerprint`: the checkpoint's weight fingerprint; when given, a gate file selected for other
    weights is refused (one line naming the fix).
    """
    if lstm is None:
        return GateSettings()
    path = settings_path(lstm)
    if not path.exists():
        return GateSettings()
    try:
        data = json.loads(path.read_text())
        if data.get("format") != FORMAT:
            raise ValueError("not a gate file")
        settings = GateSettings(margin=float(data["margin"]), persistence=int(data["persistence"]),
                                signals=None if data.get("signals") is None else tuple(data["signals"]),
                                source=str(path), selected_on=tuple(data["validation"]["positions"]))
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise UserError(f"{path} is not a readable gate file ({err}): delete it, or write it again with "
                        f"`workbench eval gate --lstm {lstm} ... --save`") from None
    if fingerprint is not None and data.get("lstm_fingerprint") != fingerprint:
        raise UserError(f"{path} was selected for other LSTM weights ({str(data.get('lstm_fingerprint'))[:12]}, "
                        f"not {fingerprint[:12]}): select again with `workbench eval gate --lstm {lstm} ... --save` "
                        f"or delete it")
    if settings.persistence < 1 or not settings.margin > 0:
        raise UserError(f"{path}: margin {settings.margin} / persistence {settings.persistence} out of range; "
                        f"write it again with `workbench eval gate ... --save`")
    return settings
