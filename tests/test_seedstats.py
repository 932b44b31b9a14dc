"""Statistics over seeds (rliable) against hand computations."""

import math

import numpy as np
import pytest

from bipedjax.experiments import seedstats


@pytest.fixture
def few_resamples(monkeypatch):
    """200 bootstrap resamples an interval, not 2,000: for the tests whose assertions hold at any
    count (the intervals' widths are tested at the product's count above)."""
    monkeypatch.setattr(seedstats, "BOOTSTRAP_REPS", 200)


def test_iqm_of_known_numbers():
    # eight seeds: the IQM drops the lowest two and the highest two (25% each side)
    a = seedstats.aggregate([1, 2, 3, 4, 5, 6, 7, 100])
    assert a.iqm == pytest.approx((3 + 4 + 5 + 6) / 4)
    assert a.mean == pytest.approx(128 / 8)
    assert a.n == 8 and a.n_nonfinite == 0
    # four seeds: one from each side
    assert seedstats.aggregate([0.0, 1.0, 2.0, 10.0]).iqm == pytest.approx(1.5)


def test_bootstrap_interval_holds_the_mean_and_shrinks_with_more_seeds():
    spread = [0.5, 0.6, 0.8, 0.9]
    few, many = seedstats.aggregate(spread), seedstats.aggregate(spread * 16)  # the same spread, 16x the seeds
    for a in (few, many):
        assert a.mean_ci[0] <= a.mean <= a.mean_ci[1]
        assert a.iqm_ci[0] <= a.iqm <= a.iqm_ci[1]
    # the interval of a mean narrows as 1 / sqrt(n): a quarter with 16 times the seeds
    width = lambda a: a.mean_ci[1] - a.mean_ci[0]  # noqa: E731
    assert width(many) == pytest.approx(width(few) / 4, rel=0.3)
    # and for many seeds it is close to the normal approximation +-1.96 sigma / sqrt(n)
    assert width(many) == pytest.approx(2 * 1.96 * np.std(many.values) / math.sqrt(64), rel=0.1)


def test_probability_of_improvement(few_resamples):
    same = seedstats.improvement([0.8, 0.9, 1.0], [0.8, 0.9, 1.0])
    assert same.probability == 0.5 and same.ci == (0.5, 0.5)
    assert seedstats.improvement([2, 3, 4], [0, 1, 1.5]).probability == 1.0
    # by hand: pairs (x > y) of x = (1, 3), y = (2, 2): 1 > 2 no, 3 > 2 yes, twice each -> 2 / 4
    assert seedstats.improvement([1, 3], [2, 2]).probability == pytest.approx(0.5)
    # a tie counts one half: x = (1, 2), y = (1,): 0.5 + 1 over 2
    assert seedstats.improvement([1, 2], [1]).probability == pytest.approx(0.75)
    p = seedstats.improvement([5, 6, 7, 1], [1, 2, 3, 5])
    assert p.ci[0] <= p.probability <= p.ci[1]
    assert seedstats.verdict(p) == "cannot tell at this n"
    assert seedstats.verdict(seedstats.Improvement(0.9, (0.6, 1.0), 5, 5)) == "X better"
    # two seeds a side that separate give a [0, 0] interval: no verdict from so few
    two = seedstats.improvement([0.0, 0.06], [0.52, 0.12])
    assert two.ci == (0.0, 0.0) and seedstats.verdict(two).startswith("cannot tell with fewer than 3")
    assert seedstats.verdict(seedstats.improvement([0.0, 0.1, 0.2], [0.5, 0.6, 0.7])) == "Y better"


def test_nonfinite_seeds_are_counted_not_used():
    a = seedstats.aggregate([1.0, float("nan"), 3.0, None])
    assert (a.n, a.n_nonfinite, a.mean) == (2, 2, 2.0)
    empty = seedstats.aggregate([float("nan")])
    assert empty.n == 0 and math.isnan(empty.mean)


def test_intervals_are_the_same_at_every_call_and_leave_numpys_global_generator_alone(few_resamples):
    # rliable's bootstraps draw from numpy's global generator whatever random_state they get
    x, y = [0.92, 0.96, 0.70, 0.98, 0.52], [0.92, 1.00, 0.90, 0.98, 0.90]
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    assert len({seedstats.aggregate(x).mean_ci for _ in range(4)}) == 1
    assert len({seedstats.improvement(x, y).ci for _ in range(4)}) == 1
    curve = np.array([[0.1, 0.5, 0.9], [0.2, 0.4, 0.7], [0.0, 0.6, 1.0]])
    bands = [seedstats.mean_band(curve)[1] for _ in range(3)]
    assert all(np.array_equal(b, bands[0]) for b in bands)
    np.testing.assert_array_equal(np.random.get_state()[1], before)
