"""The DQLSI reward (paper Eq. 8)."""

from __future__ import annotations

import numpy as np

from uavbs_des.models.policy import Observation


def dqlsi_reward(
    score: int,
    prev_score: int,
    local_total: float,
    prev_local_total: float,
    energy_j: float,
    prev_energy_j: float,
) -> float:
    """R = coop + (e_{t-1} - e_t) / (e_t + e_{t-1}) + {+1, 0, -1}.

    Args:
        score: C_t, devices the agent serves now.
        prev_score: C_{t-1}, devices it served at its previous decision.
        local_total: C^o_t = C_t + the neighbour scores the agent holds now (as *received*).
        prev_local_total: C^o_{t-1}.
        energy_j: e_t, energy of the step just flown (J).
        prev_energy_j: e_{t-1}, energy of the step before (J).

    Returns:
        The reward: the cooperative factor is +1 if C^o rose and -1 otherwise; the energy term
        lies in [-1, 1] and is 0 when both energies are 0; the own-score term is +1, 0 or -1.
    """
    coop = 1.0 if local_total > prev_local_total else -1.0
    denom = energy_j + prev_energy_j
    energy_term = (prev_energy_j - energy_j) / denom if denom > 0.0 else 0.0
    own = 1.0 if score > prev_score else (0.0 if score == prev_score else -1.0)
    return coop + energy_term + own


def flying_scores(distances_m: np.ndarray, scores: np.ndarray) -> np.ndarray:
    """The neighbour scores held that still count: NaN for a neighbour sensed to have left (its
    distance is NaN), which serves nobody, as for one never heard from."""
    return np.where(np.isnan(distances_m), np.nan, scores)


def comparable_local_totals(prev: Observation, now: Observation) -> tuple[float, float]:
    """(C^o_t, C^o_{t-1}) over the neighbours whose scores the agent holds at both instants.

    Under the paper's perfect channel the agent always holds every neighbour's score and this
    is Eq. 8's C^o. Otherwise a neighbour whose first score has just arrived, or that has left
    (sensed through its distance), would make C^o jump with no change on the ground; comparing
    like with like keeps the cooperative factor about the service. So the first decision, taken
    before any score was heard, compares the own score only.
    """

    a = flying_scores(prev.neighbour_distances_m, prev.neighbour_scores)
    b = flying_scores(now.neighbour_distances_m, now.neighbour_scores)
    both = ~np.isnan(a) & ~np.isnan(b)
    return float(now.score) + float(b[both].sum()), float(prev.score) + float(a[both].sum())
