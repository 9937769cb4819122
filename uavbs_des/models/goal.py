"""When an agent has reached its goal (Algorithm 1: "an episode ends when goal is Reached or
UAV-BS dies or maxStep is reached").

The paper does not define the goal. The authors' code (DMARL, ``action_selection.m``,
``MAIN_DQLSI.m``) forces an agent whose own count reaches the cap (150) to "stationary" and
counts it as at its goal; hand-placed goal boxes play the same part there. Hand-placed boxes
would tell the agents the answer, so :class:`Plateau` stands in for them: an agent is at its
goal once the local overall score C^o it observes (its own score plus the neighbour scores it
has received, the quantity of Eq. 8's cooperative factor) has not reached a new maximum of the
episode for ``patience`` decisions. See docs/MODEL.md, "The goal".

A rule is fed the agent's observation after each of its decisions and says whether the agent
is now at its goal. Rules are pure: their state is reset per episode by the policy owning them.
"""

from __future__ import annotations

import math
from typing import Protocol

from uavbs_des.models.policy import Observation

#: The scenario's ``learning.goal`` choices.
GOALS = ("none", "cap", "plateau", "cap_or_plateau")


class GoalRule(Protocol):
    def reset(self) -> None:
        """Forget the episode: called before each episode."""

    def reached(self, obs: Observation) -> bool:
        """Whether the agent is at its goal after the decision that led to ``obs``; called
        once per decision, in order."""


class NoGoal:
    """Never: episodes end on batteries or ``learning.max_steps`` only."""

    def reset(self) -> None:
        pass

    def reached(self, obs: Observation) -> bool:
        return False


class Cap:
    """The authors' rule: the agent's own score C has reached ``cap`` (``uavs.max_devices``)."""

    def __init__(self, cap: int) -> None:
        self.cap = cap

    def reset(self) -> None:
        pass

    def reached(self, obs: Observation) -> bool:
        return obs.score >= self.cap


class Plateau:
    """C^o has not reached a new maximum of the episode for ``patience`` decisions.

    The first observation fed sets the maximum; each later one either beats it (the count
    restarts) or not (the count grows); the rule fires when the count reaches ``patience``.
    """

    def __init__(self, patience: int) -> None:
        if patience < 1:
            raise ValueError(f"patience must be at least 1, got {patience}")
        self.patience = patience
        self.reset()

    def reset(self) -> None:
        self.best = -math.inf
        self.since_best = 0

    def reached(self, obs: Observation) -> bool:
        if obs.local_total > self.best:
            self.best, self.since_best = obs.local_total, 0
        else:
            self.since_best += 1
        return self.since_best >= self.patience


class AnyOf:
    """The first of several rules to fire (every rule sees every observation)."""

    def __init__(self, *rules: GoalRule) -> None:
        self.rules = rules

    def reset(self) -> None:
        for r in self.rules:
            r.reset()

    def reached(self, obs: Observation) -> bool:
        return any([r.reached(obs) for r in self.rules])  # a list: every rule updates its state


def make_goal(name: str, cap: int, patience: int) -> GoalRule:
    """The rule ``learning.goal = name``; ``cap`` in devices, ``patience`` in decisions."""
    if name == "none":
        return NoGoal()
    if name == "cap":
        return Cap(cap)
    if name == "plateau":
        return Plateau(patience)
    if name == "cap_or_plateau":
        return AnyOf(Cap(cap), Plateau(patience))
    raise ValueError(f"unknown goal {name!r}; allowed: {', '.join(GOALS)}")
