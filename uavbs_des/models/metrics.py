"""Network metrics: Jain's fairness (Eq. 3) and the connected fraction."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def jain_fairness(scores: ArrayLike) -> float:
    """Jain's index f = (sum C_j)^2 / (N sum C_j^2), in [1/N, 1]; 0 when nobody is served.

    Args:
        scores: Connection scores C_j of the N UAVs (devices served; dead UAVs count 0).
    """
    c = np.asarray(scores, dtype=float)
    sq = float(np.dot(c, c))
    if c.size == 0 or sq == 0.0:
        return 0.0
    return float(c.sum() ** 2 / (c.size * sq))


def connected_fraction(serving: np.ndarray) -> float:
    """Fraction of devices served by some UAV; 0 when there are no devices."""
    return float(np.count_nonzero(serving >= 0)) / len(serving) if len(serving) else 0.0
