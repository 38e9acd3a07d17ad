"""The learned risk model's file beside an LSTM checkpoint (`lstm.pt` -> `lstm.risk.json`), as the gate settings' is
(`workbench.execution.gate`): where it lives, reading it (tied to the checkpoint's fingerprint), and what of it a
`hybrid-risk` run's stamp records. `workbench eval risk` (`workbench.eval.risk`) writes it."""

from __future__ import annotations

import json
from pathlib import Path

from learners.risk import RiskModel
from workbench.errors import UserError


def risk_path(lstm: str | Path) -> Path:
    """Where the risk model of an LSTM checkpoint lives: beside it, `NAME.risk.json`."""
    return Path(lstm).with_suffix(".risk.json")


def load_risk(lstm: str | Path | None, fingerprint: str | None = None) -> RiskModel | None:
    """The risk model saved beside `lstm` (None when there is none); refused, one line, when it was trained on the
    rollouts of other weights than `fingerprint`."""
    if lstm is None or not risk_path(lstm).exists():
        return None
    path = risk_path(lstm)
    try:
        model = RiskModel.from_dict(json.loads(path.read_text()))
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise UserError(f"{path} is not a readable risk model ({err}): delete it, or train it again with "
                        f"`workbench eval risk --lstm {lstm} ... --save`") from None
    trained = model.info.get("lstm_fingerprint")
    if fingerprint is not None and trained != fingerprint:
        raise UserError(f"{path} was trained on the rollouts of other LSTM weights ({str(trained)[:12]}, not "
                        f"{fingerprint[:12]}): train it again with `workbench eval risk --lstm {lstm} ... --save` "
                        f"or delete it")
    return model


def risk_stamp(lstm, fingerprint: str | None) -> dict:
    """What of the risk model decides a `hybrid-risk` run (for compare's case stamps): its weights' digest and
    threshold. Refused, one line, when the LSTM has none."""
    import hashlib

    model = load_risk(lstm, fingerprint)
    if model is None:
        raise UserError(f"hybrid-risk needs {risk_path(lstm)}: train it on the LSTM's rollouts with "
                        f"`workbench eval risk --lstm {lstm} --rollouts DIR --validation DIR --save`")
    weights = json.dumps([model.mean.tolist(), model.std.tolist(),
                          [[w.tolist(), b.tolist()] for w, b in model.weights]])
    return {"digest": hashlib.sha256(weights.encode()).hexdigest()[:16], "threshold": model.threshold}
