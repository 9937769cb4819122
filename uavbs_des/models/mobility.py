"""Kinematics of ground-device mobility, after Camp, Boleng & Davies (2002).

Devices move in straight legs at constant velocity, so a device's position at any instant is
``p0 + v (t - t0)`` (folded into the area for a random walk, :func:`reflected_positions`); the
SimPy device actors (``actors.devices``) only wake when a leg ends.

* Random walk (RW): each leg draws a speed uniform in [v_min, v_max] and a direction uniform in
  [0, 2 pi) and lasts a fixed time; a device that meets the border is reflected (the leg goes on
  with the mirrored velocity).
* Random waypoint (RWP): pause uniform in [0, pause_max], then travel at a speed uniform in
  [v_min, v_max] to a destination uniform in the area, and repeat.
"""

from __future__ import annotations

import math

import numpy as np


def positions_at(p0: np.ndarray, vel: np.ndarray, t0: np.ndarray, t: float) -> np.ndarray:
    """Positions (m) at time t (s) of devices moving on legs (p0 [m], vel [m/s], t0 [s])."""
    return p0 + vel * (t - t0)[:, None]


def reflected_positions(
    p0: np.ndarray, vel: np.ndarray, t0: np.ndarray, t: float, width_m: float, height_m: float
) -> np.ndarray:
    """Positions (m) at time t (s) of devices on legs reflected at the border of the area.

    A leg that meets a wall goes on with the mirrored velocity, so its position is the straight
    line ``p0 + v (t - t0)`` folded into [0, width] x [0, height]: in closed form, with no
    event per reflection.
    """
    u = positions_at(p0, vel, t0, t)
    size = np.array([width_m, height_m])
    u = np.mod(u, 2.0 * size)  # in [0, 2 size): exact for points already inside
    return np.where(u > size, 2.0 * size - u, u)


def random_walk_velocity(rng: np.random.Generator, speed_min_mps: float, speed_max_mps: float) -> tuple[float, float]:
    """Velocity (vx, vy) in m/s of a new RW leg: uniform speed, uniform direction."""
    u_speed, u_theta = rng.random(2).tolist()  # Python floats: faster scalar maths below
    speed = speed_min_mps + (speed_max_mps - speed_min_mps) * u_speed
    theta = 2.0 * math.pi * u_theta
    return (speed * math.cos(theta), speed * math.sin(theta))


def random_waypoint_leg(
    rng: np.random.Generator,
    pos: np.ndarray,
    width_m: float,
    height_m: float,
    speed_min_mps: float,
    speed_max_mps: float,
) -> tuple[np.ndarray, float]:
    """A new RWP travel leg from ``pos``.

    Returns:
        (velocity in m/s, travel time in s) towards a destination uniform in the area.
    """
    dest = np.array([rng.uniform(0.0, width_m), rng.uniform(0.0, height_m)])
    speed = rng.uniform(speed_min_mps, speed_max_mps)
    delta = dest - pos
    dist = math.hypot(delta[0], delta[1])
    if dist == 0.0:
        return np.zeros(2), 0.0
    return delta * (speed / dist), dist / speed


def random_waypoint_pause(rng: np.random.Generator, pause_max_s: float) -> float:
    """Pause time (s) of RWP, uniform in [0, pause_max_s]."""
    return rng.uniform(0.0, pause_max_s) if pause_max_s > 0.0 else 0.0
