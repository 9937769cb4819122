"""Confidence intervals of results over seeds: the Student-t interval every table uses.

One implementation for the reproduction's tables, the trivial baselines, the MARL benchmark and
the communication study, so that a number read in two documents is the same number. The
quantile is scipy's (``scipy.stats.t``), which comes with the ``baselines`` extra; it is
imported at the first call, so that a plain install can import this module.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np


def t_quantile(p: float, df: int) -> float:
    """The ``p`` quantile of Student's t with ``df`` >= 1 degrees of freedom (scipy)."""
    from scipy import stats

    return float(stats.t.ppf(p, df))


def t_interval(x: Iterable[float]) -> tuple[float, float, int]:
    """(mean, half-width of the 95 % Student-t interval, count) over the finite values of ``x``.

    The half-width is t_{0.975, n-1} s / sqrt(n), s the sample standard deviation; NaN below two
    values, and the mean NaN for none (a run that never placed has no placement values).
    """
    a = np.asarray(x if isinstance(x, np.ndarray) else list(x), dtype=float).ravel()
    v = a[np.isfinite(a)]
    n = len(v)
    if n < 2:
        return (float(v.mean()) if n else math.nan), math.nan, n
    return float(v.mean()), t_quantile(0.975, n - 1) * float(v.std(ddof=1)) / math.sqrt(n), n


def mde(sd: float, n: int, power: float = 0.8) -> float:
    """The smallest paired effect ``n`` seeds resolve: the minimum detectable effect of a
    two-sided paired t test at 5 % with ``power``, (t_{0.975,n-1} + t_{power,n-1}) sd / sqrt(n);
    NaN below two seeds."""
    if n < 2 or not math.isfinite(sd):
        return math.nan
    return (t_quantile(0.975, n - 1) + t_quantile(power, n - 1)) * sd / math.sqrt(n)
