"""IEEE 802.15.4 unslotted CSMA-CA, 2450 MHz O-QPSK PHY (``broadcast.mac = "csma_ca_802154"``).

The algorithm is IEEE Std 802.15.4-2020 6.2.5.1 (CSMA-CA algorithm, nonbeacon-enabled PAN):
NB = 0 and BE = macMinBe; wait a random number of whole unit backoff periods in [0, 2^BE - 1];
perform a CCA; idle, send the frame after the RX-to-TX turnaround; busy, NB += 1 and
BE = min(BE + 1, macMaxBe), and if NB > macMaxCsmaBackoffs drop the frame (a channel-access
failure, counted in ``frames_dropped_mac``), else wait again. Broadcast frames are not
acknowledged (6.7.4.1: no AR for a broadcast destination), so there is no retransmission.

Constants, in symbols of 16 us (O-QPSK at 2450 MHz: 62.5 ksymbol/s, 4 bits a symbol,
250 kbit/s, 802.15.4-2020 12.1):

* aUnitBackoffPeriod 20 symbols: 8.4.2 (MAC constants).
* macMinBe 3, macMaxBe 5, macMaxCsmaBackoffs 4 (defaults): 8.4.3.1 (MAC PIB attributes).
* CCA over 8 symbols: 10.2.8 (CCA); energy of a frame heard at any instant of the window makes
  it busy (CCA mode 1, energy above threshold).
* aTurnaroundTime 12 symbols: 11.3 (PHY constants).
* The PPDU's SHR (4-octet preamble and 1-octet SFD) and 1-octet PHR, 48 bits ahead of the
  PSDU (MAC header, payload and FCS): 12.1.2 (PPDU format).
* aMaxPHYPacketSize 127 octets, the longest PSDU (the PHR's 7-bit frame length): 11.3 (PHY
  constants). A scenario whose E plus ``broadcast.header_bits`` exceeds it is refused.

At another rate than 250 kbit/s the symbol is 4 bits at that rate (the PHY's timing scaled).
"""

from __future__ import annotations

from uavbs_des.models.mac.base import MAC, register_mac

#: Bits per O-QPSK symbol (802.15.4-2020 12.1).
SYMBOL_BITS = 4
#: aUnitBackoffPeriod (symbols), 802.15.4-2020 8.4.2.
UNIT_BACKOFF_SYMBOLS = 20
#: CCA detection time (symbols), 802.15.4-2020 10.2.8.
CCA_SYMBOLS = 8
#: aTurnaroundTime, RX-to-TX (symbols), 802.15.4-2020 11.3.
TURNAROUND_SYMBOLS = 12
#: macMinBe, macMaxBe, macMaxCsmaBackoffs (defaults), 802.15.4-2020 8.4.3.1.
MIN_BE, MAX_BE, MAX_CSMA_BACKOFFS = 3, 5, 4
#: SHR (preamble and SFD) and PHR ahead of the PSDU (bits), 802.15.4-2020 12.1.2.
PHY_OVERHEAD_BITS = 8 * (4 + 1 + 1)
#: The standard's rate (bit/s): 62.5 ksymbol/s of 4 bits, 802.15.4-2020 12.1.
RATE_BPS = 250e3
#: aMaxPHYPacketSize (octets), the longest PSDU, 802.15.4-2020 11.3.
MAX_PHY_PACKET_OCTETS = 127


def symbol_s(rate_bps: float) -> float:
    """One O-QPSK symbol (s) at ``rate_bps`` (16 us at 250 kbit/s)."""
    return SYMBOL_BITS / rate_bps


@register_mac("csma_ca_802154")
class CsmaCa802154(MAC):
    """IEEE 802.15.4 unslotted CSMA-CA (module docstring)."""

    never_drops = False
    max_psdu_bits = 8 * MAX_PHY_PACKET_OCTETS

    @classmethod
    def airtime_s(cls, payload_bits: int, header_bits: int, rate_bps: float) -> float:
        """SHR and PHR, then the PSDU (MAC header, payload and FCS), at ``rate_bps``."""
        return (PHY_OVERHEAD_BITS + header_bits + payload_bits) / rate_bps

    @classmethod
    def lookback_s(cls, rate_bps: float) -> float:
        """The CCA window (8 symbols): a frame must be remembered that long after its end."""
        return CCA_SYMBOLS * symbol_s(rate_bps)

    def offer(self) -> None:
        self.nb, self.be = 0, MIN_BE
        self._backoff()

    def _symbol_s(self) -> float:
        return symbol_s(self.host.params.link_rate_bps)

    def _backoff(self) -> None:
        periods = int(self.rng.integers(0, 2**self.be))
        self.host.later(periods * UNIT_BACKOFF_SYMBOLS * self._symbol_s(), self._cca)

    def _cca(self) -> None:
        t0 = self.host.now()
        self.host.later(CCA_SYMBOLS * self._symbol_s(), lambda: self._cca_done(t0))

    def _cca_done(self, t0_s: float) -> None:
        host, node = self.host, self.node
        if not host.energy_during(node, t0_s, host.now()):
            host.later(TURNAROUND_SYMBOLS * self._symbol_s(), lambda: host.transmit(node))
            return
        host.found_busy(node)
        self.nb += 1
        self.be = min(self.be + 1, MAX_BE)
        if self.nb > MAX_CSMA_BACKOFFS:
            host.give_up(node)
            return
        host.retried(node)
        self._backoff()
