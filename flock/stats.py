"""Results over seeds: interquartile mean, percentile-bootstrap intervals, probability of improvement.

docs/spec.md, section 10 (after Agarwal et al. 2021, "Deep RL at the Edge of the Statistical Precipice"):
a result is a set of training seeds, summarised by the mean, the interquartile mean (IQM) and a
95% percentile-bootstrap confidence interval (10,000 resamples); two sets of runs are compared by
the probability of improvement P(X > Y) with its own bootstrap interval; learning curves are the
IQM per step with its band.

Pure functions of numpy arrays (numpy and scipy only). Every bootstrap draws from a generator
seeded with ``seed`` (default :data:`SEED`), so the same numbers give the same interval.

Edge cases, never an exception:

- fewer than two values (on either side of a comparison): the interval is undefined and is
  ``(nan, nan)``; the point estimates are still given;
- a bootstrap distribution that is constant (all seeds equal, or every pair of a comparison
  ordered the same way): the interval is that value, ``[v, v]``.
"""

from __future__ import annotations

import inspect
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

#: The confidence level, resample count and generator seed of every interval unless told otherwise.
CONFIDENCE = 0.95
N_RESAMPLES = 10_000
SEED = 0

Statistic = Callable[..., Any]


def _values(x: Any, name: str = "x") -> np.ndarray:
    a = np.asarray(x, dtype=float).ravel()
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: the values must be finite numbers, got {a.tolist()}")
    return a


def iqm(x: Any, axis: int | None = None) -> Any:
    """Interquartile mean: the mean of the middle 50% (``scipy.stats.trim_mean(x, 0.25)``).

    ``int(0.25 * n)`` values are cut from each end, as scipy (and rliable) do: with fewer than four
    values nothing is cut and the IQM is the mean.
    """
    from scipy.stats import trim_mean

    return trim_mean(np.asarray(x, dtype=float), 0.25, axis=axis)


def _mean(x: Any, axis: int | None = None) -> Any:
    return np.mean(x, axis=axis)


def probability_of_improvement(x: Any, y: Any) -> float:
    """P(X > Y): the fraction of pairs (one run of ``x``, one of ``y``) where ``x`` is higher, ties 1/2.

    This is rliable's probability of improvement on one task (the Mann-Whitney U statistic over
    ``len(x) * len(y)``). 0.5 means neither tends to score higher; 1 means every run of ``x`` beats
    every run of ``y``.
    """
    a, b = _values(x, "x"), _values(y, "y")
    if a.size == 0 or b.size == 0:
        return float("nan")
    return float(_poi(a, b))


def _poi(x: np.ndarray, y: np.ndarray, axis: int = -1) -> Any:
    """P(X > Y) along ``axis`` (vectorised over the other axes, as scipy's bootstrap asks)."""
    x = np.moveaxis(x, axis, -1)[..., :, None]
    y = np.moveaxis(y, axis, -1)[..., None, :]
    return (x > y).mean(axis=(-2, -1)) + 0.5 * (x == y).mean(axis=(-2, -1))


def _rng_kwarg(seed: int) -> dict[str, Any]:
    """scipy 1.15 renamed ``random_state`` to ``rng``; pass the generator under the name it takes."""
    from scipy.stats import bootstrap

    name = "rng" if "rng" in inspect.signature(bootstrap).parameters else "random_state"
    return {name: np.random.default_rng(seed)}


def _percentile_bootstrap(
    samples: tuple[np.ndarray, ...],
    statistic: Statistic,
    *,
    confidence: float,
    n_resamples: int,
    seed: int,
    axis: int = 0,
    batch: int | None = None,
) -> tuple[Any, Any]:
    """scipy's percentile bootstrap; a constant bootstrap distribution gives ``[v, v]``, never NaN."""
    from scipy.stats import bootstrap

    with warnings.catch_warnings():
        # scipy warns (and some versions return NaN) when the bootstrap distribution is constant
        warnings.simplefilter("ignore", RuntimeWarning)
        warnings.filterwarnings("ignore", message=".*degenerate.*")
        res = bootstrap(
            samples,
            statistic,
            confidence_level=confidence,
            n_resamples=n_resamples,
            method="percentile",
            axis=axis,
            batch=batch,
            **_rng_kwarg(seed),
        )
    low = np.asarray(res.confidence_interval.low, dtype=float)
    high = np.asarray(res.confidence_interval.high, dtype=float)
    dist = np.asarray(res.bootstrap_distribution, dtype=float)  # (..., n_resamples)
    constant = np.ptp(dist, axis=-1) == 0
    if np.any(constant):
        value = dist[..., 0]
        low = np.where(constant, value, low)
        high = np.where(constant, value, high)
    return low, high


def bootstrap_ci(
    x: Any,
    statistic: Statistic = iqm,
    *,
    confidence: float = CONFIDENCE,
    n_resamples: int = N_RESAMPLES,
    seed: int = SEED,
) -> tuple[float, float]:
    """A percentile-bootstrap confidence interval ``(low, high)`` of ``statistic`` over the runs ``x``.

    ``statistic(sample, axis=...)`` (default :func:`iqm`) must reduce along ``axis``, as numpy's
    reductions do. Fewer than two runs: ``(nan, nan)``. All runs equal: ``(x, x)``.
    """
    a = _values(x)
    if a.size < 2:
        return float("nan"), float("nan")
    if np.ptp(a) == 0:
        v = float(statistic(a, axis=-1))
        return v, v
    low, high = _percentile_bootstrap(
        (a,), statistic, confidence=confidence, n_resamples=n_resamples, seed=seed, axis=-1
    )
    return float(low), float(high)


def poi_ci(
    x: Any,
    y: Any,
    *,
    confidence: float = CONFIDENCE,
    n_resamples: int = N_RESAMPLES,
    seed: int = SEED,
) -> tuple[float, float]:
    """Percentile-bootstrap interval of :func:`probability_of_improvement`.

    The runs of ``x`` and of ``y`` are resampled independently, each with replacement from its own
    runs: rliable's stratified bootstrap with one task. Fewer than two runs on either side:
    ``(nan, nan)``.
    """
    a, b = _values(x, "x"), _values(y, "y")
    if a.size < 2 or b.size < 2:
        return float("nan"), float("nan")
    batch = max(1, int(2e7 // (a.size * b.size)))  # bound the (resamples, n, m) comparison array
    low, high = _percentile_bootstrap(
        (a, b), _poi, confidence=confidence, n_resamples=n_resamples, seed=seed, axis=-1, batch=batch
    )
    return float(low), float(high)


def compare_runs(
    x: Any,
    y: Any,
    *,
    confidence: float = CONFIDENCE,
    n_resamples: int = N_RESAMPLES,
    seed: int = SEED,
) -> dict[str, Any]:
    """P(X > Y), its interval and whether the interval excludes 0.5 (``significant``; None when undefined)."""
    p = probability_of_improvement(x, y)
    low, high = poi_ci(x, y, confidence=confidence, n_resamples=n_resamples, seed=seed)
    significant = None if np.isnan(low) else bool(low > 0.5 or high < 0.5)
    return {"poi": p, "ci_low": low, "ci_high": high, "significant": significant}


def summarize(
    x: Any,
    *,
    confidence: float = CONFIDENCE,
    n_resamples: int = N_RESAMPLES,
    seed: int = SEED,
) -> dict[str, Any]:
    """The runs' count, mean, IQM, the IQM's interval (``ci_low``, ``ci_high``), the mean's and the values.

    With fewer than two runs both intervals are NaN; with no runs the mean and IQM are NaN as well.
    """
    a = _values(x)
    kw = {"confidence": confidence, "n_resamples": n_resamples, "seed": seed}
    ci = bootstrap_ci(a, iqm, **kw)
    mean_ci = bootstrap_ci(a, _mean, **kw)
    return {
        "n": int(a.size),
        "mean": float(np.mean(a)) if a.size else float("nan"),
        "iqm": float(iqm(a)) if a.size else float("nan"),
        "ci_low": ci[0],
        "ci_high": ci[1],
        "mean_ci_low": mean_ci[0],
        "mean_ci_high": mean_ci[1],
        "values": a.tolist(),
    }


def curve_band(
    curves: Any,
    *,
    confidence: float = CONFIDENCE,
    n_resamples: int = N_RESAMPLES,
    seed: int = SEED,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per step, the IQM over seeds and its percentile-bootstrap interval: ``(iqm, low, high)``.

    ``curves`` is ``(seeds, steps)``, every seed on the same step grid. One seed: the band is NaN.
    Steps where all seeds agree get the band ``[v, v]``.
    """
    c = np.asarray(curves, dtype=float)
    if c.ndim != 2:
        raise ValueError(f"curves: expected a 2D array (seeds, steps), got shape {c.shape}")
    if not np.all(np.isfinite(c)):
        raise ValueError("curves: the values must be finite numbers")
    n_seeds, n_steps = c.shape
    if n_seeds == 0:
        nan = np.full(n_steps, np.nan)
        return nan, nan.copy(), nan.copy()
    centre = np.asarray(iqm(c, axis=0), dtype=float)
    if n_seeds < 2 or n_steps == 0:
        nan = np.full(n_steps, np.nan)
        return centre, nan, nan.copy()
    low, high = _percentile_bootstrap(
        (c,), iqm, confidence=confidence, n_resamples=n_resamples, seed=seed, axis=0
    )
    return centre, np.asarray(low, dtype=float), np.asarray(high, dtype=float)
