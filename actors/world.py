"""One episode of the simulation: the actors, wired together from a scenario.

The world owns the shared state every actor reads -- UAV legs, device legs, who is flying --
and answers the association ("who serves whom") on demand, vectorised over devices x UAVs and
cached per (instant, membership version): legs are continuous, so only a UAV leaving or
devices being added change the answer at a given instant.
"""

from __future__ import annotations

from collections.abc import Sequence

import networkx as nx
import numpy as np
import simpy

from actors.battery import Battery
from actors.broadcast import BroadcastChannel, BroadcastParams
from actors.devices import DeviceField, MobilityParams
from actors.events import EventRunner, UAVSlot
from actors.monitor import Monitor
from actors.uav import UAV
from uavbs_des.models.channel import RadioParams, associate, connection_scores
from uavbs_des.models.config import Scenario
from uavbs_des.models.energy import RotorcraftParams, propulsion_power
from uavbs_des.models.event_types import build_events, uav_slots
from uavbs_des.models.goal import GoalRule, make_goal
from uavbs_des.models.placement import place_devices
from uavbs_des.models.policy import Policy
from uavbs_des.models.qlearning import DQLSIPolicy, StateSpace
from uavbs_des.models.sensing import SensingParams
from uavbs_des.models.streams import stream, streams


def radio_params(s: Scenario) -> RadioParams:
    """The radio model of a scenario."""
    return RadioParams(
        tx_power_w=s["channel.tx_power_w"],
        attenuation_db=s["channel.attenuation_db"],
        path_loss_exponent=s["channel.path_loss_exponent"],
        noise_w=10.0 ** (s["channel.noise_dbm"] / 10.0) / 1000.0,
        sinr_threshold_db=s["channel.sinr_threshold_db"],
        max_devices=s["uavs.max_devices"],
    )


def state_space(s: Scenario, neighbour_distances: bool = True) -> StateSpace:
    """The discretisation of a Q-learner's state (DQLSI's; CQL's drops the neighbour distances)."""
    return StateSpace(
        width_m=s["area.width_m"],
        height_m=s["area.height_m"],
        cell_m=s["learning.cell_m"],
        altitude_min_m=s["uavs.altitude_min_m"],
        altitude_max_m=s["uavs.altitude_max_m"],
        altitude_levels=s["learning.altitude_levels"],
        distance_edges_m=tuple(s["learning.distance_edges_m"]),
        neighbours=neighbour_distances,
        neighbour_state=s["learning.neighbour_state"],
        locality_m=s["broadcast.range_m"],
        locality_count_max=s["learning.locality_count_max"],
    )


def q_learner(s: Scenario, seed: int, j: int, space: StateSpace) -> DQLSIPolicy:
    """The Q-learner of UAV ``j`` (DQLSI's; CQL's with a position-only ``space``), own stream."""
    return DQLSIPolicy(
        space,
        stream(seed, "uav", j, "policy"),
        learning_rate=s["learning.learning_rate"],
        discount=s["learning.discount"],
        episodes=s["learning.episodes"],
        schedule=s["learning.epsilon_schedule"],
        epsilon_start=s["learning.epsilon_start"],
        epsilon_end=s["learning.epsilon_end"],
        goal=goal_rule(s),
    )


def goal_rule(s: Scenario) -> GoalRule:
    """A fresh goal rule of the scenario's ``learning.goal`` (one per agent: rules keep state)."""
    return make_goal(s["learning.goal"], s["uavs.max_devices"], s["learning.goal_patience_steps"])


def rotor_params(s: Scenario) -> RotorcraftParams:
    """The propulsion model of a scenario."""
    return RotorcraftParams(**{f: s[f"energy.{f}"] for f in RotorcraftParams.__dataclass_fields__})


def broadcast_params(s: Scenario) -> BroadcastParams:
    """The channel model of a scenario (copies carry positions with ``sensing.neighbours = "messages"``)."""
    keys = [f for f in BroadcastParams.__dataclass_fields__ if f != "carries_position"]
    return BroadcastParams(**{f: s[f"broadcast.{f}"] for f in keys}, carries_position=sensing_params(s).from_messages)


def sensing_params(s: Scenario) -> SensingParams:
    """The information model of a scenario (``sensing.*``)."""
    return SensingParams(**{f: s[f"sensing.{f}"] for f in SensingParams.__dataclass_fields__})


def mobility_params(s: Scenario) -> MobilityParams:
    return MobilityParams(
        model=s["devices.mobility"],
        speed_min_mps=s["devices.speed_min_mps"],
        speed_max_mps=s["devices.speed_max_mps"],
        leg_s=s["devices.leg_s"],
        pause_max_s=s["devices.pause_max_s"],
    )


def start_positions(s: Scenario) -> np.ndarray:
    """Start (x, y, h) of every UAV (m): the scenario's, then evenly spaced on the south border."""
    n = s["uavs.count"]
    given = s["uavs.start_positions_m"][:n]
    spread = [[(j + 0.5) * s["area.width_m"] / n, 0.0, s["uavs.altitude_min_m"]] for j in range(len(given), n)]
    return np.array(given + spread, dtype=float).reshape(n, 3)


def initial_devices(s: Scenario, seed: int, episode: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(static, mobile) initial device positions (m): the same in every episode of a run, or a
    new layout in each ``episode`` with ``devices.fresh_layout_each_episode``."""
    n_static, n_mobile = s["devices.static"], s["devices.mobile"]
    key = ("placement", episode) if s["devices.fresh_layout_each_episode"] else ("placement",)
    xy = place_devices(
        stream(seed, *key),
        n_static + n_mobile,
        s["area.width_m"],
        s["area.height_m"],
        s["devices.placement"],
        s["devices.quadrant_weights"],
        s["devices.clusters"],
        s["devices.cluster_sigma_m"],
    )
    return xy[:n_static], xy[n_static:]


class World:
    """The actors of one episode.

    Args:
        scenario: The validated scenario.
        seed: The run seed; every actor's stream is derived from (seed, its key, episode).
        episode: Index of the episode in the run.
        policies: One policy per UAV, kept by the caller across episodes.
        trace_messages: Keep a trace of every message copy.

    Attributes:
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
        at_goal: Which UAVs have reached their goal (and hold).
        placement: The network at placement -- the instant every flying UAV had reached its
            goal -- as ``{time_s, connected_fraction, fairness, area_km2, energy_j,
            battery_j}`` (energy drawn by all UAVs from take-off, battery left in the flying
            ones), or None if that never happened (e.g. ``learning.goal = "none"``).
        controller: The central controller of a baseline, None for DQLSI.
    """

    def __init__(
        self,
        scenario: Scenario,
        seed: int,
        episode: int,
        policies: Sequence[Policy],
        trace_messages: bool = False,
    ) -> None:
        s = scenario
        self.scenario, self.seed, self.episode = s, seed, episode
        self.env = simpy.Environment()
        self.events = build_events(s)
        self.n_uavs = uav_slots(s)  # uavs.count, plus a slot per uav_join
        if len(policies) != self.n_uavs:
            raise ValueError(f"need {self.n_uavs} policies, got {len(policies)}")
        self.width_m, self.height_m = s["area.width_m"], s["area.height_m"]
        self.lower = np.array([0.0, 0.0, s["uavs.altitude_min_m"]])
        self.upper = np.array([self.width_m, self.height_m, s["uavs.altitude_max_m"]])
        self.horizontal_step_m = s["uavs.step_m"]
        self.vertical_step_m = s["uavs.vertical_step_m"]
        self.speed_mps = s["uavs.speed_mps"]
        self.decision_period_s = s["uavs.decision_period_s"]
        self.max_steps = s["learning.max_steps"]
        self.max_age_s = s["broadcast.max_age_s"]
        self.sensing = sensing_params(s)
        self.average_energy_term = s["learning.energy_term"] == "average"
        self.radio = radio_params(s)
        rotor = rotor_params(s)
        self.power_move_w = float(propulsion_power(self.speed_mps, rotor))
        self.power_hover_w = float(propulsion_power(0.0, rotor))
        self.version = 0
        self.deaths: list[tuple[int, float, str]] = []
        self._assoc_key: tuple[float, int, int] | None = None
        self._serving = np.zeros(0, dtype=np.int64)
        self._scores = np.zeros(self.n_uavs, dtype=np.int64)
        self._graph_key: tuple[float, int] | None = None
        self._graph: nx.Graph | None = None
        self._links: np.ndarray | None = None
        self._neighbours: dict[int, list[int]] = {}

        # UAV legs: from p0 at time t0, constant velocity until t_stop, then still.
        # The slots of uav_join events wait at the lower corner, not flying, until they join.
        self._uav_p0 = np.vstack([start_positions(s), np.tile(self.lower, (self.n_uavs - s["uavs.count"], 1))])
        self._uav_vel = np.zeros((self.n_uavs, 3))
        self._uav_t0 = np.zeros(self.n_uavs)
        self._uav_t_stop = np.zeros(self.n_uavs)
        self._uav_p1 = self._uav_p0.copy()  # where the current leg ends
        self._xyz_t: float | None = None
        self._xyz = self._uav_p0
        self.active = np.arange(self.n_uavs) < s["uavs.count"]
        self.entered = self.active.copy()
        self.at_goal = np.zeros(self.n_uavs, dtype=bool)
        self.placement: dict[str, float] | None = None
        #: others[j]: mask of every UAV but j.
        self.others = ~np.eye(self.n_uavs, dtype=bool)

        self.devices = DeviceField(self.env, self.width_m, self.height_m)
        static_xy, mobile_xy = initial_devices(s, seed, episode)
        self.devices.add(static_xy)
        if len(mobile_xy):
            rngs = streams(seed, ("device",), range(len(mobile_xy)), ("mobility", episode))
            self.devices.add(mobile_xy, mobility_params(s), rngs)

        self.channel = BroadcastChannel(self, broadcast_params(s), stream(seed, "channel", episode), trace_messages)
        jitter = s["uavs.start_jitter_s"]
        self.uavs: list[UAV | UAVSlot] = []
        for j in range(s["uavs.count"]):
            delay = jitter * stream(seed, "uav", j, "start", episode).random() if jitter > 0 else 0.0
            self.uavs.append(UAV(self, j, policies[j], Battery(s["uavs.battery_j"]), delay))
        for j in range(s["uavs.count"], self.n_uavs):
            self.uavs.append(UAVSlot(self, j, policies[j], Battery(s["uavs.battery_j"])))
        self.monitor = Monitor(self, s["metrics.sample_period_s"], s["metrics.area_cell_m"])
        # A baseline's policies start their central controller in the episode (actors/controller.py).
        joined = [p.join_world(self) for p in policies if hasattr(p, "join_world")]
        self.controller = joined[0] if joined else None
        # As simpy.AllOf over the UAV processes, but also waiting for the UAVs that join.
        self.done = self.env.event()
        for u in self.uavs[: s["uavs.count"]]:
            u.process.callbacks.append(self._uav_ended)
        self.event_runner = EventRunner(self, self.events)

    # --- running ------------------------------------------------------------------------

    def run(self) -> None:
        """Run the episode until every UAV has left (died or made its last step)."""
        self.env.run(until=self.done)
        self.channel.close()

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
        uav = UAV(self, j, slot.policy, Battery(battery_j), 0.0)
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

    def set_uav_leg(self, j: int, pos: np.ndarray, target: np.ndarray, duration_s: float) -> None:
        """UAV ``j`` flies in a straight line from ``pos`` now to ``target`` (m) in ``duration_s``
        (s), then hovers there."""
        now = self.env.now
        self._uav_p0[j] = pos
        self._uav_p1[j] = target
        self._uav_vel[j] = (target - pos) / duration_s if duration_s > 0.0 else 0.0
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
            local = associate(self.devices.positions(), self.uav_xyz_now()[live], self.radio)
            # local indexes the live UAVs; map it back to UAV indices (-1 stays -1).
            self._serving = np.concatenate([live, [-1]])[local]
            self._scores = connection_scores(self._serving, self.n_uavs)
            self._assoc_key = key
        return self._serving

    def scores(self) -> np.ndarray:
        """C_j of every UAV now (0 for one that left), shape (N,)."""
        self.association()
        return self._scores

    def _neighbour_links(self) -> np.ndarray:
        """(N, N) bool: flying UAVs within broadcast range of each other now; cached per
        (instant, membership version)."""
        key = (self.env.now, self.version)
        if key != self._graph_key:
            self._graph_key = key
            xyz = self.uav_xyz_now()
            d2 = ((xyz[:, None, :] - xyz[None, :, :]) ** 2).sum(axis=2)
            links = (d2 <= self.channel.p.range_m**2) & self.active[:, None] & self.active[None, :] & self.others
            if self._links is None or not np.array_equal(links, self._links):
                self._links, self._graph, self._neighbours = links, None, {}
        return self._links

    def neighbours(self, j: int) -> list[int]:
        """The flying UAVs within broadcast range of UAV ``j`` now, in increasing index order
        (the order of ``neighbour_graph().neighbors(j)``); treat it as read-only."""
        links = self._neighbour_links()
        out = self._neighbours.get(j)
        if out is None:
            out = self._neighbours[j] = np.flatnonzero(links[j]).tolist()
        return out

    def neighbour_graph(self) -> nx.Graph:
        """Graph of the flying UAVs now, an edge where two are within broadcast range.

        Built only when asked for and when the set of links changed (the same graph object is
        returned while it does not), so treat it as read-only. The channel uses
        :meth:`neighbours`, which needs no graph.
        """
        links = self._neighbour_links()
        if self._graph is None:
            g = nx.Graph()
            g.add_nodes_from(np.flatnonzero(self.active).tolist())
            a, b = np.nonzero(np.triu(links, k=1))
            g.add_edges_from(zip(a.tolist(), b.tolist(), strict=True))
            self._graph = g
        return self._graph
