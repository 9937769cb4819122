"""What an agent sees and the interface every policy implements.

The UAV actor (``actors.uav``) builds an :class:`Observation` at each decision, asks its
policy for one of the seven :data:`ACTIONS`, flies it, computes the reward, asks the policy
whether it has reached its goal (:meth:`GoalAware.goal_reached`, if the policy has one) and
hands the transition back with :meth:`Policy.learn`. DQLSI (:mod:`uavbs_des.models.qlearning`) is one policy;
the baselines and external learners (through the PettingZoo environment) plug in the same way.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

#: The paper's seven actions, as (dx, dy, dz) unit moves. Forward is +y (north), right is +x.
ACTIONS: tuple[str, ...] = ("up", "down", "forward", "backward", "left", "right", "stationary")
ACTION_UNIT = np.array([[0, 0, 1], [0, 0, -1], [0, 1, 0], [0, -1, 0], [-1, 0, 0], [1, 0, 0], [0, 0, 0]], dtype=float)
STATIONARY = ACTIONS.index("stationary")


@dataclass(frozen=True)
class Observation:
    """An agent's local view at one decision instant.

    Attributes:
        agent: Index of the UAV.
        time_s: Simulation time (s).
        step: Decision step within the episode (0 at the first decision).
        position_m: (x, y, h) of the UAV (m).
        neighbour_distances_m: 3-D distance (m) to every other UAV, in index order, NaN for a
            UAV that is no longer flying or not sensed; sensed on board or learnt from the
            broadcasts, see :mod:`uavbs_des.models.sensing`.
        score: C, devices this UAV serves now.
        neighbour_scores: Latest score received from every other UAV, NaN if none received.
        neighbour_ages_s: Age (s) of those scores, NaN if none received.
        energy_used_j: Propulsion energy used so far in this episode (J).
        battery_j: Energy left in the battery (J).
        local_total: C^o, own score plus the score held of every neighbour still flying
            (missing ones, and those of neighbours sensed to have left, count 0).
        at_goal: The agent reached its goal at this observation (a terminal transition).
    """

    agent: int
    time_s: float
    step: int
    position_m: np.ndarray
    neighbour_distances_m: np.ndarray
    score: int
    neighbour_scores: np.ndarray
    neighbour_ages_s: np.ndarray
    energy_used_j: float
    battery_j: float
    local_total: float
    at_goal: bool = False


class Policy(Protocol):
    """A decision maker for one UAV; it lives across the episodes of a run."""

    def begin_episode(self, episode: int, learning: bool) -> None:
        """Called before each episode; ``learning`` is False in evaluation episodes."""

    def act(self, obs: Observation) -> int:
        """Index into :data:`ACTIONS` for the next step, decided on ``obs``.

        Always an index: a policy that cannot always decide at once (a UAV waiting for its
        controller's command, one driven by an external learner) says so to the UAV actor
        through an actor-side hook (``actors.deferred.Deferred``), which waits, hovering, and
        then asks :meth:`act`; waiting is the actor's business, not the policy's.
        """

    def learn(self, obs: Observation, action: int, reward: float, next_obs: Observation) -> None:
        """One transition (terminal when ``next_obs.at_goal``); ignored in evaluation episodes."""


@runtime_checkable
class GoalAware(Protocol):
    """A policy that can reach a goal (DQLSI's goal rule, the baselines' placements); a policy
    that does not implement it never reaches one. The UAV actor checks for it once, when the
    UAV is built."""

    def goal_reached(self, obs: Observation) -> bool:
        """Whether the agent is at its goal after the decision that led to ``obs`` (called once
        per decision, before :meth:`Policy.learn`); from then on the UAV holds (see
        ``actors.uav``)."""
