"""Ground devices: static ones, and mobile ones moved by a SimPy timeout per leg.

All devices live in shared numpy arrays (leg start position, velocity, start time), so the
positions of every device at any instant come from one vectorised call
(:func:`uavbs_des.models.mobility.positions_at`); no device costs an event per time step. The
legs come from the devices' mobility model (:mod:`uavbs_des.models.mobility`), which this module
only drives: a grouped model (random walk: its legs all last ``leg_s``) gets one chain of
timeouts for every batch of devices added together, each drawing from its own stream; any
other (random waypoint: legs of their own lengths) a chain per device. The devices of a reflecting model
(random walk) are folded into the area in closed form
(:func:`uavbs_des.models.mobility.reflected_positions`).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from functools import partial

import numpy as np
import simpy

from uavbs_des.models import mobility as mob
from uavbs_des.models.mobility import MobilityModel
from uavbs_des.models.streams import FamilyRows, StreamFamily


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
        #: Random-walk devices, whose straight legs are folded at the border.
        self.reflecting = np.zeros(0, dtype=bool)
        self._reflecting: slice | np.ndarray | None = None  # the random-walk devices' indices
        self._straight: slice | np.ndarray | None = None  # the other mobile devices' indices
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
        mobility: MobilityModel | None = None,
        rngs: Sequence[np.random.Generator] | StreamFamily | None = None,
    ) -> range:
        """Add devices at ``xy`` (m, shape (K, 2)); mobile ones when ``mobility`` is given.

        Args:
            xy: Initial positions (m).
            mobility: Mobility model, or None for static devices.
            rngs: One random stream per new device (required for mobile ones): generators, or a
                :class:`~uavbs_des.models.streams.StreamFamily` (drawn on arrays by the models
                that can).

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
        reflect = mobility is not None and mobility.reflecting
        self.reflecting = np.concatenate([self.reflecting, np.full(k, reflect)])
        self._reflecting = _rows(self.reflecting)
        self._straight = _rows(self.mobile & ~self.reflecting)
        self.version += 1
        self._cache_t = None
        if mobility is not None:
            if rngs is None or len(rngs) != k:
                raise ValueError("mobile devices need one random stream each")
            if mobility.grouped:
                idx = np.arange(first, first + k)
                _drive(self, idx, mobility.group_legs(rngs, lambda: self.positions()[idx]))
            else:
                if mobility.uniform_draws and isinstance(rngs, StreamFamily):
                    rngs = FamilyRows(rngs)  # no Generator object per device
                for i, rng in zip(range(first, first + k), rngs, strict=True):
                    _drive(self, i, mobility.device_legs(rng, partial(self.position_of, i)))
        return range(first, first + k)

    def positions(self) -> np.ndarray:
        """Positions (m) of every device now, shape (M, 2); cached per instant."""
        now = self.env.now
        if self._cache_t != now:
            xy = self.p0.copy()  # static devices stay where they are
            r = self._straight
            if r is not None:
                xy[r] = mob.positions_at(self.p0[r], self.vel[r], self.t0[r], now)
            r = self._reflecting
            if r is not None:
                xy[r] = mob.reflected_positions(self.p0[r], self.vel[r], self.t0[r], now, self.width_m, self.height_m)
            self._cache_xy = xy
            self._cache_t = now
        return self._cache_xy

    def position_of(self, i: int) -> tuple[float, float]:
        """Position (x, y) in m of device ``i`` now."""
        if self.reflecting[i]:
            one, w, h = slice(i, i + 1), self.width_m, self.height_m
            xy = mob.reflected_positions(self.p0[one], self.vel[one], self.t0[one], self.env.now, w, h)
            return (float(xy[0, 0]), float(xy[0, 1]))
        dt = self.env.now - float(self.t0[i])
        x0, y0 = self.p0[i].tolist()
        vx, vy = self.vel[i].tolist()
        return (x0 + vx * dt, y0 + vy * dt)

    def set_leg(self, i, pos, vel) -> None:
        """Device ``i`` (an index or an index array) starts a new straight leg now, at ``pos`` (m)
        with ``vel`` (m/s)."""
        self.p0[i] = pos
        self.vel[i] = vel
        self.t0[i] = self.env.now
        self.legs += i.size if isinstance(i, np.ndarray) else 1  # np.size of an int costs 4 us
        # The position now is unchanged (legs are continuous), so only later instants move.
        self._cache_t = None


def _rows(mask: np.ndarray) -> slice | np.ndarray | None:
    """The indices of ``mask``: a slice when they are contiguous (the usual case: no copies),
    else an index array; None when there are none."""
    idx = np.flatnonzero(mask)
    if not len(idx):
        return None
    return slice(idx[0], idx[-1] + 1) if idx[-1] - idx[0] == len(idx) - 1 else idx


def _drive(field: DeviceField, i, legs: Iterator[mob.Leg]) -> None:
    """Start each leg of ``legs`` for device(s) ``i`` when the one before ends, the first now.

    A callback on each leg's timeout, not a process: the same legs at the same instants
    (a leg starts where the last ended, so the order among events of one instant does not
    move a position), without a process and its start event per device.
    """
    env = field.env

    def next_leg(_event=None) -> None:
        leg = next(legs, None)
        if leg is not None:
            pos, vel, duration = leg
            field.set_leg(i, pos, vel)
            env.timeout(duration).callbacks.append(next_leg)

    next_leg()
