"""What every baseline shares on the SimPy side: the control link, the team, the commanded UAV
policy, the controller's base class and the factory of a baseline's policies.

A baseline's UAVs fly in the same world as DQLSI's -- same channel, batteries, energy model and
monitor -- but a central controller actor decides where they go. Everything it knows comes in
messages over a control link (:class:`ControlLink`), each with a size in bits, a delay and a
loss probability (``baselines.*`` keys):

* **scans** -- every ``baselines.scan_period_s`` the controller gets the positions of every
  device as of the scan instant (``scan_bits_per_device`` bits per device); IS and CQL use them;
* **reports** -- at each decision every UAV reports its position, its connection score C_j and
  the command it is carrying out (``report_bits``);
* **commands** -- a target position (ES, IS) or a cluster (CQL: centroid and member devices,
  ``command_bits`` plus ceil(log2 M) bits per member) for one UAV. A lost command is sent again
  when a report shows the UAV still on an older one.

A commanded UAV moves toward its target one of the seven actions per decision (so every
baseline flies real steps and pays real energy); before its first command it hovers until a
command arrives (or one decision period passes).

Every controller records when each UAV first reached its goal (:meth:`Controller.goal_reached`)
and when its search ended; :meth:`Controller.placement_s` combines them. Each method's controller
(and its policies, when they are not :class:`CommandedPolicy`) is in its own module of this
package.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
import simpy

from actors.ports import ControllerWorld
from actors.timing import Late
from uavbs_des.models.baselines.common import step_toward
from uavbs_des.models.downlink import RadioParams
from uavbs_des.models.params import BaselineParams, Params
from uavbs_des.models.policy import STATIONARY, Observation
from uavbs_des.models.streams import stream

# --- the control link ---------------------------------------------------------------------


@dataclass(frozen=True)
class ControlParams:
    """The controller's link and cadence (see the ``baselines.*`` scenario keys).

    Attributes:
        scan_period_s: Time between two scans of the device positions (s).
        scan_bits_per_device: Bits per device in a scan.
        command_bits: Bits of one command (plus ceil(log2 M) per member device for CQL).
        report_bits: Bits of one UAV report.
        delay_s: One-way delay of every message (s).
        loss_probability: Probability that one message is lost (iid).
    """

    scan_period_s: float
    scan_bits_per_device: int
    command_bits: int
    report_bits: int
    delay_s: float
    loss_probability: float


def control_params(b: BaselineParams) -> ControlParams:
    """The control link of a scenario's ``baselines.*`` parameters."""
    return ControlParams(
        scan_period_s=b.scan_period_s,
        scan_bits_per_device=b.scan_bits_per_device,
        command_bits=b.command_bits,
        report_bits=b.report_bits,
        delay_s=b.link_delay_s,
        loss_probability=b.link_loss_probability,
    )


class ControlLink:
    """Messages between the controller, the UAVs and the device scans: bits, delay, loss.

    Attributes:
        sent, lost, bits: Per kind (``scan``, ``command``, ``report``): messages and bits.
    """

    KINDS = ("scan", "command", "report")

    def __init__(self, env: simpy.Environment, params: ControlParams, rng: np.random.Generator) -> None:
        self.env, self.p, self.rng = env, params, rng
        self.sent = dict.fromkeys(self.KINDS, 0)
        self.lost = dict.fromkeys(self.KINDS, 0)
        self.bits = dict.fromkeys(self.KINDS, 0)

    def send(self, kind: str, bits: int, deliver: Callable[..., None], *args: Any) -> bool:
        """Send one message; ``deliver(*args)`` runs when it arrives. Returns False if lost."""
        self.sent[kind] += 1
        self.bits[kind] += int(bits)
        if self.rng.random() < self.p.loss_probability:  # one draw per message, whatever happens
            self.lost[kind] += 1
            return False
        ev = simpy.Timeout(self.env, self.p.delay_s)
        ev.callbacks.append(lambda _ev: deliver(*args))
        return True

    def stats(self) -> dict[str, int]:
        """Counters as flat columns (``scan_sent``, ..., ``control_bits``)."""
        out: dict[str, int] = {}
        for k in self.KINDS:
            out |= {f"{k}_sent": self.sent[k], f"{k}_lost": self.lost[k], f"{k}_bits": self.bits[k]}
        out["control_bits"] = sum(self.bits.values())
        return out


@dataclass(frozen=True)
class Report:
    """What one UAV told the controller at one decision."""

    time_s: float
    position_m: np.ndarray
    score: int
    command: int
    arrived: bool


# --- the team: what a run's baseline policies share ---------------------------------------


class Team:
    """The UAV policies of one baseline in one run, and what they share across its episodes.

    Args:
        config: The scenario's typed parameters.
        seed: The run seed.
        n_slots: Number of UAV slots (one policy each).
        controller: The controller class of the method; a new one joins each episode.

    Attributes:
        config: The scenario's typed parameters (:class:`uavbs_des.models.params.Params`).
        params: The control link's parameters.
    """

    def __init__(self, config: Params, seed: int, n_slots: int, controller: type[Controller]) -> None:
        c = config
        self.config, self.seed, self.method = c, seed, c.method
        self.n_slots = n_slots
        self.controller_type = controller
        self.params = control_params(c.baselines)
        #: Whether UAVs hold at their goals (``learning.goal`` is not "none").
        self.goals = c.learning.goal != "none"
        #: The UAVs' moves: horizontal and vertical step (m), corners of the flight box (m).
        self.steps_m = (c.uavs.step_m, c.uavs.vertical_step_m)
        self.lower_m = np.array([0.0, 0.0, c.uavs.altitude_min_m])
        self.upper_m = np.array([c.area.width_m, c.area.height_m, c.uavs.altitude_max_m])
        self.policies: list[CommandedPolicy] = []
        self.world: ControllerWorld | None = None
        self.controller: Controller | None = None
        self.episode = -1
        self.learning = True
        self.controllers: list[Controller] = []
        #: What the controllers keep across the episodes of the run (ES's sweep; None for the others).
        self.state: Any = controller.run_state(c)

    def begin_episode(self, episode: int, learning: bool) -> None:
        self.episode, self.learning = episode, learning

    def toward(self, position_m: np.ndarray, target_m: np.ndarray) -> int:
        """The action that brings a UAV at ``position_m`` closest to ``target_m`` (m)."""
        return step_toward(position_m, target_m, *self.steps_m, self.lower_m, self.upper_m)

    def join(self, world: ControllerWorld) -> Controller:
        """Start this episode's controller in ``world`` (once, whichever policy asks first)."""
        if self.world is not world:
            self.world = world
            self.controller = self.controller_type(world, self)
            self.controllers.append(self.controller)
        assert self.controller is not None
        return self.controller

    def stats(self) -> dict[str, Any]:
        """Per-episode controller statistics and the method's search summary."""
        out: dict[str, Any] = {"method": self.method, "episodes": [c.episode_stats() for c in self.controllers]}
        return out | self.controller_type.run_stats(self.state)


# --- the commanded policies ---------------------------------------------------------------


class CommandedPolicy:
    """A UAV of ES or IS: it flies toward the target of its latest command.

    It reports at every decision. With no command yet it cannot decide: the UAV actor asks
    :meth:`until_ready` first (the :class:`actors.deferred.Deferred` hook), which reports and
    gives the UAV a SimPy event to hover until; the event fires when the first command arrives,
    with the decision taken then, or after one decision period, with ``stationary``; :meth:`act`
    then returns that decision. :meth:`act` itself is the pure policy call of
    :class:`uavbs_des.models.policy.Policy`: an action index, never an event.

    Args:
        team: The run's team.
        index: The UAV's index.
    """

    def __init__(self, team: Team, index: int) -> None:
        self.team, self.index = team, index
        self.period_s = team.config.uavs.decision_period_s
        self._reset()

    def _reset(self) -> None:
        self.command = -1
        self.target: np.ndarray | None = None
        self.payload: Any = None
        self.final = False  # the latest command is the method's final placement
        self.last_obs: Observation | None = None
        self._waiting: simpy.Event | None = None
        self._decided: int | None = None  # the decision taken when a wait ended, for act

    # Policy protocol
    def begin_episode(self, episode: int, learning: bool) -> None:
        self._reset()
        self.team.begin_episode(episode, learning)

    def join_world(self, world: ControllerWorld) -> Controller:
        """Called by the world at its start: the team's controller joins the episode."""
        return self.team.join(world)

    def until_ready(self, obs: Observation) -> simpy.Event | None:
        """The actor's hook before :meth:`act` (:class:`actors.deferred.Deferred`): None if a
        command is at hand; else the report of this decision is sent and the UAV is to hover
        until the returned event fires (the first command, or one decision period)."""
        if self._ready():
            return None
        self.last_obs = obs
        self._report(obs, None)
        return self._wait()

    def act(self, obs: Observation) -> int:
        """The action toward the latest command's target (reported to the controller), or the
        decision taken when the wait of :meth:`until_ready` ended."""
        if self._decided is not None:
            action, self._decided = self._decided, None
            return action
        self.last_obs = obs
        action = self._choose(obs)
        self._report(obs, action)
        return STATIONARY if action is None else action

    def learn(self, obs: Observation, action: int, reward: float, next_obs: Observation) -> None:
        pass

    def goal_reached(self, obs: Observation) -> bool:
        """ES and IS: at its goal once it has arrived where the final command sent it (ES: the
        best combination, once the sweep has ended; IS: the best placement, once the
        iterations have stopped); never with ``learning.goal = "none"``."""
        return self.team.goals and self.final and self._toward(obs.position_m) == STATIONARY

    # commands
    def _ready(self) -> bool:
        """Whether :meth:`_choose` can decide (a command has arrived)."""
        return self.target is not None

    def _choose(self, obs: Observation) -> int | None:
        """The action now, or None to wait for a command."""
        if self.target is None:
            return None
        return self._toward(obs.position_m)

    def _toward(self, position_m: np.ndarray) -> int:
        assert self.target is not None
        return self.team.toward(position_m, self.target)

    def on_command(self, command: int, target_m: np.ndarray, payload: Any = None, final: bool = False) -> None:
        """A command has arrived (called by the control link); ``final``: the placement to hold."""
        if command <= self.command:  # an old copy overtaken by a newer one
            return
        self.command, self.target, self.payload = command, np.asarray(target_m, float), payload
        self.final = final
        if self._waiting is not None and self.last_obs is not None:
            self._fire(self._waiting, self._choose(self.last_obs))

    def _report(self, obs: Observation, action: int | None) -> None:
        ctrl = self.team.controller
        arrived = self.target is not None and action == STATIONARY
        rep = Report(obs.time_s, obs.position_m.copy(), int(obs.score), self.command, arrived)
        ctrl.link.send("report", ctrl.p.report_bits, ctrl.on_report, self.index, rep)

    def _wait(self) -> simpy.Event:
        env = self.team.world.env
        ev = self._waiting = env.event()
        env.timeout(self.period_s).callbacks.append(lambda _t: self._fire(ev, STATIONARY))
        return ev

    def _fire(self, ev: simpy.Event, action: int | None) -> None:
        """End the wait with the decision taken now (``act`` returns it once the UAV resumes)."""
        if ev is self._waiting and not ev.triggered:
            self._waiting = None
            self._decided = STATIONARY if action is None else int(action)
            ev.succeed(self._decided)


# --- the controllers ----------------------------------------------------------------------


class Controller:
    """The central controller of one episode: a SimPy process with a control link.

    Subclasses decide: :meth:`on_scan` (a scan arrived) and :meth:`on_reports` (a report
    arrived; ``self.latest`` holds the newest report of each UAV).
    """

    scans = True

    @classmethod
    def run_state(cls, config: Params) -> Any:
        """What this method's controllers keep across the episodes of a run (None: nothing)."""
        return None

    @classmethod
    def run_stats(cls, state: Any) -> dict[str, Any]:
        """The method's search summary over the run, from what :meth:`run_state` made (ES's sweep)."""
        return {}

    @classmethod
    def policies(cls, team: Team) -> list[CommandedPolicy]:
        """The UAV policies this controller commands, one per slot of the team."""
        return [CommandedPolicy(team, j) for j in range(team.n_slots)]

    def __init__(self, world: ControllerWorld, team: Team) -> None:
        self.world, self.team, self.env = world, team, world.env
        self.p = team.params
        self.episode, self.learning = team.episode, team.learning
        self.link = ControlLink(self.env, self.p, stream(team.seed, "controller", "link", world.episode))
        n = world.n_uavs
        self.latest: dict[int, Report] = {}
        self.command = np.full(n, -1, dtype=np.int64)
        self._payload: dict[int, tuple[np.ndarray, Any, int]] = {}
        self._last_sent = np.full(n, -math.inf)
        self.radio: RadioParams = world.radio
        #: First instant (s) each UAV reached its goal in this episode (NaN: not yet).
        self.goal_reached_s = np.full(n, math.nan)
        #: When the method's search ended in this episode (s; NaN: not yet); see :meth:`placement_s`.
        self.search_end_s = math.nan
        self.process = self.env.process(self._run()) if self.scans else None

    # the process: periodic scans
    def _run(self):
        env = self.env
        while True:
            yield Late(env)  # after the UAVs' moves and reports of this instant
            if not self.world.any_active():
                return
            xy = self.world.devices.positions().copy()
            self.link.send("scan", len(xy) * self.p.scan_bits_per_device, self.on_scan, xy, env.now)
            yield env.timeout(self.p.scan_period_s)

    # messages
    def send(self, j: int, target_m: np.ndarray, payload: Any = None, extra_bits: int = 0, final: bool = False) -> None:
        """Command UAV ``j`` to ``target_m`` (with a payload for CQL); ``final``: the placement
        it is to hold (the UAV is at its goal once there)."""
        self.command[j] += 1
        self._payload[j] = (np.asarray(target_m, float), payload, extra_bits, final)
        self._transmit(j)

    def _transmit(self, j: int) -> None:
        target, payload, extra, final = self._payload[j]
        self._last_sent[j] = self.env.now
        pol = self.team.policies[j]
        bits = self.p.command_bits + extra
        self.link.send("command", bits, pol.on_command, int(self.command[j]), target, payload, final)

    def on_report(self, j: int, rep: Report) -> None:
        self.latest[j] = rep
        if math.isnan(self.goal_reached_s[j]) and self.goal_reached(j, rep):
            self.goal_reached_s[j] = rep.time_s
        if (
            rep.command < self.command[j]
            and self.env.now - self._last_sent[j] > 2 * self.p.delay_s + self.world.decision_period_s
        ):
            self._transmit(j)  # the command was lost: send it again
        self.on_reports(j, rep)

    def on_scan(self, xy: np.ndarray, time_s: float) -> None:
        pass

    def on_reports(self, j: int, rep: Report) -> None:
        pass

    # placement
    def goal_reached(self, j: int, rep: Report) -> bool:
        """Whether UAV ``j``, as ``rep`` reports it, is at its goal: at the target of the
        controller's latest command, once the search has ended (subclasses refine it)."""
        return not math.isnan(self.search_end_s) and rep.arrived and rep.command == self.command[j]

    def placement_s(self, agents: Iterable[int] | None = None) -> float:
        """The instant (s) of placement: the search has ended and every one of ``agents``
        (default: every UAV slot) has reached its goal; NaN if that never happened."""
        js = range(len(self.goal_reached_s)) if agents is None else agents
        times = [self.search_end_s, *(float(self.goal_reached_s[j]) for j in js)]
        return math.nan if any(math.isnan(t) for t in times) else max(times)

    # helpers
    def live(self) -> np.ndarray:
        """Indices of the UAVs flying now (the link layer knows who is up)."""
        return np.flatnonzero(self.world.active)

    def reported(self, live: np.ndarray) -> bool:
        return all(int(j) in self.latest for j in live)

    def positions(self, live: np.ndarray) -> np.ndarray:
        return np.array([self.latest[int(j)].position_m for j in live]).reshape(len(live), 3)

    def energy_now_j(self) -> float:
        return float(sum(u.record.energy_j for u in self.world.uavs))  # a slot yet to join: an empty record

    def episode_stats(self) -> dict[str, Any]:
        return {"episode": self.world.episode, **self.link.stats()}


# --- the factory --------------------------------------------------------------------------


def team_policies(config: Params, seed: int, n_slots: int, controller: type[Controller]) -> list[CommandedPolicy]:
    """The UAV policies of a baseline, sharing a team whose episodes each get a ``controller``.

    The method (``uavbs_des.methods``) chooses the controller and checks that the scenario fits.

    Args:
        config: The scenario's typed parameters (``scenario.params``).
        seed: The run seed.
        n_slots: UAV slots (``uavs.count`` plus the joins).
        controller: The method's controller class.
    """
    team = Team(config, seed, n_slots, controller)
    team.policies = controller.policies(team)
    return team.policies


def team_of(policies: list[Any]) -> Team | None:
    """The team of a baseline's policies (None for DQLSI's)."""
    return policies[0].team if policies and isinstance(policies[0], CommandedPolicy) else None
