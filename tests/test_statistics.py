"""The IQM and its stratified-bootstrap interval against examples worked out by hand."""

import numpy as np
import pytest

from morlnav.evaluate.statistics import format_iqm_ci, iqm, iqm_ci, stratified_bootstrap, stratified_bootstrap_ci


def test_iqm_drops_the_lowest_and_highest_quarter():
    # n = 5: floor(5/4) = 1 dropped at each end -> mean(0.5, 0.6, 0.7) = 0.6, whatever the outliers.
    assert iqm([1.0, 0.1, 0.6, 0.5, 0.7]) == pytest.approx(0.6)
    assert iqm([100.0, -50.0, 0.6, 0.5, 0.7]) == pytest.approx(0.6)
    # n = 8: 2 dropped at each end -> mean(3, 4, 5, 6) = 4.5
    assert iqm([8, 1, 7, 2, 6, 3, 5, 4]) == pytest.approx(4.5)
    # n = 3: floor(3/4) = 0, the plain mean
    assert iqm([0.0, 0.3, 0.9]) == pytest.approx(0.4)
    # tasks pooled: [0, 1] and [0.4, 0.6] -> sorted 0, .4, .6, 1 -> mean(.4, .6)
    assert iqm([[0.0, 1.0], [0.4, 0.6]]) == pytest.approx(0.5)


# Two tasks (stages) of two runs each: A = [0, 1], B = [0.4, 0.6]. A stratified bootstrap
# resamples each task's two runs: A gives (0,0), (0,1), (1,1) with probabilities 1/4, 1/2, 1/4,
# B likewise (.4,.4), (.4,.6), (.6,.6). The IQM of the four pooled scores (the middle two's mean)
# over the nine combinations, worked out by hand:
#   A\B      (.4,.4)  (.4,.6)  (.6,.6)
#   (0,0)     0.2      0.2      0.3
#   (0,1)     0.4      0.5      0.6
#   (1,1)     0.7      0.8      0.8
# so P(0.2) = 3/16, P(0.3) = 1/16, P(0.4) = 2/16, P(0.5) = 4/16, P(0.6) = 2/16, P(0.7) = 1/16,
# P(0.8) = 3/16; the 2.5% and 97.5% points are 0.2 and 0.8.
EXACT = {0.2: 3 / 16, 0.3: 1 / 16, 0.4: 2 / 16, 0.5: 4 / 16, 0.6: 2 / 16, 0.7: 1 / 16, 0.8: 3 / 16}


def test_stratified_bootstrap_distribution_matches_the_enumeration():
    samples = np.round(stratified_bootstrap([[0.0, 1.0], [0.4, 0.6]], reps=40_000, seed=1), 9)
    values, counts = np.unique(samples, return_counts=True)
    assert sorted(values.tolist()) == sorted(EXACT)
    for v, c in zip(values, counts, strict=True):
        assert c / samples.size == pytest.approx(EXACT[round(float(v), 9)], abs=0.01)
    assert samples.mean() == pytest.approx(0.5, abs=0.01)


def test_iqm_ci_hand_worked():
    agg = iqm_ci([[0.0, 1.0], [0.4, 0.6]])
    assert agg == {"iqm": pytest.approx(0.5), "low": pytest.approx(0.2), "high": pytest.approx(0.8), "n": 4}
    # rliable's layout: a runs x tasks array gives the same
    assert iqm_ci(np.array([[0.0, 0.4], [1.0, 0.6]])) == agg
    assert format_iqm_ci(agg, percent=True) == "50.0% [20.0, 80.0]"


def test_stratification_matters():
    # Pooled as one task the four scores can be drawn as three or four zeros (P = 13/256 > 2.5%),
    # so the unstratified interval reaches 0; stratified, A's zeros never displace B's scores.
    assert stratified_bootstrap_ci([[0.0, 1.0, 0.4, 0.6]], reps=20_000)[0] == pytest.approx(0.0)
    assert stratified_bootstrap_ci([[0.0, 1.0], [0.4, 0.6]], reps=20_000)[0] == pytest.approx(0.2)


def test_deterministic_and_degenerate_cases():
    a = iqm_ci([0.91, 0.95, 0.93, 0.97, 0.90], seed=3)
    assert a == iqm_ci([0.91, 0.95, 0.93, 0.97, 0.90], seed=3)
    assert a["low"] <= a["iqm"] <= a["high"]
    assert iqm_ci([0.7]) == {"iqm": 0.7, "low": 0.7, "high": 0.7, "n": 1}
    assert iqm_ci([0.5, 0.5, 0.5]) == {"iqm": 0.5, "low": 0.5, "high": 0.5, "n": 3}


@pytest.mark.parametrize("bad", [[], [[]], [0.5, float("nan")]])
def test_bad_scores(bad):
    with pytest.raises(ValueError, match="scores"):
        iqm_ci(bad)


def test_bad_level_and_reps():
    with pytest.raises(ValueError, match="level"):
        stratified_bootstrap_ci([0.1, 0.2], level=1.0)
    with pytest.raises(ValueError, match="reps"):
        stratified_bootstrap([0.1, 0.2], reps=0)
