"""The linear probe on synthetic features where the answer is known."""

from __future__ import annotations

import numpy as np
import pytest

from learners.episodes.errors import UserError
from learners.probe import linear_probe


def _grid(n: int = 5, per: int = 12, seed: int = 0):
    rng = np.random.default_rng(seed)
    centres = np.array([(x, y) for x in np.linspace(0.41, 0.59, n) for y in np.linspace(-0.09, 0.09, n)])
    groups = np.repeat(np.arange(len(centres)), per)
    return rng, centres[groups], groups


def test_features_linear_in_the_position_are_probed_to_near_zero_error_on_unseen_positions():
    rng, xy, groups = _grid()
    mixing = rng.normal(size=(2, 10))
    features = xy @ mixing + 0.3 + 1e-4 * rng.normal(size=(len(xy), 10))
    result = linear_probe(features, xy, groups, folds=4)
    assert result.groups == 25 and result.folds == 4
    assert result.median_error < 1e-3  # < 1 mm
    assert result.baseline_median_error > 0.05  # always guessing the mean is several cm off


def test_features_unrelated_to_the_position_do_not_beat_the_mean():
    rng, xy, groups = _grid()
    features = rng.normal(size=(len(xy), 10))
    result = linear_probe(features, xy, groups, folds=4)
    assert result.median_error > 0.8 * result.baseline_median_error


def test_a_probe_never_sees_the_position_it_is_tested_on():
    # One feature equals a per-position code that only memorisation could map to xy: a probe fit with
    # the tested positions would be exact, one fit without them cannot be.
    rng, xy, groups = _grid(n=4, per=6)
    features = np.c_[np.eye(16)[groups], rng.normal(scale=1e-3, size=(len(xy), 1))]
    result = linear_probe(features, xy, groups, folds=4, ridge=1e-6)
    assert result.median_error > 0.5 * result.baseline_median_error


def test_one_bowl_position_is_refused_naming_what_to_add():
    with pytest.raises(UserError, match="at least 2 groups.*plan-dataset"):
        linear_probe(np.zeros((5, 3)), np.zeros((5, 2)), np.zeros(5))


def test_summary_scales_to_centimetres():
    rng, xy, groups = _grid(n=3)
    result = linear_probe(xy @ rng.normal(size=(2, 4)), xy, groups)
    summary = result.summary(100.0, "cm")
    assert summary["unit"] == "cm" and summary["samples"] == len(xy) and summary["groups"] == 9
    assert summary["median"] == pytest.approx(100 * result.median_error)


def test_a_label_the_features_carry_is_named_on_unseen_positions_and_one_they_do_not_is_not():
    rng, xy, groups = _grid()
    labels = (groups % 2).astype(float)  # every other position high, as the planned set deals its volumes
    carried = np.c_[labels + 0.05 * rng.normal(size=len(labels)), rng.normal(size=(len(labels), 9))]
    named = linear_probe(carried, labels, groups, folds=5).label_summary(labels)
    assert named["accuracy"] > 0.95 and named["groups"] == 25
    blind = linear_probe(rng.normal(size=(len(labels), 10)), labels, groups, folds=5).label_summary(labels)
    assert 0.25 < blind["accuracy"] < 0.75  # a coin: the features say nothing of the label
    assert 0.3 < blind["baseline_accuracy"] < 0.7  # the majority label of 13 against 12 positions


def test_a_subset_keeps_the_predictions_of_the_groups_kept():
    rng, xy, groups = _grid(n=3)
    result = linear_probe(rng.normal(size=(len(xy), 4)), xy, groups)
    keep = groups < 2
    part = result.subset(keep)
    assert part.groups == 2 and len(part.errors) == keep.sum()
    assert np.array_equal(part.predictions, result.predictions[keep])
    assert part.median_error == pytest.approx(np.median([np.median(result.errors[groups == g]) for g in (0, 1)]))
    with pytest.raises(UserError, match="keep at least one"):
        result.subset(np.zeros(len(xy), bool))
