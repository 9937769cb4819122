"""numpy's elementwise rules on Python floats, for hot paths that handle a few numbers.

A numpy call costs about a microsecond whatever the size, so code that moves one UAV or one
device works on Python floats; where numpy's result could differ (signed zeros, ties), the
functions here follow numpy's rule, so the numbers stay bit for bit those of the array code.
"""

from __future__ import annotations


def clip(x: float, lo: float, hi: float) -> float:
    """``np.clip(x, lo, hi)`` of one float, by numpy's rule (signed zeros and NaN included)."""
    x = lo if x < lo else x  # equal values keep x, as numpy does
    return hi if x > hi else x
