"""Ordering of simultaneous events.

SimPy processes events of equal time by priority, then by creation order. A decision of a UAV
ends with two phases at the same instant: the *normal* phase (arrive, measure the own score,
broadcast it) and the *late* phase (read the neighbour scores received, compute the reward,
learn). Every zero-delay message sent in the normal phase of an instant is delivered before
any agent's late phase of that instant, so with a perfect channel every agent sees every
neighbour's current score -- the paper's assumption -- whatever the order of the processes.
"""

from __future__ import annotations

import simpy
from simpy.events import NORMAL

#: Priority of the late phase: after every NORMAL (1) and URGENT (0) event of the same instant.
LATE = NORMAL + 1


class Late(simpy.Event):
    """An event that fires at the current instant, after all normal events of that instant."""

    def __init__(self, env: simpy.Environment) -> None:
        # Same initialisation as simpy.Timeout, with another priority.
        self.env = env
        self.callbacks = []
        self._value = None
        self._ok = True
        env.schedule(self, LATE, 0)
