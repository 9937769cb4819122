"""IEEE 802.15.4 unslotted CSMA-CA (``broadcast.mac = "csma_ca_802154"``) under saturation.

The reference is **an independent calculation**: :func:`symbol_clock`, a simulation of the
standard's flowchart (802.15.4-2020 6.2.5.1) on an integer clock of symbols with its own event
queue, sharing no code with the medium, its MACs or SimPy. At three loads (n = 2, 5 and 10
saturated stations in one collision domain, 250 kbit/s, a 21-octet PPDU) the probability that
a CCA finds the channel busy, that a frame sent collides and that a frame is dropped after
macMaxCsmaBackoffs + 1 busy CCAs agree within 5 % relative (or 0.005 absolute where a
probability is that small). No published table gives these numbers for broadcast frames (no
ACK) at these loads; the analytic models of the literature (Pollin et al. 2008) are for
acknowledged, slotted traffic.
"""

from __future__ import annotations

import heapq
from functools import cache

import numpy as np
import pytest

from actors.saturation import saturated
from uavbs_des.models.mac import csma_ca
from uavbs_des.models.params import BroadcastParams

HEADER_BITS = 88  # 802.15.4 data frame, short addresses, PAN ID compression: 9 octets + 2-octet FCS
PAYLOAD_BITS = 32
PARAMS = BroadcastParams(
    link_model="shared",
    mac="csma_ca_802154",
    link_rate_bps=250e3,
    message_bits=PAYLOAD_BITS,
    header_bits=HEADER_BITS,
)
FRAME_SYMBOLS = (csma_ca.PHY_OVERHEAD_BITS + HEADER_BITS + PAYLOAD_BITS) // csma_ca.SYMBOL_BITS  # 42
DURATION_S = 20.0


def symbol_clock(n: int, frames: int, seed: int) -> tuple[float, float, float]:
    """(CCA busy probability, collision probability, drop probability) of n saturated stations.

    Integer symbols throughout: a station waits U{0..2^BE - 1} x 20 symbols, senses for 8
    (busy if another's frame is on the air at any symbol of the window), and on an idle CCA
    sends 12 symbols later for FRAME_SYMBOLS; a busy CCA raises BE (to 5 at most) and, after
    the 5th, drops the frame. A station takes its next frame at once.
    """
    rng = np.random.default_rng(seed)
    queue: list[tuple[int, int, int, str]] = []
    seq = 0
    nb, be = [0] * n, [3] * n
    on_air: list[tuple[int, int, int]] = []  # (start, end, sender)
    cca = busy = sent = collided = dropped = 0

    def push(t, j, what):
        nonlocal seq
        heapq.heappush(queue, (t, seq, j, what))
        seq += 1

    def new_frame(t, j):
        nb[j], be[j] = 0, 3
        push(t + int(rng.integers(0, 2 ** be[j])) * 20, j, "cca")

    for j in range(n):
        new_frame(0, j)
    while sent + dropped < frames:
        t, _, j, what = heapq.heappop(queue)
        if what == "cca":
            push(t + 8, j, "cca_end")
        elif what == "cca_end":
            cca += 1
            t0 = t - 8
            if any(s < t and e > t0 for s, e, k in on_air if k != j):
                busy += 1
                nb[j] += 1
                be[j] = min(be[j] + 1, 5)
                if nb[j] > 4:
                    dropped += 1
                    new_frame(t, j)
                else:
                    push(t + int(rng.integers(0, 2 ** be[j])) * 20, j, "cca")
            else:
                push(t + 12, j, "tx")
        elif what == "tx":
            on_air.append((t, t + FRAME_SYMBOLS, j))
            push(t + FRAME_SYMBOLS, j, "tx_end")
        else:  # tx_end: the frame collided if another overlapped it
            start = t - FRAME_SYMBOLS
            sent += 1
            if any(s < t and e > start for s, e, k in on_air if k != j):
                collided += 1
            on_air = [f for f in on_air if f[1] > t - 64]  # keep what a later CCA or frame may meet
            new_frame(t, j)
    return busy / cca, collided / sent, dropped / (sent + dropped)


@cache
def ours(n: int):
    return saturated(PARAMS, n, DURATION_S, seed=n)


def test_the_airtime_and_timings_are_the_standards():
    assert FRAME_SYMBOLS == 42  # 6 octets of SHR and PHR, 15 of PSDU: 21 octets, 2 symbols an octet
    assert csma_ca.CsmaCa802154.airtime_s(PAYLOAD_BITS, HEADER_BITS, 250e3) == pytest.approx(42 * 16e-6)
    assert csma_ca.symbol_s(250e3) == pytest.approx(16e-6)
    assert csma_ca.UNIT_BACKOFF_SYMBOLS * csma_ca.symbol_s(250e3) == pytest.approx(320e-6)


@pytest.mark.parametrize("n", [2, 5, 10])
def test_cca_failure_collision_and_drop_probabilities_match_a_symbol_clock_simulation(n):
    r = ours(n)
    sent, busy, dropped = r.frames_sent.sum(), r.cca_busy.sum(), r.frames_dropped_mac.sum()
    alpha, p_coll, p_drop = busy / (busy + sent), r.frames_collided.sum() / sent, dropped / (sent + dropped)
    ref = symbol_clock(n, int(sent + dropped), seed=1000 + n)
    for got, want in zip((alpha, p_coll, p_drop), ref, strict=True):
        assert got == pytest.approx(want, rel=0.05, abs=0.005)


def test_a_frame_is_dropped_after_five_busy_ccas_and_counted():
    # One station holds the channel with a long frame; another's five CCAs all find it busy.
    from actors.broadcast import BroadcastChannel
    from actors.saturation import CollisionDomain

    long = BroadcastParams(link_model="shared", mac="csma_ca_802154", link_rate_bps=250e3, message_bits=400_000)
    world = CollisionDomain(2)
    ch = BroadcastChannel(world, long, np.random.default_rng(0), trace=True)

    def later():
        yield world.env.timeout(0.01)
        ch.broadcast(1, 0, 0)

    ch.broadcast(0, 0, 0)
    world.env.process(later())
    world.env.run(until=1.0)
    assert ch.shared.frames_dropped_mac.tolist() == [0, 1]
    assert ch.cca_busy[1] == csma_ca.MAX_CSMA_BACKOFFS + 1
    assert [m[5] for m in ch.trace if m[1] == 1] == ["dropped_mac"]


# --- the PHY's longest frame ----------------------------------------------------------------


def _shared(mac: str, rate_bps: float, message_bits: int, **more) -> dict:
    broadcast = {"link_model": "shared", "mac": mac, "link_rate_bps": rate_bps, "message_bits": message_bits}
    return {"broadcast": broadcast | more}


@pytest.mark.parametrize(
    ("mac", "rate_bps", "limit_bits"),
    [("csma_ca_802154", 250e3, 8 * 127), ("dcf_80211", 6e6, 8 * 4095)],  # aMaxPHYPacketSize; aPSDUMaxLength
)
def test_a_frame_longer_than_the_phy_carries_is_refused(mac, rate_bps, limit_bits):
    """802.15.4-2020 11.3: a PSDU (MAC header, payload, FCS) of at most 127 octets; 802.11-2020
    17.4.5: at most 4095 with the OFDM PHY. E + header_bits at the limit runs; one bit more is
    one error naming the key, also when a broadcast_settings event would grow E."""
    from uavbs_des.models.config import ScenarioError, from_mapping

    header = BroadcastParams().header_bits
    assert from_mapping(_shared(mac, rate_bps, limit_bits - header)).params.broadcast.copy_bits == limit_bits - header
    too_long = rf"broadcast.message_bits: a frame of {limit_bits + 1} bits .*\({limit_bits} bits\)"
    with pytest.raises(ScenarioError, match=too_long):
        from_mapping(_shared(mac, rate_bps, limit_bits - header + 1))
    event = {"type": "broadcast_settings", "at_s": 5.0, "message_bits": limit_bits}
    with pytest.raises(ScenarioError, match=r"events\[0\].message_bits: a frame of"):
        from_mapping(_shared(mac, rate_bps, 32) | {"events": [event]})
    # A MAC without a PHY limit takes any E (aloha, with the same frame).
    assert from_mapping(_shared("aloha", rate_bps, limit_bits)).params.broadcast.message_bits == limit_bits
