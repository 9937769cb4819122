"""The paper's free-space received power, eta P d^-alpha, from squared slant distances: one
definition for the exact association (:mod:`uavbs_des.models.downlink`) and the bounded sum
(:mod:`uavbs_des.models.bounded`), so that both make the same operations and give the same bits."""

from __future__ import annotations

import numpy as np


def power_from_d2(gain: float | np.ndarray, half: float, d2: np.ndarray) -> np.ndarray:
    """gain d^-alpha (W) from the squared slant distances ``d2`` (m^2), in place in ``d2``.

    Args:
        gain: eta P (W at 1 m): one value, or one per UAV (broadcast against ``d2``).
        half: alpha / 2; alpha = 2 (free space) is the common case and a division.
        d2: Squared distances, overwritten with the powers.
    """
    if half == 1.0:
        return np.divide(gain, d2, out=d2)
    np.power(d2, -half, out=d2)
    return np.multiply(gain, d2, out=d2)
