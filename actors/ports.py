"""What each actor needs of the world, as typing protocols (a leaf: it imports no other actor
that imports it).

:class:`actors.world.World` builds the actors and hands itself to them; each actor knows it
only through the narrow view below, so no actor module imports :mod:`actors.world` (which
imports them all) and the actors form no import loop. A view is structural
(:class:`typing.Protocol`): the world satisfies every one of them without naming them, and a
test can hand an actor any small object with those members. Members the actors only read and
that the world holds as a more specific type (its channel, its UAVs) are read-only properties.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np
import simpy

from actors.devices import DeviceField
from uavbs_des.models.downlink import RadioParams
from uavbs_des.models.params import BroadcastParams, Params
from uavbs_des.models.reward import Reward
from uavbs_des.models.sensing import SensingParams


class Endpoint(Protocol):
    """Where the broadcast channel delivers a copy (a UAV's :class:`actors.broadcast.Inbox`)."""

    def receive(self, sender: int, score: float, sent_s: float, xyz: Any = None, row: int = -1) -> None: ...


class Channel(Protocol):
    """The broadcast channel (:class:`actors.broadcast.BroadcastChannel`) as the others use it."""

    p: BroadcastParams
    trace: list[tuple] | None
    impairments: list[Any]
    #: Per-sender counters (copies; bits).
    sent: np.ndarray
    delivered: np.ndarray
    lost: np.ndarray
    bits: np.ndarray

    def attach(self, j: int, endpoint: Endpoint) -> None: ...

    def detach(self, j: int) -> None: ...

    def broadcast(self, sender: int, score: int, step: int) -> int: ...

    def impair(self, impairment: Any) -> None: ...

    def retune(self, **changes: float) -> BroadcastParams: ...


class ChannelWorld(Protocol):
    """What the broadcast channel reads: the clock, the fleet size, who is in range, where."""

    env: simpy.Environment
    n_uavs: int

    def neighbours(self, j: int) -> list[int]: ...

    def uav_xy_now(self) -> np.ndarray: ...


class Fleet(Protocol):
    """The shared read-only views of an episode (see :class:`actors.world.World`)."""

    env: simpy.Environment
    n_uavs: int
    #: Which UAVs are flying / have entered the episode, shape (N,).
    active: np.ndarray
    entered: np.ndarray

    def association(self) -> np.ndarray: ...

    def scores(self) -> np.ndarray: ...

    def uav_xyz_now(self) -> np.ndarray: ...

    def active_mask(self) -> np.ndarray: ...

    def any_active(self) -> bool: ...


class UAVWorld(Fleet, Protocol):
    """What a UAV agent (:class:`actors.uav.UAV`) reads and calls: its flight parameters, the
    channel, its leg, and the world's hooks for its goal and its departure."""

    @property
    def channel(self) -> Channel: ...

    others: np.ndarray
    max_steps: int
    max_age_s: float
    average_energy_term: bool
    reward: Reward
    sensing: SensingParams
    seed: int
    episode: int
    horizontal_step_m: float
    vertical_step_m: float
    speed_mps: float
    decision_period_s: float
    clock_drift_ppm: float
    decision_jitter_s: float
    power_move_w: float
    power_hover_w: float
    lower: np.ndarray
    upper: np.ndarray

    def uav_position(self, j: int) -> np.ndarray: ...

    def sensed_distances(self, j: int, rng: np.random.Generator | None) -> np.ndarray: ...

    def set_uav_leg(self, j: int, pos, target, duration_s: float) -> None: ...

    def uav_reached_goal(self, j: int) -> None: ...

    def uav_left(self, j: int, cause: str) -> None: ...


class MonitorWorld(Fleet, Protocol):
    """What the network sampler (:class:`actors.monitor.Monitor`) reads."""

    width_m: float
    height_m: float
    radio: RadioParams

    def live_xyz(self) -> np.ndarray: ...


class EventLog(Protocol):
    rows: list[dict[str, Any]]


class RecorderWorld(Fleet, Protocol):
    """What the snapshot recorder (:class:`actors.recorder.Recorder`) reads."""

    devices: DeviceField
    deaths: list[tuple[int, float, str]]

    @property
    def channel(self) -> Channel: ...

    @property
    def event_runner(self) -> EventLog: ...


class EventsWorld(Fleet, Protocol):
    """What scenario events (:mod:`actors.events`) read and act through."""

    seed: int
    episode: int
    params: Params
    width_m: float
    height_m: float
    devices: DeviceField

    @property
    def uavs(self) -> Sequence[Any]: ...

    @property
    def channel(self) -> Channel: ...

    def join_uav(self, j: int, position_m: Any, battery_j: float) -> bool: ...

    def neighbour_graph(self) -> Any: ...


class ControllerWorld(Fleet, Protocol):
    """What a baseline's central controller (:mod:`actors.baselines`) reads."""

    episode: int
    radio: RadioParams
    decision_period_s: float
    devices: DeviceField

    @property
    def uavs(self) -> Sequence[Any]: ...


@runtime_checkable
class JoinsWorld(Protocol):
    """A policy whose episode needs an actor of its own (a baseline's central controller): the
    world calls :meth:`join_world` once, when the episode is built, and keeps what the first
    returns as ``world.controller``."""

    def join_world(self, world: Any) -> Any:
        """Start the policy's own actor in ``world`` (an :class:`actors.world.World`) and return it."""
