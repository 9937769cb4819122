"""Tabular Q-learning and the DQLSI policy (paper Sec. IV, Eq. 7, Algorithm 1)."""

from __future__ import annotations

import math
import struct
from bisect import bisect_right
from dataclasses import asdict, dataclass

import numpy as np

from uavbs_des.models.goal import GoalRule, NoGoal
from uavbs_des.models.policy import ACTIONS, Observation

N_ACTIONS = len(ACTIONS)
EPSILON_SCHEDULES = ("authors", "constant", "linear")


def epsilon_at(episode: int, episodes: int, schedule: str, start: float, end: float) -> float:
    """Exploration rate of a learning episode.

    Args:
        episode: Learning episode, 0-based.
        episodes: Number of learning episodes in the run.
        schedule: ``authors`` -- the DMARL code's schedule, stretched to the run's length
            (0.9888 for the first quarter, then 1 - u/80 up to 60 %, then exp(-0.035 u), with
            u = 100 * episode / episodes); ``constant`` -- ``start`` throughout; ``linear`` --
            from ``start`` at the first episode to ``end`` at the last.
        start: Initial (or constant) epsilon.
        end: Final epsilon of ``linear``.
    """
    if schedule == "constant":
        return start
    if schedule == "linear":
        frac = episode / (episodes - 1) if episodes > 1 else 1.0
        return start + (end - start) * frac
    if schedule == "authors":
        u = 100.0 * episode / episodes
        if u < 25.0:
            return 0.9888
        if u < 60.0:
            return 1.0 - u / 80.0
        return math.exp(-0.035 * u)
    raise ValueError(f"unknown epsilon schedule {schedule!r}")


class QTable:
    """A sparse Q table: a row of ``N_ACTIONS`` values per visited state, 0 elsewhere.

    Sparse because the neighbour-distance part of the state grows with the number of UAVs.
    Compact: a state is keyed by one integer code (its entries packed 16 bits each, so each
    entry must lie in [0, 65535]), and the rows live in one (states, ``N_ACTIONS``) float64
    array: 604 bytes a state at 200 UAVs instead of 1,854 for a tuple and an array per state.
    """

    def __init__(self) -> None:
        self._index: dict[int, int] = {}
        self._values = np.zeros((16, N_ACTIONS))
        # Updates of each state so far (in this process: policy files do not keep them), so
        # that a state's Q values can be judged by how often they were learnt.
        self._visits: dict[int, int] = {}

    @staticmethod
    def key(state: tuple[int, ...]) -> int:
        """The integer code of a state (a leading 1 keeps its length)."""
        return int.from_bytes(struct.pack(f"<{len(state)}H", *state) + b"\x01", "little")

    @staticmethod
    def state_of(key: int) -> tuple[int, ...]:
        """The state of an integer code (inverse of :meth:`key`)."""
        n = (key.bit_length() - 1) // 16
        return struct.unpack(f"<{n}H", key.to_bytes(2 * n + 1, "little")[:-1])

    @property
    def visits(self) -> dict[tuple[int, ...], int]:
        """Updates of each state so far, by state tuple (a new dict)."""
        return {self.state_of(k): n for k, n in self._visits.items()}

    def values(self, state: tuple[int, ...]) -> np.ndarray:
        """Q(s, .): the stored row itself (do not modify it), or read-only zeros if unvisited."""
        return self.values_at(self.key(state))

    def values_at(self, key: int) -> np.ndarray:
        """:meth:`values` of the state of code ``key``."""
        i = self._index.get(key)
        return _ZEROS if i is None else self._values[i]

    def update(self, state, action: int, target: float, learning_rate: float) -> None:
        """Q(s,a) <- (1 - lr) Q(s,a) + lr * target (Eq. 7 with target = r + gamma max Q(s'))."""
        self.update_at(self.key(state), action, target, learning_rate)

    def update_at(self, key: int, action: int, target: float, learning_rate: float) -> None:
        """:meth:`update` of the state of code ``key``."""
        i = self._index.get(key)
        if i is None:
            i = self._index[key] = len(self._index)
            if i == len(self._values):  # grow by doubling: amortised O(1) per new state
                self._values = np.concatenate([self._values, np.zeros_like(self._values)])
        q = float(self._values[i, action])  # Python floats: numpy's arithmetic, without its calls
        self._values[i, action] = q + learning_rate * (target - q)
        self._visits[key] = self._visits.get(key, 0) + 1

    @property
    def rows(self) -> dict[tuple[int, ...], np.ndarray]:
        """Every visited state and its row, as a new dict of state tuples (the rows are views)."""
        return {self.state_of(k): self._values[i] for k, i in self._index.items()}

    @rows.setter
    def rows(self, table: dict[tuple[int, ...], np.ndarray]) -> None:
        self._index = {self.key(tuple(st)): i for i, st in enumerate(table)}
        self._values = np.zeros((max(16, len(table)), N_ACTIONS))
        for i, row in enumerate(table.values()):
            self._values[i] = row

    def __len__(self) -> int:
        return len(self._index)


_ZEROS = np.zeros(N_ACTIONS)
_ZEROS.setflags(write=False)


#: Forms of the neighbour part of DQLSI's state (``learning.neighbour_state``).
NEIGHBOUR_STATES = ("all", "locality")


#: Neighbours up to which :meth:`StateSpace.state` bins the distances in Python (numpy's fixed
#: cost per call is larger: 0.7 us against 3.3 at three; 2.6 against 5.5 at 63).
_FEW_NEIGHBOURS = 32


@dataclass(frozen=True)
class StateSpace:
    """Discretisation of DQLSI's local observation into a state (paper Sec. IV-A).

    The state is (x box, y box, altitude level, neighbour part). A coordinate on a box edge
    belongs to the box above it, and the last box is closed, so every position maps to a state.
    The neighbour part (``neighbour_state``) is either

    * ``all`` -- one distance bin per other UAV, in index order, a UAV no longer flying in its
      own bin after the last: N - 1 entries, so the paper's four UAVs give a 6-tuple; or
    * ``locality`` -- the paper's N is "the number of UAV-BSs within that locality": for each
      distance bin, how many flying UAVs within ``locality_m`` (the broadcast range) lie in
      it, capped at ``locality_count_max``. A fixed length, len(edges) + 1, whatever the swarm
      size, with (cap + 1)^(len(edges) + 1) values, so the Q tables stay bounded.

    Attributes:
        width_m, height_m: Area (m).
        cell_m: Horizontal box size (m).
        altitude_min_m, altitude_max_m: Flight band (m).
        altitude_levels: Number of altitude bins in the band.
        distance_edges_m: Increasing bin edges (m) of the neighbour distances.
        neighbours: False for a state of the 3-D position only (CQL's), without the distances.
        neighbour_state: ``all`` or ``locality``, see above.
        locality_m: Largest distance (m) of a neighbour counted by ``locality``.
        locality_count_max: Largest count per bin of ``locality`` (more count as this many).
    """

    width_m: float
    height_m: float
    cell_m: float
    altitude_min_m: float
    altitude_max_m: float
    altitude_levels: int
    distance_edges_m: tuple[float, ...]
    neighbours: bool = True
    neighbour_state: str = "all"
    locality_m: float = math.inf
    locality_count_max: int = 3

    def __post_init__(self) -> None:
        if self.neighbour_state not in NEIGHBOUR_STATES:
            raise ValueError(f"unknown neighbour_state {self.neighbour_state!r}")

    def describe(self) -> dict:
        """The fields that define the space, for policy files: the ``locality`` fields only
        when they are used, so that files saved before they existed keep loading."""
        out = asdict(self)
        if self.neighbour_state == "all":
            for k in ("neighbour_state", "locality_m", "locality_count_max"):
                del out[k]
        return out

    def length(self, n_agents: int) -> int:
        """Length of a state tuple in a run of ``n_agents`` UAVs."""
        if not self.neighbours:
            return 3
        return 3 + (n_agents - 1 if self.neighbour_state == "all" else len(self.distance_edges_m) + 1)

    def state(self, obs: Observation) -> tuple[int, ...]:
        """The discrete state of an observation."""
        x, y, h = obs.position_m.tolist()
        nx_ = max(1, math.ceil(self.width_m / self.cell_m))
        ny_ = max(1, math.ceil(self.height_m / self.cell_m))
        ix = min(max(int(x // self.cell_m), 0), nx_ - 1)
        iy = min(max(int(y // self.cell_m), 0), ny_ - 1)
        band = self.altitude_max_m - self.altitude_min_m
        frac = (h - self.altitude_min_m) / band if band > 0 else 0.0
        ih = min(max(int(frac * self.altitude_levels), 0), self.altitude_levels - 1)
        if not self.neighbours:
            return (ix, iy, ih)
        edges = self.distance_edges_m
        if self.neighbour_state == "locality":
            counts = [0] * (len(edges) + 1)
            for d in obs.neighbour_distances_m.tolist():
                if d <= self.locality_m:  # False for NaN: a UAV no longer flying is nobody's neighbour
                    counts[bisect_right(edges, d)] += 1
            cap = self.locality_count_max
            return (ix, iy, ih, *(min(c, cap) for c in counts))
        gone = len(edges) + 1
        d = obs.neighbour_distances_m
        if len(d) <= _FEW_NEIGHBOURS:
            dist_bins = [gone if x != x else bisect_right(edges, x) for x in d.tolist()]
        else:  # the same bins on an array (NaN sorts last, then takes its own bin)
            bins = np.searchsorted(edges, d, side="right")
            bins[np.isnan(d)] = gone
            dist_bins = bins.tolist()
        return (ix, iy, ih, *dist_bins)


class DQLSIPolicy:
    """Decentralised Q-learning with local sensory information, for one UAV.

    With a position-only :class:`StateSpace` it is also the Q-learner of a CQL UAV, whose
    caller supplies the cluster reward.

    Epsilon-greedy on its own Q table; ties between equal Q values are broken at random by the
    policy's own stream. Q tables persist across the episodes of a run. In evaluation episodes
    it acts greedily and does not learn.

    Args:
        space: The state discretisation.
        rng: The policy's own random stream.
        learning_rate: alpha of Eq. 7.
        discount: gamma of Eq. 7.
        episodes: Learning episodes of the run (for the epsilon schedule).
        schedule, epsilon_start, epsilon_end: See :func:`epsilon_at`.
        goal: When the agent has reached its goal (:mod:`uavbs_des.models.goal`); never by default.
    """

    def __init__(
        self,
        space: StateSpace,
        rng: np.random.Generator,
        learning_rate: float,
        discount: float,
        episodes: int,
        schedule: str = "authors",
        epsilon_start: float = 0.9888,
        epsilon_end: float = 0.0,
        goal: GoalRule | None = None,
    ) -> None:
        self.space = space
        self.goal = NoGoal() if goal is None else goal
        self.rng = rng
        self.learning_rate = learning_rate
        self.discount = discount
        self.episodes = episodes
        self.schedule = schedule
        self.epsilon_start = epsilon_start
        self.epsilon_end = epsilon_end
        self.q = QTable()
        self.learning = True
        self.epsilon = epsilon_start
        self._memo: tuple[Observation | None, tuple[int, ...], int] = (None, (), 0)

    def state(self, obs: Observation) -> tuple[int, ...]:
        """The discrete state of ``obs`` (remembered for the last observation seen)."""
        return self._state_key(obs)[0]

    def _state_key(self, obs: Observation) -> tuple[tuple[int, ...], int]:
        """(state, its Q-table code) of ``obs``, remembered for the last observation seen."""
        last, st, key = self._memo
        if last is not obs:
            st = self.space.state(obs)
            key = self.q.key(st)
            self._memo = (obs, st, key)
        return st, key

    def begin_episode(self, episode: int, learning: bool) -> None:
        self.learning = learning
        self.goal.reset()
        self.epsilon = (
            epsilon_at(episode, self.episodes, self.schedule, self.epsilon_start, self.epsilon_end) if learning else 0.0
        )

    def act(self, obs: Observation) -> int:
        if self.epsilon > 0.0 and self.rng.random() < self.epsilon:
            return int(self.rng.integers(N_ACTIONS))
        # Python floats: for seven values, faster than numpy calls (the same maxima and ties).
        q = self.q.values_at(self._state_key(obs)[1]).tolist()
        top = max(q)
        best = [a for a, v in enumerate(q) if v == top]
        return best[0] if len(best) == 1 else int(self.rng.choice(best))

    def goal_reached(self, obs: Observation) -> bool:
        return self.goal.reached(obs)

    def learn(self, obs: Observation, action: int, reward: float, next_obs: Observation) -> None:
        if not self.learning:
            return
        key = self._state_key(obs)[1]
        # Reaching the goal ends the agent's episode (Algorithm 1): a terminal transition.
        future = 0.0 if next_obs.at_goal else max(self.q.values_at(self._state_key(next_obs)[1]).tolist())
        target = reward + self.discount * future
        self.q.update_at(key, action, target, self.learning_rate)
