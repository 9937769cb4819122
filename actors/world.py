"""One episode of the simulation: the actors, wired together from a scenario.

The world owns the shared state every actor reads -- UAV legs, device legs, who is flying --
and answers the association ("who serves whom") on demand, vectorised over devices x UAVs and
cached per (instant, membership version): legs are continuous, so only a UAV leaving or
devices being added change the answer at a given instant.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import simpy

from actors.battery import Battery
from actors.broadcast import BroadcastChannel
from actors.devices import DeviceField
from actors.events import EventRunner, UAVSlot
from actors.monitor import Monitor
from actors.ports import JoinsWorld
from actors.uav import UAV
from uavbs_des.models.downlink import serve
from uavbs_des.models.energy import propulsion_power
from uavbs_des.models.event_types import make_events
from uavbs_des.models.initial_layout import initial_devices, start_positions
from uavbs_des.models.messaging import Gate
from uavbs_des.models.metrics import connected_fraction
from uavbs_des.models.params import Params
from uavbs_des.models.policy import Policy
from uavbs_des.models.policy_factory import message_gates
from uavbs_des.models.reward import Reward, Team
from uavbs_des.models.sensing import sensed_distance_matrix, sensed_distances
from uavbs_des.models.streams import StreamFamily, stream

if TYPE_CHECKING:  # networkx is imported only when a graph is asked for (0.13 s a process)
    import networkx as nx


class World:
    """The actors of one episode.

    Args:
        params: The scenario's typed parameters (``scenario.params``,
            :class:`uavbs_des.models.params.Params`).
        seed: The run seed; every actor's stream is derived from (seed, its key, episode).
        episode: Index of the episode in the run.
        policies: One policy per UAV, kept by the caller across episodes.
        trace_messages: Keep a trace of every message copy.
        gates: One messaging gate per UAV slot, kept by the caller across episodes (a
            learned gate's Q values carry over); None: fresh gates for this episode
            (:func:`uavbs_des.models.params.message_gates`).

    Attributes:
        params: The typed parameters it was built from.
        env: The SimPy environment (time in s).
        uavs: The UAV actors.
        devices: The ground devices.
        channel: The broadcast channel.
        monitor: The network sampler.
        deaths: (agent, time_s, cause) of every UAV that died, in order.
        events: The scenario's events; ``event_runner.rows`` is their log.
        entered: Which UAVs have entered the episode: all but the slots of ``uav_join`` events,
            which get an index after the ``uavs.count`` UAVs, a :class:`actors.events.UAVSlot`
            in ``uavs`` and no process until they join (:meth:`join_uav`).
        done: Fires when every UAV that entered has left or reached its goal.
        finished: Whether :meth:`finish` has ended the episode (the channel is closed).
        at_goal: Which UAVs have reached their goal (and hold).
        placement: The network at placement -- the instant every flying UAV had reached its
            goal -- as ``{time_s, connected_fraction, fairness, area_km2, energy_j,
            battery_j}`` (energy drawn by all UAVs from take-off, battery left in the flying
            ones), or None if that never happened (e.g. ``learning.goal = "none"``).
        controller: The central controller of a baseline, None for DQLSI.
    """

    def __init__(
        self,
        params: Params,
        seed: int,
        episode: int,
        policies: Sequence[Policy],
        trace_messages: bool = False,
        gates: Sequence[Gate | None] | None = None,
    ) -> None:
        p = params
        self.params, self.seed, self.episode = p, seed, episode
        self.env = simpy.Environment()
        self.events = make_events(p.events, p.uavs.count)
        self.n_uavs = p.n_slots  # uavs.count, plus a slot per uav_join
        if len(policies) != self.n_uavs:
            raise ValueError(f"need {self.n_uavs} policies, got {len(policies)}")
        self.width_m, self.height_m = p.area.width_m, p.area.height_m
        self.lower = np.array([0.0, 0.0, p.uavs.altitude_min_m])
        self.upper = np.array([self.width_m, self.height_m, p.uavs.altitude_max_m])
        self.horizontal_step_m = p.uavs.step_m
        self.vertical_step_m = p.uavs.vertical_step_m
        self.speed_mps = p.uavs.speed_mps
        self.decision_period_s = p.uavs.decision_period_s
        self.clock_drift_ppm = p.uavs.clock_drift_ppm
        self.decision_jitter_s = p.uavs.decision_jitter_s
        self.max_steps = p.learning.max_steps
        self.max_age_s = p.broadcast.max_age_s
        self.sensing = p.sensing
        self.average_energy_term = p.learning.energy_term == "average"
        #: The reward of a transition (the scenario's strategy, learning.reward).
        self.reward: Reward = p.reward
        #: C^o counts the neighbours sensed within this (m; learning.cooperation_range_m).
        self.cooperation_range_m = p.learning.cooperation_range_m
        #: The radio of every UAV slot; :meth:`live_radio` is the live UAVs' (their channels, powers).
        self.radio = p.radio_for(seed)
        #: channel.los = "bernoulli": one uniform per device and UAV slot for the episode, from
        #: the stream ("downlink", "los", episode); grown with the devices (:meth:`los_draws`).
        self._los_rng = stream(seed, "downlink", "los", episode) if self.radio.los == "bernoulli" else None
        self._los_u = np.zeros((0, self.n_uavs))
        self.power_move_w = float(propulsion_power(self.speed_mps, p.energy))
        self.power_hover_w = float(propulsion_power(0.0, p.energy))
        self.version = 0
        self.deaths: list[tuple[int, float, str]] = []
        self._assoc_key: tuple[float, int, int] | None = None
        self._team_at, self._team = math.nan, Team(0.0, ())  # World.team's value of the instant
        self._serving = np.zeros(0, dtype=np.int64)
        self._scores = np.zeros(self.n_uavs, dtype=np.int64)
        self._d2_key: tuple[float, int] | None = None
        self._d2 = np.zeros((0, 0))
        self._sensed: np.ndarray | None = None
        self._graph_key: tuple | None = None
        self._graph: nx.Graph | None = None
        self._links: np.ndarray | None = None
        self._neighbours: dict[int, list[int]] = {}

        # UAV legs: from p0 at time t0, constant velocity until t_stop, then still.
        # The slots of uav_join events wait at the lower corner, not flying, until they join.
        self._uav_p0 = np.vstack([start_positions(p, seed), np.tile(self.lower, (self.n_uavs - p.uavs.count, 1))])
        self._uav_vel = np.zeros((self.n_uavs, 3))
        self._uav_t0 = np.zeros(self.n_uavs)
        self._uav_t_stop = np.zeros(self.n_uavs)
        self._uav_p1 = self._uav_p0.copy()  # where the current leg ends
        self._xyz_t: float | None = None
        self._xyz = self._uav_p0
        self.active = np.arange(self.n_uavs) < p.uavs.count
        self.entered = self.active.copy()
        self.at_goal = np.zeros(self.n_uavs, dtype=bool)
        self.placement: dict[str, float] | None = None
        #: others[j]: mask of every UAV but j.
        self.others = ~np.eye(self.n_uavs, dtype=bool)

        self.devices = DeviceField(self.env, self.width_m, self.height_m)
        static_xy, mobile_xy = initial_devices(p, seed, episode)
        self.devices.add(static_xy)
        if len(mobile_xy):
            rngs = StreamFamily(seed, ("device",), range(len(mobile_xy)), ("mobility", episode))
            self.devices.add(mobile_xy, p.mobility_model(), rngs)

        self.channel = BroadcastChannel(self, p.broadcast, stream(seed, "channel", episode), trace_messages)
        jitter = p.uavs.start_jitter_s
        if gates is None:
            gates = message_gates(p, seed)
            for g in gates:
                if g is not None:
                    g.begin_episode(episode, True)
        self.gates = list(gates)
        self.uavs: list[UAV | UAVSlot] = []
        for j in range(p.uavs.count):
            delay = jitter * stream(seed, "uav", j, "start", episode).random() if jitter > 0 else 0.0
            self.uavs.append(UAV(self, j, policies[j], Battery(p.uavs.battery_j), delay, self.gates[j]))
        for j in range(p.uavs.count, self.n_uavs):
            self.uavs.append(UAVSlot(self, j, policies[j], Battery(p.uavs.battery_j)))
        self.monitor = Monitor(self, p.metrics.sample_period_s, p.metrics.area_cell_m)
        # A baseline's policies start their central controller in the episode (actors/baselines/).
        joined = [p.join_world(self) for p in policies if isinstance(p, JoinsWorld)]
        self.controller = joined[0] if joined else None
        # As simpy.AllOf over the UAV processes, but also waiting for the UAVs that join.
        self.done = self.env.event()
        self.finished = False
        for u in self.uavs[: p.uavs.count]:
            u.process.callbacks.append(self._uav_ended)
        self.event_runner = EventRunner(self, self.events)

    # --- running ------------------------------------------------------------------------

    def run(self) -> None:
        """Run the episode until every UAV has left (died or made its last step) or holds at its
        goal, and finish it (:meth:`finish`)."""
        self.env.run(until=self.done)
        self.finish()

    def finish(self) -> None:
        """End the episode, the one way every driver does (``run``, the PettingZoo env).

        Processes what is left until :attr:`done` has been processed (nothing, after
        :meth:`run`), then closes the channel: the copies still in flight can reach nobody and
        count as lost. Calling it again does nothing.
        """
        if self.finished:
            return
        while not self.done.processed:
            self.env.step()
        self.channel.close()
        self.finished = True

    def run_until(self, time_s: float) -> None:
        """Advance the episode to ``time_s`` (s), for stepping it from outside."""
        self.env.run(until=time_s)

    def _uav_ended(self, _process) -> None:
        self._check_end()

    def measure(self) -> dict[str, float]:
        """The network now, as a monitor sample (:meth:`actors.monitor.Monitor.measure`)."""
        return self.monitor.measure()

    def uav_reached_goal(self, j: int) -> None:
        """Called by UAV ``j`` in the late phase of the decision at which it reached its goal."""
        self.at_goal[j] = True
        self._check_end()

    def _check_end(self) -> None:
        """End the episode once every UAV that entered has left or is at its goal; if some are
        flying, all at their goals, that instant is the placement."""
        if self.done.triggered:
            return
        if not all(u.process.processed or u.at_goal for u in self.uavs if u.process is not None):
            return
        if self.active.any():
            self.placement = self.measure() | {
                "energy_j": float(sum(u.record.energy_j for u in self.uavs if u.process is not None)),
                "battery_j": float(sum(u.battery.level_j for u in self.uavs if u.process is not None and u.active)),
            }
        self.done.succeed()

    def join_uav(self, j: int, position_m, battery_j: float) -> bool:
        """Slot ``j`` (of a ``uav_join`` event) enters now at ``position_m`` (x, y, h in m) with a
        battery of ``battery_j`` (J) and its policy; False if it has already joined."""
        slot = self.uavs[j]
        if not isinstance(slot, UAVSlot) or self.done.triggered:
            return False
        here = np.asarray(position_m, dtype=float)
        self.set_uav_leg(j, here, here, 0.0)
        self._xyz_t = None  # a jump, not a continuous leg: positions at this instant change
        self.active[j] = self.entered[j] = True
        self.version += 1
        uav = UAV(self, j, slot.policy, Battery(battery_j), 0.0, self.gates[j])
        self.uavs[j] = uav
        uav.process.callbacks.append(self._uav_ended)
        return True

    # --- UAV state ----------------------------------------------------------------------

    def uav_xyz_now(self) -> np.ndarray:
        """(x, y, h) of every UAV now (m), shape (N, 3); a UAV that left stays where it was."""
        # Legs are continuous, so positions at an instant do not change when a leg starts then.
        now = self.env.now
        if self._xyz_t != now:
            flying = self._uav_p0 + self._uav_vel * (now - self._uav_t0)[:, None]
            self._xyz = np.where((now >= self._uav_t_stop)[:, None], self._uav_p1, flying)
            self._xyz.setflags(write=False)
            self._xyz_t = now
        return self._xyz

    def uav_xy_now(self) -> np.ndarray:
        return self.uav_xyz_now()[:, :2]

    def uav_position(self, j: int) -> np.ndarray:
        now = self.env.now
        if now >= self._uav_t_stop[j]:
            return self._uav_p1[j].copy()
        return self._uav_p0[j] + self._uav_vel[j] * (now - self._uav_t0[j])

    def set_uav_leg(self, j: int, pos, target, duration_s: float) -> None:
        """UAV ``j`` flies in a straight line from ``pos`` now to ``target`` ((x, y, h) in m) in
        ``duration_s`` (s), then hovers there."""
        now = self.env.now
        self._uav_p0[j] = pos
        self._uav_p1[j] = target
        # (target - pos) / duration, one axis at a time: three numbers, faster than numpy's calls
        self._uav_vel[j] = [(b - a) / duration_s for a, b in zip(pos, target, strict=True)] if duration_s > 0.0 else 0.0
        self._uav_t0[j] = now
        self._uav_t_stop[j] = now + duration_s

    def active_mask(self) -> np.ndarray:
        """Which UAVs are still flying (a copy)."""
        return self.active.copy()

    def any_active(self) -> bool:
        return bool(self.active.any())

    def live_xyz(self) -> np.ndarray:
        return self.uav_xyz_now()[self.active]

    def uav_left(self, j: int, cause: str) -> None:
        """Called by UAV ``j`` as it leaves; ``cause`` is empty after its last step."""
        here = self.uav_position(j)
        self.set_uav_leg(j, here, here, 0.0)
        self.active[j] = False
        self.version += 1
        if cause:
            self.deaths.append((j, self.env.now, cause))

    # --- shared views -------------------------------------------------------------------

    def association(self) -> np.ndarray:
        """Serving UAV index (global) of every device now, -1 if unserved; cached."""
        key = (self.env.now, self.version, self.devices.version)
        if key != self._assoc_key:
            live = np.flatnonzero(self.active)
            xy = self.devices.positions()
            los = self.los_draws(len(xy))
            if los is not None and len(live) < self.n_uavs:
                los = los[:, live]
            local, counts = serve(xy, self.uav_xyz_now()[live], self.radio.of_uavs(live), los)
            # local indexes the live UAVs; map it back to UAV indices (-1 stays -1).
            self._serving = np.concatenate([live, [-1]])[local]
            self._scores = np.zeros(self.n_uavs, dtype=np.int64)
            self._scores[live] = counts
            self._assoc_key = key
        return self._serving

    def live_radio(self):
        """The radio of the live UAVs (the rows of :meth:`live_xyz`)."""
        return self.radio.of_uavs(np.flatnonzero(self.active))

    def los_draws(self, m: int) -> np.ndarray | None:
        """``channel.los = "bernoulli"``: the uniforms of devices 0..m-1 and every UAV slot,
        shape (m, n_slots) (a link is in LoS while its uniform is below its P_LoS), drawn row
        by row from the episode's stream as devices appear; None with the mean path loss."""
        if self._los_rng is None:
            return None
        if m > len(self._los_u):
            more = self._los_rng.random((m - len(self._los_u), self.n_uavs))
            self._los_u = np.vstack([self._los_u, more])
        return self._los_u[:m]

    def team(self) -> Team:
        """The network now, as a team reward sees it (``learning.reward = "team"``): the connected
        fraction, and the latest e_t of every UAV flying that has made a step.

        Taken once per instant, at the first call (the first late-phase reward of the instant,
        or a UAV about to leave after its last step: every UAV has flown its step, none has left
        at this instant yet), so that every agent rewarded at this instant gets the same value,
        also when a UAV that made its last step leaves in between.
        """
        if self._team_at != self.env.now:
            terms = [self.uavs[j].energy_term_j for j in np.flatnonzero(self.active).tolist()]
            # e == e: not NaN (a UAV that has not made a step yet)
            self._team = Team(connected_fraction(self.association()), tuple(e for e in terms if e == e))
            self._team_at = self.env.now
        return self._team

    def scores(self) -> np.ndarray:
        """C_j of every UAV now (0 for one that left), shape (N,)."""
        self.association()
        return self._scores

    def _pair_d2(self) -> np.ndarray:
        """(N, N) squared distances (m^2) between the UAVs now; cached per (instant, membership
        version), so the _d2-based views below are dropped with it."""
        key = (self.env.now, self.version)
        if key != self._d2_key:
            xyz = self.uav_xyz_now()
            self._d2 = ((xyz[:, None, :] - xyz[None, :, :]) ** 2).sum(axis=2)
            self._d2_key, self._sensed = key, None
        return self._d2

    def sensed_distances(self, j: int, rng: np.random.Generator | None) -> np.ndarray:
        """Distances (m) from UAV ``j`` to every UAV as its sensor measures them now
        (:func:`uavbs_des.models.sensing.sensed_distances`; ``rng``, the agent's sensing stream,
        draws the noise). Read-only: a noiseless sensor's rows come from one matrix per instant."""
        if self.sensing.noise_m > 0.0:
            return sensed_distances(self.sensing, j, self.uav_xyz_now(), self.active, rng)
        d2 = self._pair_d2()
        if self._sensed is None:
            self._sensed = sensed_distance_matrix(self.sensing, d2, self.active)
        return self._sensed[j]

    def _neighbour_links(self) -> np.ndarray:
        """(N, N) bool: flying UAVs within broadcast range of each other now; cached per
        (instant, membership version)."""
        range_m = self.channel.p.range_m  # an event may retune it
        # Within an infinite range the links change only with who is flying.
        key = (self.env.now if range_m != math.inf else None, self.version, range_m)
        if key != self._graph_key:
            self._graph_key = key
            flying = self.active[:, None] & self.active[None, :] & self.others
            links = flying if range_m == math.inf else (self._pair_d2() <= range_m**2) & flying
            if self._links is None or not np.array_equal(links, self._links):
                self._links, self._graph, self._neighbours = links, None, {}
        return self._links

    def neighbours(self, j: int) -> list[int]:
        """The flying UAVs within broadcast range of UAV ``j`` now, in increasing index order
        (the order of ``neighbour_graph().neighbors(j)``); treat it as read-only."""
        links = self._neighbour_links()
        if not self._neighbours:  # every UAV's list at once: one nonzero over the (N, N) links
            rows, cols = np.nonzero(links)
            cut = np.searchsorted(rows, np.arange(len(links) + 1)).tolist()
            flat = cols.tolist()
            self._neighbours = {i: flat[cut[i] : cut[i + 1]] for i in range(len(links))}
        return self._neighbours[j]

    def neighbour_graph(self) -> nx.Graph:
        """Graph of the flying UAVs now, an edge where two are within broadcast range.

        Built only when asked for and when the set of links changed (the same graph object is
        returned while it does not), so treat it as read-only. The channel uses
        :meth:`neighbours`, which needs no graph.
        """
        links = self._neighbour_links()
        if self._graph is None:
            import networkx as nx

            g = nx.Graph()
            g.add_nodes_from(np.flatnonzero(self.active).tolist())
            a, b = np.nonzero(np.triu(links, k=1))
            g.add_edges_from(zip(a.tolist(), b.tolist(), strict=True))
            self._graph = g
        return self._graph
