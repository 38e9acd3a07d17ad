"""The learned risk signal: causal features, a fit that ranks failing runs above succeeding ones, its file form."""

from __future__ import annotations

import numpy as np
import pytest

from learners.risk import FEATURES, RiskFeatures, RiskModel, calibrate_threshold, fit_risk, run_features
from workbench.errors import UserError
from workbench.eval.roc import auroc

IDX = {name: k for k, name in enumerate(FEATURES)}


def test_features_are_causal_running_extremes():
    features = RiskFeatures(horizon_s=12.0)
    features.start((0.5, 0.0))
    a = features.update(0.0, {"novelty": 0.5}, 2.0, [0.52, 0.0, 0.10])
    b = features.update(6.0, {"novelty": 0.1, "surprise": 0.3}, 1.0, [0.5, 0.0, 0.02])
    c = features.update(12.0, {"novelty": 0.2}, 0.0, [0.5, 0.0, 0.12])
    assert np.isnan(a[IDX["log_surprise"]]) and np.isnan(a[IDX["max_log_surprise"]])  # not emitted yet
    assert c[IDX["max_log_novelty"]] == pytest.approx(np.log(0.5))  # the largest so far, not the latest
    assert c[IDX["max_log_surprise"]] == pytest.approx(np.log(0.3))
    assert c[IDX["min_tip_z"]] == pytest.approx(0.02) and c[IDX["tip_z"]] == pytest.approx(0.12)
    assert a[IDX["tip_offset"]] == pytest.approx(0.02) and c[IDX["offset_at_lowest"]] == pytest.approx(0.0)
    assert c[IDX["max_log_force"]] == pytest.approx(np.log1p(2.0)) and c[IDX["log_force"]] == 0.0
    assert b[IDX["phase"]] == pytest.approx(0.5) and c[IDX["phase_x_min_tip_z"]] == pytest.approx(0.02)


def test_a_fitted_model_ranks_shallow_scoops_above_deep_ones_and_round_trips(scoop_ticks):
    rng = np.random.default_rng(0)
    runs = []
    for k in range(40):
        failed = k % 4 == 0  # shallow and light: passes above the barley
        lowest = rng.uniform(0.022, 0.03) if failed else rng.uniform(0.010, 0.016)
        press = rng.uniform(0.5, 1.5) if failed else rng.uniform(2.0, 6.0)
        runs.append((run_features(scoop_ticks(lowest, press), (0.5, 0.0), 12.0), failed))
    model = fit_risk(runs[:28], hidden=0, l2=1e-2)
    held = runs[28:]
    scores = [model.run_score(x) for x, _ in held]
    assert auroc(scores, [f for _, f in held]) == 1.0
    early = model.probability(held[0][0])[:3]
    assert early.max() < 0.5  # before the spoon is down, a run is at about the base rate (1 in 4)
    again = RiskModel.from_dict(model.to_dict())
    np.testing.assert_allclose(again.probability(held[0][0]), model.probability(held[0][0]))
    assert calibrate_threshold(model, scores, 0.5) == pytest.approx(np.quantile(scores, 0.5))


def test_bad_inputs_are_refused_in_one_line(scoop_ticks):
    x = run_features(scoop_ticks(0.01, 3.0), None, 12.0)
    with pytest.raises(UserError, match="failing and succeeding"):
        fit_risk([(x, False), (x, False)])
    with pytest.raises(UserError, match="no succeeding validation run"):
        calibrate_threshold(None, [])
    d = fit_risk([(x, False), (run_features(scoop_ticks(0.03, 0.5), None, 12.0), True)], iterations=5).to_dict()
    with pytest.raises(UserError, match="other features"):
        RiskModel.from_dict({**d, "features": d["features"][:-1]})
    with pytest.raises(UserError, match="not a risk model"):
        RiskModel.from_dict({**d, "format": "x"})
