"""What an agent sends, and when: the messaging policies of ``broadcast.policy``.

After each decision an agent may broadcast its connection score C. A messaging policy, a
class registered by name in :data:`MESSAGING_POLICIES` (the way rewards and mobility models
are), decides at each of these opportunities whether to send and what value goes out:

* ``always`` (the default): every decision, the score as it is -- the paper's behaviour;
* ``every_k``: every ``broadcast.period_steps``-th decision;
* ``on_change``: when the score has moved by at least ``broadcast.change_threshold`` devices
  since the agent last sent, or after ``broadcast.heartbeat_s`` of silence (event-triggered
  sending with a heartbeat);
* ``quantised``: every decision, the score coded in ``broadcast.score_bits`` bits over
  [0, ``uavs.max_devices``], so E = score_bits; the receiver holds the decoded value, which
  carries the quantisation error (at most half a step);
* ``learned``: each agent learns when to send with its own tabular Q values over {send, skip}
  (a gate beside its movement Q table, as IC3Net's gate sits beside its policy), rewarded by
  Eq. 8 minus ``learning.bit_cost`` x the bits it sent that step.

A policy builds one :class:`Gate` per agent (or None: send every opportunity, as is, the
fast path); the run keeps the gates across episodes, as it keeps the policies, so a learned
gate's Q values carry over. Nothing here involves SimPy.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from uavbs_des.models.checks import Param, integer, number
from uavbs_des.models.keys import DEVICES_MAX, OURS, PAPER_IV, STEPS_MAX, TIME_MAX_S
from uavbs_des.models.qlearning import epsilon_at
from uavbs_des.models.registry import Registry

#: Entry-point group through which installed packages can provide messaging policies.
ENTRY_POINT_GROUP = "uavbs_des.models.messaging"

# Instants within this of each other are one (heartbeats of whole periods, in float sums).
_EPS_S = 1e-9


class Gate:
    """One agent's sending decisions in an episode."""

    def begin_episode(self, episode: int, learning: bool) -> None:
        """Called before each episode (a gate lives across the episodes of a run)."""

    def offer(self, step: int, now_s: float, score: int) -> float | None:
        """The value to broadcast at this opportunity, or None to stay silent."""
        return score

    def sent(self, bits: int) -> None:
        """The broadcast of the last :meth:`offer` cost ``bits`` (its copies x E)."""

    def reward(self, reward: float, terminal: bool) -> None:
        """The agent's reward (Eq. 8) of the step of the last :meth:`offer`."""


class MessagingPolicy:
    """A way of sending; subclass, register with :func:`register_messaging`.

    Attributes:
        params: The scenario keys only this policy uses, declared here (dotted key ->
            :class:`~uavbs_des.models.checks.Param`: checker, default, unit, meaning, source);
            the section's dataclass takes each as a field with
            :func:`uavbs_des.models.keys.shared`, as for a mobility model's keys. Any other
            policy refuses them at a value other than their default.
        keys: Their names (derived from :attr:`params`).
    """

    name: ClassVar[str] = ""
    params: ClassVar[Mapping[str, Param]] = {}
    keys: ClassVar[tuple[str, ...]] = ()

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cls.keys = tuple(cls.params)

    def __init__(self, broadcast: Any, learning: Any, max_devices: int) -> None:
        self.broadcast, self.learning, self.max_devices = broadcast, learning, max_devices

    def payload_bits(self) -> int:
        """E of the score part of a message (bit)."""
        return self.broadcast.message_bits

    def gate(self, agent: int, rng: np.random.Generator | None) -> Gate | None:
        """The gate of ``agent`` (``rng``: its own stream), or None to send every opportunity."""
        return None


MESSAGING_POLICIES: Registry[type[MessagingPolicy]] = Registry("messaging policy", MessagingPolicy, ENTRY_POINT_GROUP)
register_messaging = MESSAGING_POLICIES.register


def messaging_name(v: Any) -> str:
    """Checker of ``broadcast.policy``: a registered messaging policy's name."""
    return MESSAGING_POLICIES.check_name(v)


@register_messaging("always")
class Always(MessagingPolicy):
    """Every decision, the score as it is (the paper's)."""


@register_messaging("every_k")
class EveryK(MessagingPolicy):
    """Every ``broadcast.period_steps``-th decision (the agent applies the period)."""

    params = {
        "broadcast.period_steps": Param(
            integer(1, STEPS_MAX),
            1,
            "step",
            "every_k: an agent broadcasts every k-th decision (1 with every other policy).",
            PAPER_IV,
        ),
    }


# --- on_change -----------------------------------------------------------------------------


class OnChangeGate(Gate):
    """Send when the score moved by ``threshold`` since the last send, or after ``heartbeat_s``."""

    def __init__(self, threshold: float, heartbeat_s: float) -> None:
        self.threshold, self.heartbeat_s = threshold, heartbeat_s
        self.begin_episode(0, True)

    def begin_episode(self, episode: int, learning: bool) -> None:
        self.last_value: float | None = None
        self.last_sent_s = -math.inf

    def offer(self, step: int, now_s: float, score: int) -> float | None:
        moved = self.last_value is None or abs(score - self.last_value) >= self.threshold
        if moved or now_s - self.last_sent_s >= self.heartbeat_s - _EPS_S:
            self.last_value, self.last_sent_s = score, now_s
            return score
        return None


@register_messaging("on_change")
class OnChange(MessagingPolicy):
    """Event-triggered: send when the score moved enough, or as a heartbeat."""

    params = {
        "broadcast.change_threshold": Param(
            number(0, DEVICES_MAX, lo_open=True),
            1.0,
            "device",
            "on_change: a send when the score has moved by at least this since the last send (ours: any change).",
            OURS,
        ),
        "broadcast.heartbeat_s": Param(
            number(0, TIME_MAX_S, lo_open=True),
            10.0,
            "s",
            "on_change: a send after this long without one (ours: ten decision periods).",
            OURS,
        ),
    }

    def gate(self, agent: int, rng: np.random.Generator | None) -> Gate:
        return OnChangeGate(self.broadcast.change_threshold, self.broadcast.heartbeat_s)


# --- quantised -----------------------------------------------------------------------------


def quantisation_step(bits: int, max_value: float) -> float:
    """Step of a uniform quantiser of [0, ``max_value``] with 2^bits levels, both ends included."""
    return max_value / ((1 << bits) - 1)


def quantise(value: float, bits: int, max_value: float) -> tuple[int, float]:
    """(code, decoded value) of ``value`` in ``bits`` bits over [0, ``max_value``]; the decoded
    value is within half a step of ``value`` clipped to the range."""
    step = quantisation_step(bits, max_value)
    code = int(round(min(max(value, 0.0), max_value) / step))
    return code, code * step


class QuantisedGate(Gate):
    """Every opportunity; the value is the decoded quantised score."""

    def __init__(self, bits: int, max_value: float) -> None:
        self.bits, self.max_value = bits, max_value

    def offer(self, step: int, now_s: float, score: int) -> float | None:
        return quantise(score, self.bits, self.max_value)[1]


@register_messaging("quantised")
class Quantised(MessagingPolicy):
    """The score in ``broadcast.score_bits`` bits: E follows from it."""

    params = {
        "broadcast.score_bits": Param(
            integer(1, 32),
            8,
            "bit",
            "quantised: the score in this many bits over [0, uavs.max_devices]; E = score_bits (ours: "
            "8 bits, a step of 150 / 255 devices).",
            OURS,
        ),
    }

    def payload_bits(self) -> int:
        return self.broadcast.score_bits

    def gate(self, agent: int, rng: np.random.Generator | None) -> Gate:
        return QuantisedGate(self.broadcast.score_bits, float(self.max_devices))


# --- learned -------------------------------------------------------------------------------

#: Bin edges of the learned gate's state: |C - C last sent| (devices) and decisions since the
#: agent last sent; an agent that has not sent yet is in the last bins of both.
CHANGE_EDGES = (1, 3, 6)
SILENCE_EDGES = (2, 4, 8)
SEND, SKIP = 0, 1  # ties go to SEND (argmax's first): an untrained gate sends, as ``always``


class LearnedGate(Gate):
    """A tabular Q-learner over {send, skip} with a per-bit cost in its reward.

    Its state is (how far the score moved since the last send, how long the agent has been
    silent), binned by :data:`CHANGE_EDGES` and :data:`SILENCE_EDGES`: 4 x 4 states, 2 actions.
    The transition of one opportunity ends at the next: Q(s, a) += alpha (r - cost x bits +
    gamma max Q(s', .) - Q(s, a)); terminal (the agent reached its goal) without the
    bootstrap. Exploration: epsilon-greedy on the run's schedule (``learning.epsilon_*``);
    greedy and frozen in evaluation episodes.
    """

    def __init__(self, rng: np.random.Generator, learning: Any, bit_cost: float) -> None:
        self.rng, self.lr, self.bit_cost = rng, learning, bit_cost
        self.q = np.zeros(((len(CHANGE_EDGES) + 1) * (len(SILENCE_EDGES) + 1), 2))
        self.epsilon = 0.0
        self.learning = True
        self.begin_episode(0, True)

    def begin_episode(self, episode: int, learning: bool) -> None:
        lr = self.lr
        self.learning = learning
        self.epsilon = (
            epsilon_at(episode, lr.episodes, lr.epsilon_schedule, lr.epsilon_start, lr.epsilon_end) if learning else 0.0
        )
        self.last_value: float | None = None
        self.last_step = -1
        self._pending: list | None = None  # [state, action, bits, reward or None]

    def state(self, step: int, score: int) -> int:
        """Index of the gate's state at this opportunity."""
        if self.last_value is None:
            return len(self.q) - 1
        c = bisect_right(CHANGE_EDGES, abs(score - self.last_value))
        s = bisect_right(SILENCE_EDGES, step - self.last_step)
        return c * (len(SILENCE_EDGES) + 1) + s

    def offer(self, step: int, now_s: float, score: int) -> float | None:
        s = self.state(step, score)
        pend = self._pending
        if pend is not None and pend[3] is not None and self.learning:
            target = pend[3] + self.lr.discount * float(self.q[s].max())
            self._update(pend[0], pend[1], target)
        if self.epsilon > 0.0 and self.rng.random() < self.epsilon:
            a = int(self.rng.integers(2))
        else:
            a = int(np.argmax(self.q[s]))
        self._pending = [s, a, 0, None]
        if a == SKIP:
            return None
        self.last_value, self.last_step = score, step
        return score

    def sent(self, bits: int) -> None:
        if self._pending is not None:
            self._pending[2] += bits

    def reward(self, reward: float, terminal: bool) -> None:
        pend = self._pending
        if pend is None or pend[3] is not None or not self.learning:
            return
        pend[3] = reward - self.bit_cost * pend[2]
        if terminal:
            self._update(pend[0], pend[1], pend[3])
            self._pending = None

    def _update(self, s: int, a: int, target: float) -> None:
        self.q[s, a] += self.lr.learning_rate * (target - self.q[s, a])


@register_messaging("learned")
class Learned(MessagingPolicy):
    """Each agent learns when to send (its own send/skip Q table), at a cost per bit."""

    params = {
        "learning.bit_cost": Param(
            number(0, 1e6),
            0.0,
            "1/bit",
            "broadcast.policy = learned: reward lost per bit sent, in the send/skip gate's reward (Eq. 8 minus "
            "bit_cost x bits).",
            OURS,
        ),
    }

    def gate(self, agent: int, rng: np.random.Generator | None) -> Gate:
        if rng is None:
            raise ValueError("a learned gate needs its own random stream")
        return LearnedGate(rng, self.learning, self.learning.bit_cost)


def make_messaging(broadcast: Any, learning: Any, max_devices: int) -> MessagingPolicy:
    """The messaging policy of ``broadcast.policy`` with the scenario's sections."""
    cls = MESSAGING_POLICIES.lookup(broadcast.policy)
    if cls is None:
        raise ValueError(f"unknown messaging policy {broadcast.policy!r}")
    return cls(broadcast, learning, max_devices)
