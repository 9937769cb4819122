"""The DQLSI reward (paper Eq. 8)."""

from __future__ import annotations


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
