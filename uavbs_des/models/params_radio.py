"""The ``channel.*`` section of :class:`uavbs_des.models.params.Params`: the downlink radio (Eq. 1),
the air-to-ground channel, frequency reuse and transmit powers, one field per scenario key."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from uavbs_des.models import air_to_ground as a2g
from uavbs_des.models.checks import choice, integer, number, numbers
from uavbs_des.models.keys import (
    AL_HOURANI,
    OURS,
    PAPER_III,
    key,
)

#: Most channels of channel.channels.
CHANNELS_MAX = 1024
#: The rules of channel.assignment (besides a list of channels).
ASSIGNMENTS = ("reuse", "random")


def _assignment(v: Any) -> str | list[int]:
    """Checker of ``channel.assignment``: one of :data:`ASSIGNMENTS`, or a non-empty list of
    channel numbers (0-based; below channel.channels, checked with the scenario)."""
    if isinstance(v, str) and v in ASSIGNMENTS:
        return v
    if (
        isinstance(v, list)
        and 0 < len(v) <= 10_000
        and all(isinstance(x, int) and not isinstance(x, bool) and 0 <= x < CHANNELS_MAX for x in v)
    ):
        return list(v)
    raise ValueError(f"'reuse', 'random' or a list of 1..10,000 channel numbers in [0, {CHANNELS_MAX - 1}]")


@dataclass(frozen=True)
class ChannelParams:
    """``channel.*``: the downlink radio model (Eq. 1), as the file states it.

    :attr:`Params.radio` turns it into the association's :class:`RadioParams` (noise in W).
    The defaults are ours (the paper gives no radio numbers): 2 GHz free space, 20 dBm, a
    1 MHz channel with a 7 dB noise figure; the threshold is calibrated (docs/REPRODUCTION.md).

    Attributes:
        tx_power_w: P, transmit power of a UAV (W).
        attenuation_db: eta, attenuation at 1 m (dB).
        path_loss_exponent: alpha (dimensionless).
        noise_dbm: sigma^2, noise power at a device (dBm).
        sinr_threshold_db: gamma_th, SINR needed to be served (dB).
        interference: How the association sums the interference: ``"auto"``, ``"exact"`` or
            ``"bounded"`` (:mod:`uavbs_des.models.bounded`).
        model: Path loss: ``free_space`` (eta d^-alpha, the paper's) or ``al_hourani``
            (:mod:`uavbs_des.models.air_to_ground`).
        environment: ``al_hourani``: the built-up environment (its a, b, eta_LoS, eta_NLoS).
        los: ``al_hourani``: ``mean`` path loss, or a ``bernoulli`` LoS/NLoS draw per link.
        carrier_hz: ``al_hourani``: carrier frequency of the free-space part (Hz).
        channels: K, channels the UAVs share out; the noise is over one channel's band.
        assignment: Channel of each UAV: ``reuse``, ``random`` or a list (:func:`uav_channels`).
        tx_powers_w: Transmit power of UAV 0, 1, ... (W; cycled; empty: ``tx_power_w`` for all).
    """

    tx_power_w: float = key(number(0, 1e4, lo_open=True), 0.1, "W", "P, transmit power of a UAV.", OURS)
    attenuation_db: float = key(number(-300, 300), -38.46, "dB", "eta, attenuation at 1 m.", OURS)
    path_loss_exponent: float = key(number(0, 10, lo_open=True), 2.0, "", "alpha, path-loss exponent.", OURS)
    noise_dbm: float = key(number(-300, 100), -107.0, "dBm", "sigma^2, noise power at a device.", OURS)
    sinr_threshold_db: float = key(number(-300, 300), -2.5, "dB", "gamma_th, SINR needed to be served.", OURS)
    interference: str = key(
        choice("auto", "exact", "bounded"),
        "auto",
        "",
        "Interference sum: every UAV (exact), exact near each device and interpolated beyond a radius, the SINR "
        "within 1 % and who reaches gamma_th exact (bounded), or bounded from 2^22 device-UAV pairs (auto).",
        OURS,
    )
    # --- the air-to-ground channel, frequency reuse and power (docs/MODEL.md, "The downlink") ---
    model: str = key(
        choice(*a2g.MODELS),
        "free_space",
        "",
        "Path loss: free_space (eta P d^-alpha, line of sight, the paper's Eq. 1) or al_hourani (free space at "
        "channel.carrier_hz plus the mean excess loss of Al-Hourani et al. 2014's LoS probability; attenuation_db "
        "and path_loss_exponent then do not apply).",
        PAPER_III,
    )
    environment: str = key(
        choice(*a2g.ENVIRONMENTS),
        "urban",
        "",
        "al_hourani: the environment whose (a, b, eta_LoS, eta_NLoS) apply: suburban, urban, dense_urban or "
        "high_rise_urban (Al-Hourani et al. 2014).",
        AL_HOURANI,
    )
    los: str = key(
        choice(*a2g.LOS_MODES),
        "mean",
        "",
        "al_hourani: mean (the paper's mean path loss, deterministic) or bernoulli (each device-UAV link LoS with "
        "probability P_LoS, from one uniform per link and episode of its own stream).",
        AL_HOURANI,
    )
    carrier_hz: float = key(
        number(1e6, 1e12),
        2e9,
        "Hz",
        "al_hourani: carrier frequency of the free-space loss (2 GHz: the frequency of the free-space default "
        "attenuation_db = -38.46 dB, (lambda / 4 pi)^2 at 2 GHz).",
        OURS,
    )
    channels: int = key(
        integer(1, CHANNELS_MAX),
        1,
        "",
        "K: channels shared out among the UAVs; only co-channel UAVs interfere, and the noise is over one "
        "channel's share of the band (noise_dbm - 10 log10 K). 1: the paper's one shared channel.",
        PAPER_III,
    )
    assignment: str | tuple[int, ...] = key(
        _assignment,
        "reuse",
        "",
        "channels > 1: the channel of each UAV: reuse ((col + s row) mod K on the near-square grid of "
        "uavs.start = grid, s = max(1, floor(K / 2)): grid neighbours on other channels), random (uniform, "
        "once per run) or a list of channels of UAV 0, 1, ... (cycled).",
        OURS,
    )
    tx_powers_w: tuple[float, ...] = key(
        numbers(lo=1e-9, hi=1e4),
        [],
        "W",
        "Transmit power of UAV 0, 1, ... (cycled over the UAVs); [] (default): tx_power_w for every UAV.",
        OURS,
    )
