"""Reception of UAV-to-UAV frames by SINR (``broadcast.reception = "sinr"``): path loss, capture.

* **Path loss**: free space between two UAVs in the air (Friis 1946), 20 log10(4 pi d f / c) dB
  at distance d (m, at least 1 m: the far field) and carrier f (Hz), c = 299,792,458 m/s.
* **Propagation delay**: d / c, per receiver.
* **Reception**: a frame is received when its SINR at the receiver, S / (N + I(t)), stays at
  or above the threshold over the whole time it arrives, I(t) the sum of the powers of every
  other frame arriving then (every transmitter, however far: no range), N the noise. So of two
  overlapping frames the stronger may still be received: the capture effect. A receiver that
  transmits during the frame receives nothing (half duplex).
* **Carrier sense**: a station senses a frame whose received power is at or above
  ``broadcast.cs_threshold_dbm`` (802.11 OFDM: -82 dBm, the preamble detection of 802.11-2020
  17.3.10.6).
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from uavbs_des.models.checks import Param, number
from uavbs_des.models.keys import OURS

#: Speed of light (m/s).
C_MPS = 299_792_458.0
#: Shortest distance of the path loss (m): the far field of the antennas.
MIN_DISTANCE_M = 1.0

#: The reception models of ``broadcast.reception``.
RECEPTIONS = ("disc", "sinr")

#: The scenario keys of ``sinr`` reception, declared here (dotted key -> Param); the
#: ``broadcast`` section takes each as a field (``shared``); ``disc`` refuses them off their
#: defaults.
SINR_PARAMS: dict[str, Param] = {
    "broadcast.tx_power_dbm": Param(
        number(-50.0, 60.0), 20.0, "dBm", "sinr: transmit power of the UAVs' broadcast radio (ours: 100 mW).", OURS
    ),
    "broadcast.noise_dbm": Param(
        number(-200.0, 0.0),
        -91.0,
        "dBm",
        "sinr: receiver noise (kTB over 20 MHz, -101 dBm, and the 10 dB noise figure behind 802.11-2020 17.3.10.2).",
        OURS,
    ),
    "broadcast.sinr_threshold_db": Param(
        number(-30.0, 60.0),
        9.0,
        "dB",
        "sinr: lowest SINR at which a frame is received (802.11 OFDM 6 Mbit/s: its -82 dBm minimum "
        "sensitivity, 17.3.10.2, over the -91 dBm noise).",
        OURS,
    ),
    "broadcast.frequency_hz": Param(
        number(1e6, 1e12), 2.437e9, "Hz", "sinr: carrier of the broadcast radio (ours: 2.4 GHz channel 6).", OURS
    ),
    "broadcast.cs_threshold_dbm": Param(
        number(-200.0, 60.0),
        -82.0,
        "dBm",
        "sinr: carrier sense senses a frame received at this power or more (802.11 OFDM preamble "
        "detection, 802.11-2020 17.3.10.6).",
        OURS,
    ),
}


def free_space_loss_db(distance_m: np.ndarray | float, frequency_hz: float) -> np.ndarray | float:
    """Friis free-space path loss (dB): 20 log10(4 pi d f / c), d clamped to 1 m."""
    d = np.maximum(distance_m, MIN_DISTANCE_M)
    return 20.0 * np.log10(4.0 * math.pi * d * frequency_hz / C_MPS)


def dbm_to_mw(dbm: np.ndarray | float) -> np.ndarray | float:
    """Power in mW of ``dbm``."""
    return 10.0 ** (np.asarray(dbm) / 10.0)


def mw_to_dbm(mw: np.ndarray | float) -> np.ndarray | float:
    """Power in dBm of ``mw`` (mW)."""
    return 10.0 * np.log10(mw)


def received_mw(tx_dbm: float, tx_xyz: np.ndarray, rx_xyz: np.ndarray, frequency_hz: float) -> np.ndarray:
    """Received power (mW) at each of ``rx_xyz`` ((N, 3) m) from a transmitter at ``tx_xyz``."""
    d = np.linalg.norm(rx_xyz - tx_xyz, axis=1)
    return dbm_to_mw(tx_dbm - free_space_loss_db(d, frequency_hz))


def min_sinr_db(
    signal_mw: float, noise_mw: float, window: tuple[float, float], interferers: Iterable[tuple[float, float, float]]
) -> float:
    """The lowest SINR (dB) of a frame over its arrival ``window`` (t0, t1) (s).

    Args:
        signal_mw: The frame's received power (mW).
        noise_mw: Noise power (mW).
        window: When the frame arrives at the receiver (s).
        interferers: (start, end, power mW) of every other frame as it arrives at the receiver;
            one that only touches the window (within 1e-10 s) does not interfere.
    """
    t0, t1 = window
    edges: list[tuple[float, float]] = []
    for a, b, p in interferers:
        a, b = max(a, t0), min(b, t1)
        if b - a > 1e-10:
            edges += [(a, p), (b, -p)]
    worst = 0.0
    level = 0.0
    for _, dp in sorted(edges, key=lambda e: (e[0], e[1])):  # ends before starts at one instant
        level += dp
        worst = max(worst, level)
    return float(mw_to_dbm(signal_mw / (noise_mw + worst)))
