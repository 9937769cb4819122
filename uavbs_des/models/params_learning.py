"""The ``learning.*`` and ``baselines.*`` sections of :class:`uavbs_des.models.params.Params`:
DQLSI's Q-learning, reward, goal and state, and the baselines' controller, one field per scenario key."""

from __future__ import annotations

import math
from dataclasses import dataclass

from uavbs_des.models.checks import choice, integer, number, numbers
from uavbs_des.models.goal import GOALS
from uavbs_des.models.keys import (
    AREA_MAX_M,
    AUTHORS,
    BITS,
    DELAY,
    OURS,
    PAPER_IV,
    PAPER_V,
    PERIOD,
    PROBABILITY,
    RANGE_MAX_M,
    STEPS_MAX,
    key,
    shared,
)
from uavbs_des.models.messaging import Learned
from uavbs_des.models.qlearning import EPSILON_SCHEDULES, NEIGHBOUR_STATES
from uavbs_des.models.reward import reward_name

#: Most learning.distance_edges_m: a state's entries are packed as 16-bit words, and the bin
#: "no longer flying" of the paper's neighbour part is len(edges) + 1.
DISTANCE_EDGES_MAX = 65_534


@dataclass(frozen=True)
class LearningParams:
    """``learning.*``: DQLSI's Q-learning (Eq. 7), reward (Eq. 8), goal and state.

    Attributes:
        episodes: Learning episodes.
        eval_episodes: Evaluation episodes after learning (greedy, no updates).
        max_steps: Most decisions of an agent per episode.
        goal: When an agent has reached its goal (``none``, ``cap``, ``plateau``, ``cap_or_plateau``).
        goal_patience_steps: Plateau goal: decisions without a new maximum before holding.
        energy_term: e_t of Eq. 8: ``average`` (energy so far / decisions) or ``step``.
        reward: The registered reward strategy (``eq8``: Eq. 8; ``level``, ``team``); the
            built one is :attr:`Params.reward`.
        energy_weight: lambda of the ``level`` and ``team`` rewards (dimensionless).
        learning_rate: alpha of Eq. 7.
        discount: gamma of Eq. 7.
        epsilon_schedule: Exploration schedule.
        epsilon_start, epsilon_end: First and last epsilon.
        cell_m: Horizontal box of the state (m).
        altitude_levels: Altitude bins of the state.
        distance_edges_m: Bin edges of neighbour distances (m).
        neighbour_state: ``all`` or ``locality``.
        locality_count_max: ``locality``: most neighbours counted per distance bin.
        bit_cost: ``broadcast.policy = "learned"``: reward lost per bit sent (the gate's).
        cooperation_range_m: C^o (Eq. 8's cooperative term and the plateau goal) counts the
            neighbours sensed within this distance (m); inf: every neighbour held.
    """

    episodes: int = key(integer(1, 1_000_000), 100, "", "Learning episodes (--episodes).", PAPER_V)
    eval_episodes: int = key(
        integer(1, 1_000_000),
        5,
        "",
        "Evaluation episodes after learning (greedy, no updates): the headline.",
        PAPER_V,
    )
    max_steps: int = key(integer(1, STEPS_MAX), 1500, "step", "Most decisions of an agent per episode.", AUTHORS)
    goal: str = key(
        choice(*GOALS),
        "cap_or_plateau",
        "",
        "When an agent has reached its goal and holds (Algorithm 1): none, cap (own score reaches "
        "uavs.max_devices, the authors' rule), plateau (C^o has made no new maximum for "
        "learning.goal_patience_steps decisions), or cap_or_plateau; see docs/MODEL.md.",
        OURS,
    )
    goal_patience_steps: int = key(
        integer(1, STEPS_MAX),
        10,
        "step",
        "Plateau goal: decisions without a new maximum of C^o before the agent holds.",
        OURS,
    )
    energy_term: str = key(
        choice("average", "step"),
        "average",
        "",
        "e_t of Eq. 8: average (energy so far / decisions, the paper's 'average energy') or step "
        "(the energy of the last step).",
        PAPER_IV,
    )
    reward: str = key(
        reward_name,
        "eq8",
        "",
        "Reward of a transition: eq8 (the paper's Eq. 8; dqlsi is its older name), level (devices served "
        "now / uavs.max_devices minus an energy term), team (the connected fraction of the network minus "
        "the mean energy term, shared) or a registered reward (docs/EXTENDING.md); see docs/MODEL.md.",
        PAPER_IV,
    )
    energy_weight: float = key(
        number(0, 1e6),
        0.1,
        "",
        "lambda of the level and team rewards: weight of the energy term e_t / (P(0) delta_t), the energy "
        "term in hover periods (ignored by eq8); see docs/MODEL.md.",
        OURS,
    )
    learning_rate: float = key(number(0, 1, lo_open=True), 0.1, "", "alpha of Eq. 7.", OURS)
    discount: float = key(PROBABILITY, 0.95, "", "gamma of Eq. 7.", AUTHORS)
    epsilon_schedule: str = key(choice(*EPSILON_SCHEDULES), "authors", "", "Exploration schedule.", AUTHORS)
    epsilon_start: float = key(PROBABILITY, 0.9888, "", "First epsilon (constant, linear).", AUTHORS)
    epsilon_end: float = key(PROBABILITY, 0.0, "", "Last epsilon (linear).", OURS)
    cell_m: float = key(number(1, AREA_MAX_M), 100.0, "m", "Horizontal box of the state.", AUTHORS)
    altitude_levels: int = key(integer(1, 1000), 4, "", "Altitude bins of the state.", AUTHORS)
    distance_edges_m: tuple[float, ...] = key(
        numbers(lo=0, increasing=True, hi=RANGE_MAX_M, count=(1, DISTANCE_EDGES_MAX)),
        [200.0, 400.0],
        "m",
        "Bin edges of neighbour distances.",
        OURS,
    )
    neighbour_state: str = key(
        choice(*NEIGHBOUR_STATES),
        "all",
        "",
        "Neighbour part of the DQLSI state: all (the paper's: a distance bin per other UAV) or "
        "locality (per distance bin, how many UAVs within broadcast.range_m; fixed size, for swarms).",
        PAPER_IV,
    )
    locality_count_max: int = key(
        integer(1, 10_000),
        3,
        "",
        "locality state: most neighbours counted per distance bin (more count as this).",
        OURS,
    )
    bit_cost: float = shared(Learned.params["learning.bit_cost"])
    cooperation_range_m: float = key(
        number(0, RANGE_MAX_M, lo_open=True, inf_ok=True),
        math.inf,
        "m",
        "C^o, the local overall score of Eq. 8's cooperative term and of the plateau goal, sums the "
        "scores held of the neighbours sensed within this distance (inf: every neighbour held, the "
        "paper's); see docs/SCALE.md.",
        OURS,
    )

    def phase(self, episode: int) -> str:
        """``learn`` for the run's learning episodes, ``eval`` for the evaluation ones after them."""
        return "learn" if episode < self.episodes else "eval"


@dataclass(frozen=True)
class BaselineParams:
    """``baselines.*``: the central controller of the baselines and its control link.

    Attributes:
        scan_period_s: Time between two scans of the device positions (s).
        scan_bits_per_device: Bits per device in a scan.
        command_bits: Bits of a command.
        report_bits: Bits of a UAV's report.
        link_delay_s: One-way delay of a control message (s).
        link_loss_probability: Probability that a control message is lost.
        es_grid: ES: candidate positions per side of the area.
    """

    scan_period_s: float = key(PERIOD, 30.0, "s", "Baselines: time between two scans of the device positions.", OURS)
    scan_bits_per_device: int = key(BITS, 64, "bit", "Baselines: bits per device in a scan.", OURS)
    command_bits: int = key(BITS, 96, "bit", "Baselines: bits of a command (CQL: + log2 M per member).", OURS)
    report_bits: int = key(BITS, 128, "bit", "Baselines: bits of a UAV's report to the controller.", OURS)
    link_delay_s: float = key(DELAY, 0.0, "s", "Baselines: one-way delay of a control message.", OURS)
    link_loss_probability: float = key(
        number(0, 1, hi_open=True), 0.0, "", "Baselines: probability that a control message is lost.", OURS
    )
    es_grid: int = key(
        integer(1, 10), 3, "", "ES: candidate positions per side of the area, at the lowest altitude.", OURS
    )
