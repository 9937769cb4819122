"""The ``area.*``, ``uavs.*`` and ``devices.*`` sections of :class:`uavbs_des.models.params.Params`:
the ground, the fleet and the devices, one field per scenario key."""

from __future__ import annotations

from dataclasses import dataclass

from uavbs_des.models import mobility as mob
from uavbs_des.models.checks import boolean, choice, integer, number, numbers, points3
from uavbs_des.models.keys import (
    AREA_MAX_M,
    AUTHORS,
    DEVICES_MAX,
    LENGTH_MAX_M,
    OURS,
    PAPER_V,
    PERIOD,
    POSITIVE_LENGTH,
    key,
    shared,
)
from uavbs_des.models.placement import PLACEMENTS
from uavbs_des.models.start import STARTS


@dataclass(frozen=True)
class AreaParams:
    """``area.*``: the square (or rectangle) the devices live in.

    Attributes:
        width_m: Width along x (m).
        height_m: Height along y (m).
    """

    width_m: float = key(number(1, AREA_MAX_M), 1000.0, "m", "Width (x) of the area.", PAPER_V)
    height_m: float = key(number(1, AREA_MAX_M), 1000.0, "m", "Height (y) of the area.", PAPER_V)


@dataclass(frozen=True)
class UAVParams:
    """``uavs.*``: the fleet and how a UAV flies.

    Attributes:
        count: Number of UAV-BSs at take-off (the slots of ``uav_join`` events come on top).
        battery_j: Battery capacity of each UAV (J).
        start_positions_m: Given start (x, y, h) of UAV 0, 1, ... (m) (the rest:
            :func:`uavbs_des.models.initial_layout.start_positions`).
        start: Where the others start: ``line``, ``grid`` or ``random`` (:mod:`uavbs_des.models.start`).
        altitude_min_m, altitude_max_m: Flight band (m).
        step_m: Horizontal move of one action (m).
        vertical_step_m: Vertical move of up / down (m).
        speed_mps: Flight speed (m/s).
        decision_period_s: delta_t, time between two decisions of an agent (s).
        start_jitter_s: Each agent's first decision is delayed by U[0, jitter] (s).
        max_devices: Most devices one UAV serves at once.
        clock_drift_ppm: Each agent's clock runs fast or slow by U[-ppm, ppm] parts per
            million, drawn once per agent and run: its period is delta_t (1 + drift).
        decision_jitter_s: Each decision period is lengthened by U[0, jitter] (s).
    """

    count: int = key(integer(1, 10_000), 4, "", "Number of UAV-BSs (up to 10,000, uav_join events included).", PAPER_V)
    battery_j: float = key(number(0, 1e9, lo_open=True), 50_000.0, "J", "Battery capacity of each UAV.", OURS)
    start_positions_m: tuple[tuple[float, float, float], ...] = key(
        points3,
        [],
        "m",
        "Start [x, y, h] of UAV 0, 1, ...; UAVs without one start as uavs.start places them.",
        OURS,
    )
    start: str = key(
        choice(*STARTS),
        "line",
        "",
        "Where the UAVs without a uavs.start_positions_m entry start, at the lowest altitude: line "
        "(evenly spaced on the southern border, the paper's launch line), grid (one per cell of a "
        "near-square grid of the area, for swarms) or random (uniform over the area, once per run); "
        "see docs/SCALE.md.",
        OURS,
    )
    altitude_min_m: float = key(number(1, LENGTH_MAX_M), 200.0, "m", "Lowest flight altitude.", AUTHORS)
    altitude_max_m: float = key(number(1, LENGTH_MAX_M), 400.0, "m", "Highest flight altitude.", AUTHORS)
    step_m: float = key(POSITIVE_LENGTH, 20.0, "m", "Horizontal move of one action.", PAPER_V)
    vertical_step_m: float = key(POSITIVE_LENGTH, 15.0, "m", "Vertical move of up/down.", AUTHORS)
    speed_mps: float = key(
        number(0, 300, lo_open=True), 20.0, "m/s", "Flight speed; a move lasts step/speed, then hover.", AUTHORS
    )
    decision_period_s: float = key(PERIOD, 1.0, "s", "delta_t, time between two decisions of an agent.", AUTHORS)
    start_jitter_s: float = key(
        number(0, 3600), 0.0, "s", "Each agent's first decision is delayed by U[0, jitter] (asynchrony).", OURS
    )
    max_devices: int = key(integer(1, DEVICES_MAX), 150, "", "Most devices one UAV serves at once.", PAPER_V)
    clock_drift_ppm: float = key(
        number(0, 1e5),
        0.0,
        "ppm",
        "Each agent's clock runs fast or slow by U[-ppm, ppm] (drawn once per agent and run): its decision "
        "period is delta_t (1 + drift); quartz oscillators drift by tens of ppm (docs/MODEL.md).",
        OURS,
    )
    decision_jitter_s: float = key(
        number(0, 3600),
        0.0,
        "s",
        "Each decision period is lengthened by U[0, jitter] (a scheduling delay), so decision instants "
        "spread continuously (asynchrony; docs/MODEL.md).",
        OURS,
    )


@dataclass(frozen=True)
class DeviceParams:
    """``devices.*``: the ground devices, their initial layout and their mobility.

    Attributes:
        static, mobile: Number of static and of mobile devices.
        placement: Initial placement of all devices (``uniform``, ``quadrants``, ``clusters``).
        quadrant_weights: Weights of the SW, SE, NW, NE quadrants (``quadrants``).
        clusters: Number of hot spots (``clusters``).
        cluster_sigma_m: Spread of a hot spot (m).
        fresh_layout_each_episode: A new initial layout in every episode (else one per run).
        mobility: Model of the mobile devices (a registered name; the built model, with its
            parameters, is :meth:`Params.mobility_model`).
        speed_min_mps, speed_max_mps: Speed range of the built-in models (m/s).
        leg_s: Duration of a random-walk leg (s).
        pause_max_s: Longest random-waypoint pause (s).
    """

    static: int = key(integer(0, DEVICES_MAX), 400, "", "Number of static devices.", PAPER_V)
    mobile: int = key(integer(0, DEVICES_MAX), 0, "", "Number of mobile devices.", PAPER_V)
    placement: str = key(choice(*PLACEMENTS), "uniform", "", "Initial placement of all devices.", OURS)
    quadrant_weights: tuple[float, ...] = key(
        numbers(4, lo=0, hi=1e6),
        [3.0, 1.0, 3.0, 1.0],
        "",
        "Weights of the SW, SE, NW, NE quadrants (quadrants).",
        OURS,
    )
    clusters: int = key(integer(1, 1_000_000), 4, "", "Number of hot spots (clusters).", OURS)
    cluster_sigma_m: float = key(
        number(0, AREA_MAX_M, lo_open=True), 100.0, "m", "Spread of a hot spot (clusters).", OURS
    )
    fresh_layout_each_episode: bool = key(
        boolean, False, "", "Draw a new initial layout in every episode (else one per run seed).", OURS
    )
    mobility: str = key(mob.model_name, "random_walk", "", "Model of the mobile devices.", PAPER_V)
    # The built-in models' parameters, declared by the models (uavbs_des.models.mobility); a
    # registered model's own keys join a scenario that uses it, and live only in the model.
    speed_min_mps: float = shared(mob.SPEED_MIN)
    speed_max_mps: float = shared(mob.SPEED_MAX)
    leg_s: float = shared(mob.RandomWalk.params["leg_s"])
    pause_max_s: float = shared(mob.RandomWaypoint.params["pause_max_s"])
