"""A UAV-BS agent: a SimPy process that observes, acts, flies, broadcasts and learns.

One decision of period delta_t, at instants t, t + delta_t, ...:

1. observe (position, neighbour distances, own score, scores received) and ask the policy for
   one of the seven actions;
2. fly it: move step/speed seconds at the flight speed, hover for the rest of the period,
   drawing P(V) from the battery -- if the battery runs out the UAV dies at that exact instant
   (:mod:`actors.battery` computes it);
3. at t + delta_t (normal phase): measure the own score and broadcast it;
4. at t + delta_t (late phase, see :mod:`actors.timing`): read the neighbour scores received,
   compute the reward (the scenario's strategy, Eq. 8 by default), ask the policy whether the
   agent has reached its goal, and hand the transition (terminal if so) to the policy.

Once at its goal the agent holds: it hovers where it is (drawing hover power), keeps serving
and broadcasting its score every period, and neither decides nor learns, until the episode ends
(:class:`actors.world.World` ends it when every flying agent is at its goal). It does not
resume if its devices drift away: Algorithm 1 ends the agent's episode at its goal.

A UAV leaves the episode when it dies (battery, :meth:`UAV.kill`) or after its last step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import simpy

from actors.battery import RECOMPUTE, Battery, Depleted, PowerProfile
from actors.broadcast import Inbox
from actors.deferred import Deferred
from actors.ports import UAVWorld
from actors.timing import Late
from uavbs_des.models.messaging import Gate
from uavbs_des.models.policy import ACTION_UNIT, STATIONARY, GoalAware, Observation, Policy
from uavbs_des.models.reward import flying_total
from uavbs_des.models.sensing import received_distances
from uavbs_des.models.streams import stream

_KILL = "kill"
_UNITS = ACTION_UNIT.tolist()  # the actions' unit moves as Python floats


@dataclass
class AgentRecord:
    """What one agent did in one episode.

    Attributes:
        reward: Sum of its rewards (Eq. 8).
        energy_j: Propulsion energy drawn (J).
        steps: Decision periods flown, including those held at the goal.
        held_steps: Of those, the periods held at the goal (no decision, no learning).
        score_sum, score_final, scores: Its own score C after each period: sum, last, all.
        death_s, death_cause: When and why it died (NaN and "" if it did not).
        end_s: When it left the episode (NaN while it has not).
        goal_s: When it reached its goal (s), NaN if it has not.
        energy_to_goal_j: Energy drawn from take-off to its goal (J), or, if it never reached
            it, until it left.
        battery_at_goal_j: Battery left when it reached its goal (J), NaN if it did not.
        age_sum_s, ages_used: Sum of the ages (s) of the neighbour scores held by the
            observations it decided and learnt on (the first, and the one after each decision
            it learnt from), and how many they were: their mean is the mean age of the scores
            it used.
    """

    reward: float = 0.0
    energy_j: float = 0.0
    steps: int = 0
    held_steps: int = 0
    score_sum: int = 0
    score_final: int = 0
    death_s: float = math.nan
    death_cause: str = ""
    end_s: float = math.nan
    goal_s: float = math.nan
    energy_to_goal_j: float = math.nan
    battery_at_goal_j: float = math.nan
    scores: list[int] = field(default_factory=list)
    age_sum_s: float = 0.0
    ages_used: int = 0


class UAV:
    """One UAV-BS agent of an episode.

    Args:
        world: The episode it belongs to (:class:`actors.world.World`, seen as
            :class:`actors.ports.UAVWorld`).
        index: Its index (0-based).
        policy: Its decision maker (kept across episodes by the caller).
        battery: Its battery.
        start_delay_s: Delay (s) before its first decision.
        gate: Its messaging gate (:mod:`uavbs_des.models.messaging`), None to broadcast every
            period as is.
    """

    def __init__(
        self,
        world: UAVWorld,
        index: int,
        policy: Policy,
        battery: Battery,
        start_delay_s: float,
        gate: Gate | None = None,
    ) -> None:
        self.world = world
        self.env: simpy.Environment = world.env
        self.index = index
        self.policy = policy
        self.battery = battery
        self.start_delay_s = start_delay_s
        self.inbox = Inbox(world.n_uavs, world.channel.trace)
        world.channel.attach(index, self.inbox)  # the channel delivers into it while it flies
        self._gate = gate
        # The sensor's noise draws, its own stream: only made when there is noise to draw.
        noisy = world.sensing.noise_m > 0.0
        self._sensing_rng = stream(world.seed, "uav", index, "sensing", world.episode) if noisy else None
        # Out of step: its own clock's drift (one draw per run: the same oscillator in every
        # episode) and a jitter draw per decision, each from its own stream, made only if used.
        self.period_s = world.decision_period_s
        if world.clock_drift_ppm > 0.0:
            drift = world.clock_drift_ppm * 1e-6 * (2.0 * stream(world.seed, "uav", index, "clock").random() - 1.0)
            self.period_s *= 1.0 + drift
        self._jitter_s = world.decision_jitter_s
        self._jitter_rng = stream(world.seed, "uav", index, "jitter", world.episode) if self._jitter_s > 0.0 else None
        self.record = AgentRecord()
        self.active = True
        self.at_goal = False
        #: e_t of its latest step (J; learning.energy_term), for a team reward; NaN before its first.
        self.energy_term_j = math.nan
        # Optional hooks, declared protocols: without a goal rule a UAV never holds; a Deferred
        # policy's decisions may wait for a message.
        self._goal_reached = policy.goal_reached if isinstance(policy, GoalAware) else None
        self._until_ready = policy.until_ready if isinstance(policy, Deferred) else None
        self._box = tuple(zip(world.lower.tolist(), world.upper.tolist(), strict=True))  # (lower, upper) per axis (m)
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
        self._drawn(self.battery.settle(self.env.now))  # the energy flown so far leaves first
        lost = self.battery.drain_fraction(fraction)
        if self.battery.discharging:  # the instant of exhaustion moved: let the flight recompute it
            self.process.interrupt((RECOMPUTE, ""))
        return lost

    # --- the process --------------------------------------------------------------------

    def _run(self):
        try:
            yield from self._life()
            if self.world.reward.uses_team:  # the instant's team view still counts this UAV (World.team)
                self.world.team()
            self._leave(math.nan, "")
        except Depleted:  # the battery ran out (actors.battery), at this instant
            self._leave(self.env.now, "battery")
        except simpy.Interrupt as i:  # a kill, in flight or not
            self._leave(self.env.now, i.cause[1])

    def _life(self):
        env, w, rec = self.env, self.world, self.record
        if self.start_delay_s > 0.0:
            yield env.timeout(self.start_delay_s)
        obs = self.observe(0, w.scores()[self.index])
        self._count_ages(obs)
        prev_e = None
        average = w.average_energy_term
        for step in range(w.max_steps):
            if self.at_goal:
                action = STATIONARY
            else:
                ready = None if self._until_ready is None else self._until_ready(obs)
                if ready is not None:  # the decision waits for a message (a command, an external agent)
                    yield from self._hover_until(ready)
                action = self.policy.act(obs)
            energy = yield from self._fly(int(action))
            score = int(w.scores()[self.index])
            if step % w.channel.p.period_steps == 0:  # read each step: an event may retune it
                if self._gate is None:
                    w.channel.broadcast(self.index, score, step)
                else:
                    self._offer(step, score)
            rec.steps += 1
            rec.held_steps += self.at_goal
            rec.score_sum += score
            rec.score_final = score
            rec.scores.append(score)
            # e_t of Eq. 8: the paper's "average energy" (energy so far per decision), or the step's;
            # set before the late phase, so that a team reward there sees every UAV's of this step.
            self.energy_term_j = e = rec.energy_j / rec.steps if average else energy
            yield Late(env)  # the episode may end before it: this step is counted, with its bits
            if self.at_goal:  # holding: nothing to decide or learn
                continue
            next_obs = self.observe(step + 1, score)
            self._count_ages(next_obs)
            if w.reward.uses_team:
                reward = w.reward(obs, next_obs, e, e if prev_e is None else prev_e, team=w.team())
            else:
                reward = w.reward(obs, next_obs, e, e if prev_e is None else prev_e)
            if self._goal_reached is not None and self._goal_reached(next_obs):
                next_obs = replace(next_obs, at_goal=True)
            if self._gate is not None:
                self._gate.reward(reward, next_obs.at_goal)
            self.policy.learn(obs, action, reward, next_obs)
            rec.reward += reward
            if next_obs.at_goal:
                self._reach_goal()
            obs, prev_e = next_obs, e

    def _count_ages(self, obs: Observation) -> None:
        """Add the ages of the neighbour scores an observation the agent uses holds (not NaN;
        a loop: few neighbours) to its record, for the mean age of the scores used."""
        rec, total, count = self.record, 0.0, 0
        for a in obs.neighbour_ages_s.tolist():
            if a == a:
                total += a
                count += 1
        rec.age_sum_s += total
        rec.ages_used += count

    def _offer(self, step: int, score: int) -> None:
        """Ask the messaging gate whether (and what) to broadcast now."""
        value = self._gate.offer(step, self.env.now, score)
        if value is not None:
            ch = self.world.channel
            self._gate.sent(ch.broadcast(self.index, value, step) * ch.p.copy_bits)

    def _reach_goal(self) -> None:
        rec = self.record
        self.at_goal = True
        rec.goal_s, rec.energy_to_goal_j, rec.battery_at_goal_j = self.env.now, rec.energy_j, self.battery.level_j
        self.world.uav_reached_goal(self.index)

    def observe(self, step: int, score: int) -> Observation:
        """The agent's local observation now, with its own score ``score``."""
        w, now = self.world, self.env.now
        xyz = w.uav_xyz_now()
        if w.sensing.from_messages:  # the latest positions received, aged like the scores
            d = received_distances(xyz[self.index], self.inbox.positions(now, w.max_age_s))
        else:
            d = w.sensed_distances(self.index, self._sensing_rng)
        others = w.others[self.index]
        scores, ages = self.inbox.view(now, w.max_age_s)
        held, dist = scores[others], d[others]
        return Observation(
            agent=self.index,
            time_s=now,
            step=step,
            position_m=xyz[self.index].copy(),
            neighbour_distances_m=dist,
            score=int(score),
            neighbour_scores=held,
            neighbour_ages_s=ages[others],
            energy_used_j=self.record.energy_j,
            battery_j=self.battery.level_j,
            local_total=float(score) + flying_total(dist, held, w.cooperation_range_m),
        )

    def _fly(self, action: int):
        """Fly one action and hover out the period; returns its energy (J). Raises Depleted, or a kill's Interrupt."""
        w = self.world
        pos = w.uav_position(self.index).tolist()
        unit = _UNITS[action]
        # Staying inside the area and altitude band: np.minimum(np.maximum(pos + unit * step,
        # lower), upper) on Python floats, the same operations on three numbers, faster.
        step = w.vertical_step_m if unit[2] else w.horizontal_step_m
        target = [min(max(p + u * step, lo), hi) for p, u, (lo, hi) in zip(pos, unit, self._box, strict=True)]
        t_fly = math.dist(target, pos) / w.speed_mps
        w.set_uav_leg(self.index, pos, target, t_fly)
        before = self.record.energy_j
        period = self.period_s
        if self._jitter_rng is not None:
            period += self._jitter_s * self._jitter_rng.random()
        profile = PowerProfile(self.env.now, t_fly, w.power_move_w, period, w.power_hover_w)
        yield from self.battery.discharge(self.env, profile, None, self._drawn)
        return self.record.energy_j - before

    def _hover_until(self, ready: simpy.Event):
        """Hover until ``ready`` fires; the battery may run out first."""
        if not ready.triggered:
            hover = PowerProfile(self.env.now, 0.0, 0.0, math.inf, self.world.power_hover_w)
            yield from self.battery.discharge(self.env, hover, ready, self._drawn)

    def _drawn(self, energy_j: float) -> None:
        """Energy the battery gave (J), counted in the agent's record."""
        self.record.energy_j += energy_j

    def _leave(self, death_s: float, cause: str) -> None:
        if math.isnan(self.record.energy_to_goal_j):
            self.record.energy_to_goal_j = self.record.energy_j
        self.active = False
        self.world.channel.detach(self.index)
        self.record.death_s = death_s
        self.record.death_cause = cause
        self.record.end_s = self.env.now
        self.world.uav_left(self.index, cause)
