"""Statistics over seeds, as rliable computes them (Agarwal et al., NeurIPS 2021, "Deep RL at the
Edge of the Statistical Precipice"): the mean and the interquartile mean (IQM, the 25% trimmed
mean) of per-seed scores with 95% stratified-bootstrap confidence intervals, and the
probability that one arm improves on another, P(X > Y), with its interval.

A score here is one number per seed (one task), so rliable's stratified bootstrap resamples the
seeds. Every function takes plain sequences of per-seed numbers; non-finite scores (a diverged
seed) are kept out of the estimates and counted in `Aggregate.n_nonfinite`, so that a table says
how many seeds stand behind each figure instead of silently dropping one.
"""

from __future__ import annotations

import contextlib
import math
import warnings
from typing import NamedTuple, Optional, Sequence

import numpy as np

BOOTSTRAP_REPS = 2_000
"""Bootstrap resamples per interval. rliable's default is 50,000, but its bootstrap calls the
aggregate once per resample in Python (0.2 ms for a mean and an IQM, 0.7 ms for P(X > Y)), and a
report takes hundreds of intervals; with 2,000 the ends of a 95% interval move by about a
hundredth of its width between draws, far less than the width itself at 3 to 5 seeds."""
CONFIDENCE = 0.95


class Aggregate(NamedTuple):
    """One arm's figure for one metric over its seeds."""

    n: int  # seeds with a finite score
    n_nonfinite: int  # seeds whose score is NaN or infinite (diverged), not in the figures below
    mean: float
    mean_ci: tuple  # (low, high)
    iqm: float
    iqm_ci: tuple
    values: tuple  # the finite per-seed scores, in seed order


class Improvement(NamedTuple):
    """P(X > Y) over seeds (ties count one half), with its bootstrap interval."""

    probability: float
    ci: tuple
    n_x: int
    n_y: int


def _rng(seed: int) -> np.random.RandomState:
    return np.random.RandomState(seed)  # rliable takes a numpy RandomState


@contextlib.contextmanager
def _seeded_global_numpy(seed: int):
    """rliable 1.2's stratified bootstraps draw their resamples from numpy's global generator
    (`np.random.choice` in `update_indices`), not from the `random_state` they are given: seed it
    for the call, so that an interval is the same at every collection, and restore it after."""
    saved = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(saved)


def _finite(values: Sequence[float]) -> np.ndarray:
    x = np.asarray([np.nan if v is None else v for v in values], np.float64)
    return x[np.isfinite(x)]


def aggregate(values: Sequence[Optional[float]], reps: Optional[int] = None, seed: int = 0) -> Aggregate:
    """Mean and IQM of the finite per-seed `values` with their 95% stratified-bootstrap intervals
    (rliable.library.get_interval_estimates). With one seed the interval is that value; with
    none every figure is NaN."""
    from rliable import library as rly, metrics

    x = _finite(values)
    n_nonfinite = len(values) - x.size
    nan = (math.nan, math.nan)
    if x.size == 0:
        return Aggregate(0, n_nonfinite, math.nan, nan, math.nan, nan, ())
    if x.size == 1 or np.all(x == x[0]):  # no spread to resample
        v = float(x[0]) if x.size == 1 else float(np.mean(x))
        return Aggregate(int(x.size), n_nonfinite, v, (v, v), v, (v, v), tuple(float(v) for v in x))

    def both(scores):
        return np.array([metrics.aggregate_mean(scores), metrics.aggregate_iqm(scores)])

    with warnings.catch_warnings(), _seeded_global_numpy(seed):
        warnings.simplefilter("ignore", FutureWarning)
        point, interval = rly.get_interval_estimates({"arm": x[:, None]}, both, reps=reps or BOOTSTRAP_REPS,
                                                     confidence_interval_size=CONFIDENCE, random_state=_rng(seed))
    (mean, iqm), ci = point["arm"], interval["arm"]  # ci: (2, 2) = (low/high, mean/iqm)
    return Aggregate(int(x.size), n_nonfinite, float(mean), (float(ci[0, 0]), float(ci[1, 0])), float(iqm),
                     (float(ci[0, 1]), float(ci[1, 1])), tuple(float(v) for v in x))


def mean_band(per_seed: np.ndarray, reps: Optional[int] = None, seed: int = 0):
    """A curve's mean over seeds with its 95% bootstrap interval, point by point: per_seed is
    (seeds, points), NaN where a seed has no value; returns (mean, low, high), each (points,).
    One rliable call for the whole curve (its aggregate returns a value per point)."""
    from rliable import library as rly

    x = np.asarray(per_seed, np.float64)
    with warnings.catch_warnings(), _seeded_global_numpy(seed):
        warnings.simplefilter("ignore", FutureWarning)
        warnings.simplefilter("ignore", RuntimeWarning)  # points where no seed has a value yet
        mean = np.nanmean(x, axis=0) if x.size else np.zeros(0)
        if x.shape[0] < 2:
            return mean, mean, mean
        _, interval = rly.get_interval_estimates({"curve": x}, lambda s: np.nanmean(s, axis=0),
                                                 reps=reps or BOOTSTRAP_REPS, confidence_interval_size=CONFIDENCE,
                                                 random_state=_rng(seed))
    return mean, interval["curve"][0], interval["curve"][1]


def improvement(x_values: Sequence[Optional[float]], y_values: Sequence[Optional[float]],
                reps: Optional[int] = None, seed: int = 0) -> Improvement:
    """P(X > Y): the probability that a seed of arm X scores above a seed of arm Y
    (rliable.metrics.probability_of_improvement, the Mann-Whitney U statistic over n_x n_y), with
    its 95% stratified-bootstrap interval; 0.5 for identical arms."""
    from rliable import library as rly, metrics

    x, y = _finite(x_values), _finite(y_values)
    if x.size == 0 or y.size == 0:
        return Improvement(math.nan, (math.nan, math.nan), int(x.size), int(y.size))
    point = float(metrics.probability_of_improvement(x[:, None], y[:, None]))
    if np.array_equal(np.sort(x), np.sort(y)) or (x.size == 1 and y.size == 1):
        return Improvement(point, (point, point), int(x.size), int(y.size))
    with warnings.catch_warnings(), _seeded_global_numpy(seed):
        warnings.simplefilter("ignore", FutureWarning)
        _, interval = rly.get_interval_estimates({"pair": (x[:, None], y[:, None])},
                                                 metrics.probability_of_improvement, reps=reps or BOOTSTRAP_REPS,
                                                 confidence_interval_size=CONFIDENCE, random_state=_rng(seed))
    low, high = interval["pair"].ravel()[:2]
    return Improvement(point, (float(low), float(high)), int(x.size), int(y.size))


MIN_VERDICT_SEEDS = 3
"""Seeds each arm needs before a verdict: with two a side the bootstrap interval of P(X > Y) is
[0, 0] or [1, 1] whenever the seeds separate, which says nothing about a third seed (at 3 against
3, complete separation has a one-sided Mann-Whitney p of 0.05)."""


def verdict(p: Improvement, threshold: float = 0.5) -> str:
    """In words: whether X beats Y at this n (the interval of P(X > Y) clear of 0.5, with at
    least `MIN_VERDICT_SEEDS` seeds an arm) or not."""
    low, high = p.ci
    if not (math.isfinite(low) and math.isfinite(high)):
        return "cannot tell (no finite scores)"
    if min(p.n_x, p.n_y) < MIN_VERDICT_SEEDS:
        return f"cannot tell with fewer than {MIN_VERDICT_SEEDS} seeds an arm"
    if low > threshold:
        return "X better"
    if high < threshold:
        return "Y better"
    return "cannot tell at this n"
