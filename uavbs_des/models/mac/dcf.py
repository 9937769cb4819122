"""IEEE 802.11 DCF for group-addressed (broadcast) frames, OFDM PHY (``broadcast.mac = "dcf_80211"``).

The constants are those of IEEE Std 802.11-2020 for the OFDM PHY (clause 17) at 20 MHz:

* aSlotTime 9 us, aSIFSTime 16 us, aCCATime under 4 us, aCWmin 15, aCWmax 1023: 17.4.5
  (OFDM PHY characteristics).
* DIFS = aSIFSTime + 2 x aSlotTime = 34 us: 10.3.2.3 (IFS) and 10.3.7 (DCF timing relations).
* The CCA reports a frame busy within 4 us of the start of its preamble: 17.3.10.6 (CCA
  requirements); a station that starts at a slot boundary is therefore not yet sensed by
  another that starts at the same boundary (aSlotTime covers aCCATime, aRxTxTurnaroundTime,
  aAirPropagationTime and aMACProcessingDelay: 10.3.7).
* TXTIME = T_PREAMBLE (16 us) + T_SIGNAL (4 us) + T_SYM (4 us) x ceil((16 + 8 x LENGTH + 6) /
  N_DBPS), N_DBPS the data bits per OFDM symbol (24 at 6 Mbit/s): 17.4.3 (TXTIME calculation;
  the 16 SERVICE bits and 6 tail bits of 17.3.5.2-17.3.5.3).
* aPSDUMaxLength 4095 octets, the longest PSDU of the OFDM PHY: 17.4.5 (OFDM PHY
  characteristics). A scenario whose E plus ``broadcast.header_bits`` exceeds it is refused.

Access (10.3.4.2 basic access, 10.3.4.3 backoff procedure for DCF, 10.3.3 random backoff time):

* A frame that finds the medium idle, with no backoff pending, goes once the medium has been
  idle for DIFS -- at once if it already has. So stations in exact lock step collide.
* A frame that finds the medium busy (or sees it turn busy during that DIFS) draws a backoff
  counter uniform in [0, CW]; the counter is decremented at the end of each idle slot after the
  medium has been idle for DIFS, frozen while the medium is busy, and the frame goes when it
  reaches 0.
* After every transmission the station draws a new counter (post-backoff) and counts it down
  the same way, with or without a frame to send; a frame offered while it runs waits for it.
* Group-addressed frames are not acknowledged and never retransmitted (10.3.6), so CW stays
  CWmin and no frame is ever given up.
* ``cca_busy`` counts each time a frame waiting for access finds the medium busy: on arrival,
  or as the medium turns busy during its DIFS or its backoff (a freeze).

The medium busy/idle reports come from the host, from the frames each station hears (its CCA,
:attr:`DCF.detect_s` after a frame's first bit arrives, until its last bit has arrived).
"""

from __future__ import annotations

import math

from uavbs_des.models.mac.base import MAC, Timer, register_mac

#: aPSDUMaxLength of the OFDM PHY (octets), 802.11-2020 17.4.5.
PSDU_MAX_OCTETS = 4095
#: aSlotTime (s), 802.11-2020 17.4.5, OFDM at 20 MHz.
SLOT_S = 9e-6
#: aSIFSTime (s), 802.11-2020 17.4.5.
SIFS_S = 16e-6
#: DIFS = aSIFSTime + 2 x aSlotTime (s), 802.11-2020 10.3.2.3.
DIFS_S = SIFS_S + 2 * SLOT_S
#: aCWmin and aCWmax (slots), 802.11-2020 17.4.5.
CW_MIN, CW_MAX = 15, 1023
#: aCCATime (s): the CCA reports a frame busy within 4 us of its start, 802.11-2020 17.4.5, 17.3.10.6.
CCA_S = 4e-6
#: T_PREAMBLE, T_SIGNAL and T_SYM of the OFDM PPDU (s), 802.11-2020 17.4.3.
PREAMBLE_S, SIGNAL_S, SYMBOL_S = 16e-6, 4e-6, 4e-6
#: SERVICE and tail bits of the DATA field, 802.11-2020 17.3.5.2-17.3.5.3.
SERVICE_BITS, TAIL_BITS = 16, 6

# Slot counts within this fraction of a slot of a whole number are that number.
_EPS = 1e-6


def ofdm_txtime_s(mpdu_bits: int, rate_bps: float) -> float:
    """TXTIME (s) of an OFDM PPDU carrying ``mpdu_bits`` (MAC header, body and FCS) at
    ``rate_bps`` (802.11-2020 17.4.3): preamble, SIGNAL and whole 4-us symbols of N_DBPS bits."""
    n_dbps = rate_bps * SYMBOL_S
    symbols = math.ceil((SERVICE_BITS + mpdu_bits + TAIL_BITS) / n_dbps - _EPS)
    return PREAMBLE_S + SIGNAL_S + SYMBOL_S * symbols


@register_mac("dcf_80211")
class DCF(MAC):
    """IEEE 802.11 DCF for broadcast frames, OFDM PHY (module docstring)."""

    listens = True
    detect_s = CCA_S
    max_psdu_bits = 8 * PSDU_MAX_OCTETS

    def __init__(self, host, node, rng) -> None:
        super().__init__(host, node, rng)
        self.cw = CW_MIN  # group-addressed frames: no retry, CW stays CWmin
        self.counter: int | None = None  # backoff slots left; None: no backoff pending
        self._pending = False  # a frame waits for access
        self._tx = False  # on the air
        self._timer: Timer | None = None
        self._resume_s: float | None = None  # instant the countdown runs from (idle + DIFS)
        self._idle_s = -math.inf  # the medium went idle here (own transmissions included)

    @classmethod
    def airtime_s(cls, payload_bits: int, header_bits: int, rate_bps: float) -> float:
        """TXTIME of the PPDU: PHY preamble and header, then MAC header, FCS and payload."""
        return ofdm_txtime_s(payload_bits + header_bits, rate_bps)

    def _draw(self) -> int:
        return int(self.rng.integers(0, self.cw + 1))

    def offer(self) -> None:
        self._pending = True
        if self.counter is not None:  # a backoff is pending: the frame goes when it reaches 0
            return
        host = self.host
        if host.sensed_busy(self.node):
            host.found_busy(self.node)
            self.counter = self._draw()  # counted down once the medium has been idle for DIFS
            return
        ready = max(self._idle_s, host.idle_since(self.node)) + DIFS_S
        now = host.now()
        if now >= ready - _EPS * SLOT_S:
            self._send()
        else:  # idle for less than DIFS: wait for the rest (a busy medium meanwhile means backoff)
            self._timer = host.later(ready - now, self._send)

    def medium_busy(self) -> None:
        if self._tx:
            return
        if self._pending:  # a frame waiting for access finds the medium busy (a deferral)
            self.host.found_busy(self.node)
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        if self.counter is not None:
            if self._resume_s is not None:  # freeze: keep the slots not yet counted down
                done = math.floor((self.host.now() - self._resume_s) / SLOT_S + _EPS)
                if done > 0:
                    self.counter = max(self.counter - done, 0)
        elif self._pending:  # busy during the DIFS before sending: the backoff procedure
            self.counter = self._draw()
        self._resume_s = None

    def medium_idle(self) -> None:
        if self._tx:
            return
        self._idle_s = self.host.now()
        self._resume()

    def _resume(self) -> None:
        """The medium is idle from now: count the backoff down from DIFS on."""
        if self.counter is None:
            return
        self._resume_s = self.host.now() + DIFS_S
        self._timer = self.host.later(DIFS_S + self.counter * SLOT_S, self._expire)

    def _expire(self) -> None:
        self._timer, self.counter, self._resume_s = None, None, None
        if self._pending:
            self._send()

    def _send(self) -> None:
        self._timer = None
        self._pending = False
        self._tx = True
        self.host.transmit(self.node)

    def tx_ended(self) -> None:
        self._tx = False
        self._idle_s = self.host.now()
        self.counter = self._draw()  # post-backoff, after every transmission
        if not self.host.sensed_busy(self.node):
            self._resume()
