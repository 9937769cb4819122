"""A UAV-BS agent: a SimPy process that observes, acts, flies, broadcasts and learns.

One decision of period delta_t, at instants t, t + delta_t, ...:

1. observe (position, neighbour distances, own score, scores received) and ask the policy for
   one of the seven actions;
2. fly it: move step/speed seconds at the flight speed, hover for the rest of the period,
   drawing P(V) from the battery -- if the battery runs out the UAV dies at that exact instant;
3. at t + delta_t (normal phase): measure the own score and broadcast it;
4. at t + delta_t (late phase, see :mod:`actors.timing`): read the neighbour scores received,
   compute the reward of Eq. 8 and hand the transition to the policy.

A UAV leaves the episode when it dies (battery, :meth:`UAV.kill`) or after its last step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import simpy

from actors.battery import Battery
from actors.broadcast import Inbox
from actors.timing import Late
from uavbs_des.policy import ACTION_UNIT, Observation, Policy
from uavbs_des.reward import dqlsi_reward

if TYPE_CHECKING:
    from actors.world import World

_KILL = "kill"
_BATTERY_CHANGED = "battery_changed"


class _Death(Exception):
    def __init__(self, cause: str) -> None:
        self.cause = cause


@dataclass
class AgentRecord:
    """What one agent did in one episode."""

    reward: float = 0.0
    energy_j: float = 0.0
    steps: int = 0
    score_sum: int = 0
    score_final: int = 0
    death_s: float = math.nan
    death_cause: str = ""
    end_s: float = math.nan
    scores: list[int] = field(default_factory=list)


class UAV:
    """One UAV-BS agent of an episode.

    Args:
        world: The episode it belongs to.
        index: Its index (0-based).
        policy: Its decision maker (kept across episodes by the caller).
        battery: Its battery.
        start_delay_s: Delay (s) before its first decision.
    """

    def __init__(self, world: World, index: int, policy: Policy, battery: Battery, start_delay_s: float) -> None:
        self.world = world
        self.env: simpy.Environment = world.env
        self.index = index
        self.policy = policy
        self.battery = battery
        self.start_delay_s = start_delay_s
        self.inbox = Inbox(world.n_uavs)
        self.record = AgentRecord()
        self.active = True
        self._flying = False
        self.process = self.env.process(self._run())

    # --- hooks for events (failures, faults) ---------------------------------------------

    def kill(self, cause: str = "killed") -> bool:
        """End this UAV now (a failure); returns False if it had already left."""
        if not self.active:
            return False
        self.process.interrupt((_KILL, cause))
        return True

    def drain_battery(self, fraction: float) -> float:
        """A battery fault: lose ``fraction`` of the remaining charge now; returns J lost."""
        if not self.active:
            return 0.0
        lost = self.battery.drain_fraction(fraction)
        if self._flying:  # the instant of exhaustion moved: let the flight recompute it
            self.process.interrupt((_BATTERY_CHANGED, ""))
        return lost

    # --- the process --------------------------------------------------------------------

    def _run(self):
        try:
            yield from self._life()
            self._leave(math.nan, "")
        except _Death as d:
            self._leave(self.env.now, d.cause)
        except simpy.Interrupt as i:  # a kill outside a flight
            self._leave(self.env.now, i.cause[1])

    def _life(self):
        env, w, rec = self.env, self.world, self.record
        if self.start_delay_s > 0.0:
            yield env.timeout(self.start_delay_s)
        obs = self.observe(0, w.scores()[self.index])
        prev_score, prev_total, prev_energy = obs.score, obs.local_total, None
        period = w.broadcast_period_steps
        for step in range(w.max_steps):
            action = self.policy.act(obs)
            energy = yield from self._fly(action)
            score = int(w.scores()[self.index])
            if step % period == 0:
                w.channel.broadcast(self.index, score, step)
            yield Late(env)
            next_obs = self.observe(step + 1, score)
            reward = dqlsi_reward(
                score,
                prev_score,
                next_obs.local_total,
                prev_total,
                energy,
                energy if prev_energy is None else prev_energy,
            )
            self.policy.learn(obs, action, reward, next_obs)
            rec.reward += reward
            rec.steps += 1
            rec.score_sum += score
            rec.score_final = score
            rec.scores.append(score)
            obs, prev_score, prev_total, prev_energy = next_obs, score, next_obs.local_total, energy

    def observe(self, step: int, score: int) -> Observation:
        """The agent's local observation now, with its own score ``score``."""
        w, now = self.world, self.env.now
        xyz = w.uav_xyz_now()
        d = np.sqrt(((xyz - xyz[self.index]) ** 2).sum(axis=1))
        d[~w.active_mask()] = np.nan
        others = np.arange(w.n_uavs) != self.index
        scores, ages = self.inbox.view(now, w.max_age_s)
        return Observation(
            agent=self.index,
            time_s=now,
            step=step,
            position_m=xyz[self.index].copy(),
            neighbour_distances_m=d[others],
            score=int(score),
            neighbour_scores=scores[others],
            neighbour_ages_s=ages[others],
            energy_used_j=self.record.energy_j,
            battery_j=self.battery.level_j,
        )

    def _fly(self, action: int):
        """Fly one action; returns its energy (J). Raises _Death if the battery runs out."""
        w = self.world
        pos = w.uav_position(self.index)
        unit = ACTION_UNIT[action]
        step = w.vertical_step_m if unit[2] else w.horizontal_step_m
        target = np.clip(pos + unit * step, w.lower, w.upper)
        dist = float(np.sqrt(((target - pos) ** 2).sum()))
        t_fly = dist / w.speed_mps
        energy = 0.0
        if t_fly > 0.0:
            w.set_uav_leg(self.index, pos, (target - pos) / t_fly)
            energy += yield from self._spend(t_fly, w.power_move_w)
            w.set_uav_leg(self.index, target, np.zeros(3))
        t_hover = w.decision_period_s - t_fly
        if t_hover > 0.0:
            energy += yield from self._spend(t_hover, w.power_hover_w)
        return energy

    def _spend(self, duration_s: float, power_w: float):
        """Hold a constant power for ``duration_s``; the battery may run out on the way."""
        env, battery = self.env, self.battery
        end = env.now + duration_s
        spent = 0.0
        while True:
            left = end - env.now
            t_empty = battery.time_to_empty(power_w)
            wait = min(left, t_empty)
            start = env.now
            self._flying = True
            try:
                yield env.timeout(wait)
            except simpy.Interrupt as i:
                self._flying = False
                self._draw(power_w * (env.now - start))
                spent += power_w * (env.now - start)
                if i.cause[0] == _KILL:
                    raise _Death(i.cause[1]) from None
                continue  # battery changed: recompute the instant it runs out
            self._flying = False
            self._draw(power_w * wait)
            spent += power_w * wait
            if t_empty <= left:
                battery.level_j = 0.0
                raise _Death("battery")
            return spent

    def _draw(self, energy_j: float) -> None:
        self.battery.draw(energy_j)
        self.record.energy_j += energy_j

    def _leave(self, death_s: float, cause: str) -> None:
        self.active = False
        self._flying = False
        self.record.death_s = death_s
        self.record.death_cause = cause
        self.record.end_s = self.env.now
        self.world.uav_left(self.index, cause)
