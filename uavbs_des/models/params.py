"""Typed, frozen parameters of a scenario: what the actors and policies receive.

A scenario file is read and validated once (:mod:`uavbs_des.models.config`); its dotted keys
then become one :class:`Params` (``Scenario.params``), a frozen dataclass per section whose
field names are the keys' names, so ``channel.sinr_threshold_db`` in the TOML is
``params.channel.sinr_threshold_db`` in the code, and from there
``params.radio.sinr_threshold_db`` where the association uses it. The flow is

    file -> config.load_scenario (parse, --set, validate) -> Scenario.params -> World, policies

The front (run API, CLI, sweeps) keeps the :class:`~uavbs_des.models.config.Scenario` for I/O
(``summary.json``'s config block); the actors never see its dotted keys.

Each scenario key is declared once, as a field of these dataclasses, with
:func:`uavbs_des.models.keys.key` (checker and bounds, default, unit, meaning, source); the
scenario schema (``config.SCHEMA``) is derived from the fields. What is built from a
:class:`Params` lives elsewhere: the initial layout in :mod:`uavbs_des.models.initial_layout`, the
policies in :mod:`uavbs_des.models.policy_factory`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from uavbs_des.models import air_to_ground as a2g
from uavbs_des.models.checks import boolean, identifier, integer, number, text
from uavbs_des.models.downlink import RadioParams
from uavbs_des.models.energy import RotorcraftParams
from uavbs_des.models.event_types import check_events, uav_slots
from uavbs_des.models.keys import (
    AREA_MAX_M,
    OURS,
    PAPER_IV,
    PERIOD,
    SEED_MAX,
    frozen,
    key,
    key_fields,
    sections,
)
from uavbs_des.models.messaging import make_messaging
from uavbs_des.models.mobility import MobilityModel, make_mobility, mobility_names
from uavbs_des.models.params_broadcast import LOSS_MODELS, BroadcastParams
from uavbs_des.models.params_learning import DISTANCE_EDGES_MAX, BaselineParams, LearningParams
from uavbs_des.models.params_radio import ASSIGNMENTS, CHANNELS_MAX, ChannelParams
from uavbs_des.models.params_uav import AreaParams, DeviceParams, UAVParams
from uavbs_des.models.reward import Reward, make_reward
from uavbs_des.models.sensing import SensingParams
from uavbs_des.models.start import grid_shape
from uavbs_des.models.streams import stream

__all__ = [
    "ASSIGNMENTS",
    "CHANNELS_MAX",
    "DISTANCE_EDGES_MAX",
    "LOSS_MODELS",
    "SECTIONS",
    "AreaParams",
    "BaselineParams",
    "BroadcastParams",
    "ChannelParams",
    "DeviceParams",
    "LearningParams",
    "MetricsParams",
    "OutputParams",
    "Params",
    "UAVParams",
    "uav_channels",
]

# --- the sections (params_uav, params_radio, params_broadcast, params_learning and here) ---


@dataclass(frozen=True)
class MetricsParams:
    """``metrics.*``: the network samples.

    Attributes:
        sample_period_s: Period of the samples (s).
        area_cell_m: Raster cell of the area estimate (m).
    """

    sample_period_s: float = key(PERIOD, 1.0, "s", "Period of the network samples (connected, fairness, area).", OURS)
    area_cell_m: float = key(number(1, AREA_MAX_M), 50.0, "m", "Raster cell of the area estimate.", OURS)


@dataclass(frozen=True)
class OutputParams:
    """``output.*``.

    Attributes:
        trace_messages: Keep (and write) every message copy.
    """

    trace_messages: bool = key(boolean, False, "", "Write every message copy to messages.csv.", OURS)


# --- the root ------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class Params:
    """Every parameter of a validated scenario, typed: one attribute per section.

    Build it with ``scenario.params`` (:meth:`from_values` of the validated values). The order
    of the fields is the order of the keys (``config.SCHEMA``, ``summary.json``'s config):
    the top-level keys and the sections, each of whose fields is a key
    (:func:`uavbs_des.models.keys.declared_keys`).

    Attributes:
        name: Free-text name of the scenario.
        seed: The scenario's run seed.
        method: Placement method (``dqlsi`` or a baseline).
        area, uavs, channel, energy, devices, broadcast, sensing, learning, metrics, output, baselines:
            The sections (``energy`` is the propulsion model's :class:`RotorcraftParams`).
        events: The normalised ``[[events]]`` tables (read-only by convention; the world
            builds fresh event objects from them in every episode).
        n_slots: UAV slots: ``uavs.count`` plus one per ``uav_join`` event.
        reward: The reward strategy of ``learning.reward``, built with the scenario's values.
        mobility_models: Every mobility model the scenario uses (``devices.mobility`` and the
            ``device_surge`` events'), by name, built with their ``devices.*`` parameters
            (a registered model's own keys live only there).
        source: Where the scenario came from, for error messages.
    """

    name: str = key(text, "", "", "Free-text name of the scenario.")
    seed: int = key(integer(0, SEED_MAX), 0, "", "Run seed; every actor's stream derives from it (--seed).")
    method: str = key(
        identifier,
        "dqlsi",
        "",
        "Placement method, a name registered in uavbs_des.methods: dqlsi, or a baseline: cql "
        "(cluster Q-learning), is (iterative search), es (exhaustive search), is_mozaffari and "
        "cql_centroid (IS and CQL as their own papers define them); see docs/REPRODUCTION.md and "
        "docs/EXTENDING.md.",
        PAPER_IV,
    )
    area: AreaParams
    uavs: UAVParams
    channel: ChannelParams
    energy: RotorcraftParams
    devices: DeviceParams
    broadcast: BroadcastParams
    sensing: SensingParams
    learning: LearningParams
    metrics: MetricsParams
    output: OutputParams
    baselines: BaselineParams
    events: tuple[dict[str, Any], ...] = key(
        check_events, [], "", "Failure and disaster events: [[events]] tables, see docs/EVENTS.md."
    )
    # Not keys: derived from them, or built from them.
    n_slots: int
    reward: Reward
    mobility_models: Mapping[str, MobilityModel]
    source: str = "<scenario>"

    @classmethod
    def from_values(cls, values: Mapping[str, Any], source: str = "<scenario>") -> Params:
        """The parameters of validated values (dotted key -> value, every key present).

        Lists become tuples, so that the whole object is immutable (but the event tables).
        """
        parts = {name: _section(kind, name, values) for name, kind in SECTIONS.items()}
        from_messages = parts["sensing"].from_messages
        bc = parts["broadcast"]
        payload = make_messaging(bc, parts["learning"], parts["uavs"].max_devices).payload_bits()
        parts["broadcast"] = replace(
            bc,
            carries_position=from_messages,
            score_payload_bits=None if payload == bc.message_bits else payload,
        )
        return cls(
            **parts,
            **{f.name: frozen(values[f.name]) for f in key_fields(cls)},  # name, seed, method, events
            n_slots=uav_slots(values),
            reward=make_reward(values),
            mobility_models={name: make_mobility(values, name) for name in mobility_names(values)},
            source=source,
        )

    def mobility_model(self, name: str | None = None) -> MobilityModel:
        """The built mobility model ``name`` (default: ``devices.mobility``), one the scenario uses."""
        return self.mobility_models[self.devices.mobility if name is None else name]

    @property
    def radio(self) -> RadioParams:
        """The radio model of the association (noise converted from dBm to W), the scenario's
        seed drawing a ``random`` channel assignment: :meth:`radio_for`."""
        return self.radio_for(None)

    def radio_for(self, seed: int | None = None) -> RadioParams:
        """The radio model of the association in the run of ``seed`` (default: the scenario's),
        one entry per UAV slot in its per-UAV attributes when the channels or the powers differ.

        With K = ``channel.channels``, the noise is that of one channel's band: the scenario's
        ``noise_dbm`` (the whole band) minus 10 log10 K.
        """
        c = self.channel
        k = c.channels
        base = RadioParams(
            tx_power_w=c.tx_power_w,
            attenuation_db=c.attenuation_db,
            path_loss_exponent=c.path_loss_exponent,
            noise_w=10.0 ** (c.noise_dbm / 10.0) / 1000.0,
            sinr_threshold_db=c.sinr_threshold_db,
            max_devices=self.uavs.max_devices,
            interference=c.interference,
        )
        if c.model == "free_space" and k == 1 and not c.tx_powers_w:
            return base  # the paper's radio, exactly as before these keys
        n = self.n_slots
        return replace(
            base,
            noise_w=base.noise_w / k,
            model=c.model,
            carrier_hz=c.carrier_hz,
            environment=a2g.ENVIRONMENTS[c.environment] if c.model == "al_hourani" else None,
            los=c.los,
            channels=k,
            uav_channel=tuple(uav_channels(self, self.seed if seed is None else seed).tolist()) if k > 1 else None,
            uav_power_w=tuple(c.tx_powers_w[j % len(c.tx_powers_w)] for j in range(n)) if c.tx_powers_w else None,
        )


def uav_channels(p: Params, seed: int) -> np.ndarray:
    """The channel of every UAV slot (``channel.assignment``), shape (n_slots,), in [0, K).

    * ``reuse``: UAV j sits in cell (col, row) = (j mod cols, j div cols) of the near-square
      grid of ``uavs.start = "grid"`` (:func:`uavbs_des.models.start.grid_shape`) and takes
      channel (col + s row) mod K with s = max(1, floor(K / 2)). For K >= 4 all eight grid
      neighbours of a UAV are on other channels (|dc + s dr| <= s + 1 < K, and 0 only for
      dc = dr = 0); for K = 2 and 3, its four side neighbours.
    * ``random``: uniform over the K channels, drawn once per run from the stream
      ``("downlink", "channels")``: the same in every episode of a run.
    * a list: UAV j takes ``list[j mod len(list)]``.
    """
    c, n, k = p.channel, p.n_slots, p.channel.channels
    j = np.arange(n)
    if c.assignment == "reuse":
        cols, _ = grid_shape(p.uavs.count, p.area.width_m, p.area.height_m)
        return (j % cols + max(1, k // 2) * (j // cols)) % k
    if c.assignment == "random":
        return stream(seed, "downlink", "channels").integers(0, k, n)
    given = np.asarray(c.assignment, dtype=np.int64)
    return given[j % len(given)]


def _section(kind: type, name: str, values: Mapping[str, Any]) -> Any:
    return kind(**{f.name: frozen(values[f"{name}.{f.name}"]) for f in key_fields(kind)})


#: Section name (the part of a key before the dot) -> its parameter class, in key order.
SECTIONS: dict[str, type] = sections(Params)
