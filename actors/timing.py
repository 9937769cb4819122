"""Ordering of simultaneous events.

SimPy processes events of equal time by priority, then by creation order. A decision of a UAV
ends with two phases at the same instant: the *normal* phase (arrive, measure the own score,
broadcast it) and the *late* phase (read the neighbour scores received, compute the reward,
learn). Every zero-delay message sent in the normal phase of an instant is delivered before
any agent's late phase of that instant, so with a perfect channel every agent sees every
neighbour's current score -- the paper's assumption -- whatever the order of the processes.
The monitor samples the network in a *last* phase, after every agent's late phase (in which a
UAV that made its last step leaves), so a sample sees the instant's final state.
"""

from __future__ import annotations

import simpy
from simpy.events import NORMAL

#: Priority of the late phase: after every NORMAL (1) and URGENT (0) event of the same instant.
LATE = NORMAL + 1
#: Priority of the monitor's samples: after every late phase of the same instant.
LAST = LATE + 1


class Late(simpy.Event):
    """An event that fires at the current instant, after all normal events of that instant.

    Args:
        env: The environment.
        priority: :data:`LATE` (an agent's late phase) or :data:`LAST` (the monitor).
    """

    def __init__(self, env: simpy.Environment, priority: int = LATE) -> None:
        # Same initialisation as simpy.Timeout, with another priority.
        self.env = env
        self.callbacks = []
        self._value = None
        self._ok = True
        env.schedule(self, priority, 0)
