"""A UAV battery drained by propulsion power."""

from __future__ import annotations


class Battery:
    """Energy store (J) of one UAV.

    The UAV actor settles the energy it flies (at the end of each interval, or when
    interrupted) and computes from its power profile the exact instant the level reaches 0.

    Args:
        capacity_j: Initial charge (J).
    """

    def __init__(self, capacity_j: float) -> None:
        self.capacity_j = float(capacity_j)
        self.level_j = float(capacity_j)

    def draw(self, energy_j: float) -> None:
        """Take ``energy_j`` (J) out; the level never goes below 0."""
        self.level_j = max(self.level_j - energy_j, 0.0)

    def drain_fraction(self, fraction: float) -> float:
        """Lose ``fraction`` in [0, 1] of the remaining charge (a fault); returns the J lost."""
        if not 0.0 <= fraction <= 1.0:
            raise ValueError("fraction must be in [0, 1]")
        lost = self.level_j * fraction
        self.level_j -= lost
        return lost
