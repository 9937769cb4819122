"""Ground devices: static ones, and mobile ones that are SimPy processes waking once per leg.

All devices live in shared numpy arrays (leg start position, velocity, start time), so the
positions of every device at any instant come from one vectorised call
(:func:`uavbs_des.mobility.positions_at`); no device costs an event per time step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import simpy

from uavbs_des import mobility as mob


@dataclass(frozen=True)
class MobilityParams:
    """Parameters of the device mobility models (see :mod:`uavbs_des.mobility`).

    Attributes:
        model: ``random_walk`` or ``random_waypoint``.
        speed_min_mps, speed_max_mps: Speed range (m/s).
        leg_s: Duration of a random-walk leg (s).
        pause_max_s: Longest random-waypoint pause (s).
    """

    model: str
    speed_min_mps: float
    speed_max_mps: float
    leg_s: float
    pause_max_s: float


class DeviceField:
    """Every ground device of an episode.

    Args:
        env: The SimPy environment.
        width_m, height_m: Area (m).
    """

    def __init__(self, env: simpy.Environment, width_m: float, height_m: float) -> None:
        self.env = env
        self.width_m, self.height_m = width_m, height_m
        self.p0 = np.zeros((0, 2))
        self.vel = np.zeros((0, 2))
        self.t0 = np.zeros(0)
        self.mobile = np.zeros(0, dtype=bool)
        self.legs = 0  # legs started, for the benchmarks
        #: Bumped when devices are added, so that cached associations are dropped.
        self.version = 0
        self._cache_t: float | None = None
        self._cache_xy = np.zeros((0, 2))

    def __len__(self) -> int:
        return len(self.t0)

    def add(
        self,
        xy: np.ndarray,
        mobility: MobilityParams | None = None,
        rngs: list[np.random.Generator] | None = None,
    ) -> range:
        """Add devices at ``xy`` (m, shape (K, 2)); mobile ones when ``mobility`` is given.

        Args:
            xy: Initial positions (m).
            mobility: Mobility model, or None for static devices.
            rngs: One random stream per new device (required for mobile ones).

        Returns:
            The indices of the new devices.
        """
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        first, k = len(self), len(xy)
        now = self.env.now
        self.p0 = np.concatenate([self.p0, xy])
        self.vel = np.concatenate([self.vel, np.zeros((k, 2))])
        self.t0 = np.concatenate([self.t0, np.full(k, now)])
        self.mobile = np.concatenate([self.mobile, np.full(k, mobility is not None)])
        self.version += 1
        self._cache_t = None
        if mobility is not None:
            if rngs is None or len(rngs) != k:
                raise ValueError("mobile devices need one random stream each")
            walker = _random_walk if mobility.model == "random_walk" else _random_waypoint
            for i, rng in zip(range(first, first + k), rngs, strict=True):
                self.env.process(walker(self, i, rng, mobility))
        return range(first, first + k)

    def positions(self) -> np.ndarray:
        """Positions (m) of every device now, shape (M, 2); cached per instant."""
        now = self.env.now
        if self._cache_t != now:
            self._cache_xy = mob.positions_at(self.p0, self.vel, self.t0, now)
            self._cache_t = now
        return self._cache_xy

    def position_of(self, i: int) -> tuple[float, float]:
        """Position (x, y) in m of device ``i`` now."""
        dt = self.env.now - float(self.t0[i])
        x0, y0 = self.p0[i].tolist()
        vx, vy = self.vel[i].tolist()
        return (x0 + vx * dt, y0 + vy * dt)

    def set_leg(self, i: int, pos, vel) -> None:
        """Device ``i`` starts a new straight leg now, at ``pos`` (m) with ``vel`` (m/s)."""
        self.p0[i] = pos
        self.vel[i] = vel
        self.t0[i] = self.env.now
        self.legs += 1
        # The position now is unchanged (legs are continuous), so only later instants move.
        self._cache_t = None


def _random_walk(field: DeviceField, i: int, rng: np.random.Generator, m: MobilityParams):
    env, w, h = field.env, field.width_m, field.height_m
    while True:
        vel = mob.random_walk_velocity(rng, m.speed_min_mps, m.speed_max_mps)
        pos = field.position_of(i)
        remaining = m.leg_s
        while True:
            field.set_leg(i, pos, vel)
            t_border = mob.time_to_border(pos, vel, w, h)
            if remaining <= t_border:
                yield env.timeout(remaining)
                break
            yield env.timeout(t_border)
            remaining -= t_border
            pos, vel = mob.reflect(field.position_of(i), vel, w, h)
            pos, vel = tuple(pos.tolist()), tuple(vel.tolist())


def _random_waypoint(field: DeviceField, i: int, rng: np.random.Generator, m: MobilityParams):
    env, w, h = field.env, field.width_m, field.height_m
    while True:
        pause = mob.random_waypoint_pause(rng, m.pause_max_s)
        if pause > 0.0:
            field.set_leg(i, field.position_of(i), (0.0, 0.0))
            yield env.timeout(pause)
        pos = np.clip(field.position_of(i), 0.0, [w, h])
        vel, travel = mob.random_waypoint_leg(rng, pos, w, h, m.speed_min_mps, m.speed_max_mps)
        field.set_leg(i, pos, vel)
        yield env.timeout(travel)
