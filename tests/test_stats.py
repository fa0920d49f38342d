"""flock.stats: IQM, percentile-bootstrap intervals and the probability of improvement, checked by hand."""

from __future__ import annotations

import inspect
import math

import numpy as np
import pytest
from scipy import stats as sps

from flock import stats

# -- IQM --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("x", "expected"),
    [
        ([1, 2, 3, 4, 5, 6, 7, 8], 4.5),  # 2 cut from each end: mean of 3, 4, 5, 6
        ([0, 0, 1, 100], 0.5),  # 1 cut from each end: mean of 0, 1
        ([5, 1, 4, 2, 3, 100], 3.5),  # unsorted; the 1 and the 100 go: mean of 2, 3, 4, 5
        ([0.9, 0.95, 0.97, 0.99, 1.0], 0.97),  # five seeds: 1 cut from each end
        ([1, 2, 9], 4.0),  # fewer than four: nothing is cut, the IQM is the mean
        ([7.0], 7.0),
    ],
)
def test_iqm_by_hand(x, expected):
    assert stats.iqm(x) == pytest.approx(expected)


def test_iqm_is_scipy_trim_mean():
    rng = np.random.default_rng(3)
    for n in (2, 5, 10, 17, 100):
        x = rng.normal(size=n)
        assert stats.iqm(x) == pytest.approx(sps.trim_mean(x, 0.25))
    c = rng.normal(size=(7, 4))
    np.testing.assert_allclose(stats.iqm(c, axis=0), sps.trim_mean(c, 0.25, axis=0))


def test_iqm_ignores_outliers_where_the_mean_does_not():
    x = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, -1000.0]
    assert stats.iqm(x) == 1.0
    assert np.mean(x) < 0


# -- probability of improvement ----------------------------------------------------------------


def test_poi_by_hand():
    assert stats.probability_of_improvement([1, 2, 3], [0, 0, 0]) == 1.0
    assert stats.probability_of_improvement([0, 0, 0], [1, 2, 3]) == 0.0
    assert stats.probability_of_improvement([1, 2, 3], [1, 2, 3]) == 0.5  # identical samples
    assert stats.probability_of_improvement([4, 4], [4, 4, 4]) == 0.5  # all ties count 1/2
    # pairs of [1, 2] and [2, 3]: 1<2, 1<3, 2=2 (1/2), 2<3 -> 0.5 / 4
    assert stats.probability_of_improvement([1, 2], [2, 3]) == 0.125
    # 3 against [1, 3, 5]: wins once, ties once, loses once -> 1.5 / 3
    assert stats.probability_of_improvement([3], [1, 3, 5]) == 0.5


def test_poi_is_mann_whitney_u_over_pairs_and_complementary():
    rng = np.random.default_rng(5)
    x = rng.integers(0, 6, size=7).astype(float)  # ties on purpose
    y = rng.integers(0, 6, size=4).astype(float)
    u = sps.mannwhitneyu(x, y).statistic
    p = stats.probability_of_improvement(x, y)
    assert p == pytest.approx(u / (len(x) * len(y)))
    assert p + stats.probability_of_improvement(y, x) == pytest.approx(1.0)


# -- bootstrap intervals ------------------------------------------------------------------------


def test_bootstrap_ci_of_two_values_by_hand():
    # resampled means of [0, 1]: 0 (1/4), 0.5 (1/2), 1 (1/4); the 2.5% and 97.5% points are 0 and 1
    assert stats.bootstrap_ci([0.0, 1.0], np.mean) == (0.0, 1.0)


def test_bootstrap_ci_of_four_values_by_hand():
    # resampled mean of [0, 0, 0, 1] is k/4, k ~ Binomial(4, 1/4): P(k = 0) = 0.32 > 2.5%, so the low
    # end is 0; P(k <= 2) = 0.949 < 97.5% <= P(k <= 3) = 0.996, so the high end is 3/4.
    assert stats.bootstrap_ci([0.0, 0.0, 0.0, 1.0], np.mean) == (0.0, 0.75)


def test_bootstrap_ci_contains_the_iqm_and_is_inside_the_data():
    x = [0.91, 0.93, 0.97, 0.98, 0.985, 0.99, 1.0]
    low, high = stats.bootstrap_ci(x)
    assert min(x) <= low < stats.iqm(x) < high <= max(x)


def test_bootstrap_ci_narrows_with_more_seeds():
    rng = np.random.default_rng(0)
    few, many = rng.normal(size=5), rng.normal(size=200)
    w_few = np.subtract(*stats.bootstrap_ci(few)[::-1])
    w_many = np.subtract(*stats.bootstrap_ci(many)[::-1])
    assert w_many < w_few / 2


def test_bootstrap_ci_is_reproducible_and_seeded():
    x = np.random.default_rng(1).normal(size=9)
    a = stats.bootstrap_ci(x)
    assert stats.bootstrap_ci(x) == a  # the same numbers give the same interval
    assert stats.bootstrap_ci(x, seed=1) != a  # the generator seed is what fixes it
    assert stats.bootstrap_ci(x, n_resamples=2000) != a


def test_bootstrap_ci_is_scipys_percentile_interval():
    x = np.array([0.2, 0.5, 0.4, 0.9, 0.7, 0.1])
    res = sps.bootstrap(
        (x,),
        lambda s, axis: sps.trim_mean(s, 0.25, axis=axis),
        method="percentile",
        n_resamples=10_000,
        **{
            "rng"
            if "rng" in inspect.signature(sps.bootstrap).parameters
            else "random_state": np.random.default_rng(0)
        },
    )
    assert stats.bootstrap_ci(x) == pytest.approx((res.confidence_interval.low, res.confidence_interval.high))


def test_degenerate_and_undefined_intervals():
    assert all(math.isnan(v) for v in stats.bootstrap_ci([0.9]))  # one seed: undefined
    assert all(math.isnan(v) for v in stats.bootstrap_ci([]))
    low, high = stats.bootstrap_ci([0.97, 0.97, 0.97])  # all equal: [x, x], not NaN
    assert low == high == stats.iqm([0.97, 0.97, 0.97]) == pytest.approx(0.97)
    assert stats.bootstrap_ci([2.0, 2.0], np.mean) == (2.0, 2.0)


def test_non_finite_values_are_refused():
    with pytest.raises(ValueError, match="finite"):
        stats.bootstrap_ci([0.9, float("nan"), 1.0])
    with pytest.raises(ValueError, match="finite"):
        stats.probability_of_improvement([1.0], [float("inf")])


def test_poi_ci():
    # every pair ordered the same way: every resample gives 1, the interval is [1, 1]
    assert stats.poi_ci([1, 2, 3], [0, 0, 0]) == (1.0, 1.0)
    # y constant, x = [0, 1] resampled: P = 0 (1/4), 1/2 (1/2), 1 (1/4) -> [0, 1]
    assert stats.poi_ci([0.0, 1.0], [0.5, 0.5]) == (0.0, 1.0)
    low, high = stats.poi_ci([1, 2, 3, 4, 5], [1, 2, 3, 4, 5])
    assert low < 0.5 < high  # identical samples: within noise
    assert all(math.isnan(v) for v in stats.poi_ci([1.0], [0.0, 1.0]))  # one seed on a side
    x, y = np.arange(6.0), np.arange(6.0) + 0.5
    assert stats.poi_ci(x, y) == stats.poi_ci(x, y)  # reproducible


def test_compare_runs_verdict():
    clear = stats.compare_runs([0.99, 0.995, 0.98, 0.985, 0.99], [0.90, 0.92, 0.91, 0.93, 0.89])
    assert clear["poi"] == 1.0 and clear["significant"] is True
    noise = stats.compare_runs([0.9, 0.95, 1.0, 0.92, 0.97], [0.91, 0.96, 0.99, 0.93, 0.94])
    assert 0.2 < noise["poi"] < 0.8 and noise["ci_low"] < 0.5 < noise["ci_high"]
    assert noise["significant"] is False
    one = stats.compare_runs([0.9], [0.8, 0.85])
    assert one["poi"] == 1.0 and one["significant"] is None and math.isnan(one["ci_low"])


# -- summaries and curves ---------------------------------------------------------------------------


def test_summarize():
    x = [0.95, 0.99, 0.97, 0.96, 0.98]
    s = stats.summarize(x)
    assert s["n"] == 5
    assert s["mean"] == pytest.approx(0.97)
    assert s["iqm"] == pytest.approx((0.96 + 0.97 + 0.98) / 3)
    assert s["values"] == x
    assert s["ci_low"] <= s["iqm"] <= s["ci_high"]
    assert (s["ci_low"], s["ci_high"]) == stats.bootstrap_ci(x)
    assert (s["mean_ci_low"], s["mean_ci_high"]) == stats.bootstrap_ci(x, np.mean)
    one = stats.summarize([0.93])
    assert one["n"] == 1 and one["mean"] == one["iqm"] == 0.93
    assert math.isnan(one["ci_low"]) and math.isnan(one["ci_high"])
    none = stats.summarize([])
    assert none["n"] == 0 and math.isnan(none["mean"]) and math.isnan(none["iqm"])


def test_curve_band():
    curves = np.array(
        [
            [0.1, 0.5, 0.9, 1.0],
            [0.2, 0.6, 0.8, 1.0],
            [0.3, 0.4, 0.7, 1.0],
            [0.0, 0.7, 0.95, 1.0],
            [0.9, 0.5, 0.85, 1.0],
        ]
    )
    centre, low, high = stats.curve_band(curves)
    # five seeds per step: the lowest and highest go, the IQM is the mean of the middle three
    np.testing.assert_allclose(centre, [0.2, 0.5 + 0.1 / 3, 0.85, 1.0])
    assert np.all(low <= centre) and np.all(centre <= high)
    assert (low[-1], high[-1]) == (1.0, 1.0)  # all seeds agree at the last step
    for j in range(3):  # per step, the same interval as one bootstrap of that step's values
        assert (low[j], high[j]) == pytest.approx(stats.bootstrap_ci(curves[:, j]))
    single, lo1, hi1 = stats.curve_band(curves[:1])
    np.testing.assert_allclose(single, curves[0])
    assert np.isnan(lo1).all() and np.isnan(hi1).all()
    with pytest.raises(ValueError, match="2D"):
        stats.curve_band([0.1, 0.2])


def test_a_nan_interval_of_a_constant_bootstrap_becomes_the_value(monkeypatch):
    """Where scipy answers a degenerate bootstrap distribution with NaN (and a warning), the interval is [v, v]."""
    import scipy.stats

    real = scipy.stats.bootstrap

    def nan_when_degenerate(*args, **kwargs):
        res = real(*args, **kwargs)
        constant = np.ptp(res.bootstrap_distribution, axis=-1) == 0
        low = np.where(constant, np.nan, res.confidence_interval.low)
        high = np.where(constant, np.nan, res.confidence_interval.high)
        res.confidence_interval = type(res.confidence_interval)(low, high)
        return res

    monkeypatch.setattr(scipy.stats, "bootstrap", nan_when_degenerate)
    assert stats.poi_ci([1, 2, 3], [0, 0, 0]) == (1.0, 1.0)
    _, low, high = stats.curve_band([[0.5, 1.0], [0.7, 1.0], [0.6, 1.0]])
    assert (low[1], high[1]) == (1.0, 1.0) and low[0] < high[0]
