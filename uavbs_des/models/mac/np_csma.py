"""Non-persistent CSMA (Kleinrock & Tobagi 1975), the MAC once named ``csma``.

Sense the medium (busy while a frame the station hears is arriving: from its start plus the
propagation delay to its end plus that delay, with no detection delay); idle, send at once;
busy, back off U[0, 1) x ``broadcast.cw_min`` x 2^(k-1) slots of ``broadcast.backoff_slot_s``
after the k-th busy sense (binary exponential backoff) and sense again; still busy after
``broadcast.retry_limit`` retries, give the frame up. This is the textbook model, not a
standard's MAC: 802.11's is :mod:`uavbs_des.models.mac.dcf`, 802.15.4's
:mod:`uavbs_des.models.mac.csma_ca`.
"""

from __future__ import annotations

from uavbs_des.models.checks import Param, integer, number
from uavbs_des.models.keys import OURS
from uavbs_des.models.mac.base import MAC, register_mac


def backoff_window_slots(busy_senses: int, cw_min: int) -> int:
    """Backoff window (in backoff slots) after the k-th busy sense: cw_min x 2^(k-1)."""
    if busy_senses < 1:
        raise ValueError(f"busy_senses must be at least 1, got {busy_senses}")
    return cw_min << (busy_senses - 1)


def backoff_s(busy_senses: int, cw_min: int, slot_s: float, u: float) -> float:
    """The wait (s) after the k-th busy sense: ``u`` (a U[0, 1) draw) x the window x ``slot_s``."""
    return u * backoff_window_slots(busy_senses, cw_min) * slot_s


@register_mac("np_csma")
class NonPersistentCSMA(MAC):
    """Non-persistent CSMA (Kleinrock & Tobagi 1975): sense; idle, send; busy, back off."""

    never_drops = False
    params = {
        "broadcast.backoff_slot_s": Param(
            number(1e-9, 1.0), 9e-6, "s", "np_csma: backoff slot (802.11 OFDM PHY: 9 us).", OURS
        ),
        "broadcast.cw_min": Param(
            integer(1, 1_000_000),
            16,
            "slot",
            "np_csma: first backoff window, doubled at each busy sense (802.11 OFDM: CWmin + 1 = 16).",
            OURS,
        ),
        "broadcast.retry_limit": Param(
            integer(0, 30),
            7,
            "",
            "np_csma: busy senses retried before a frame is given up (802.11 short retry limit: 7).",
            OURS,
        ),
    }

    def offer(self) -> None:
        self._senses = 0
        self._attempt()

    def _attempt(self) -> None:
        host, node = self.host, self.node
        if not host.arriving(node):
            host.transmit(node)
            return
        host.found_busy(node)
        self._senses += 1
        p = host.params
        if self._senses > p.retry_limit:
            host.give_up(node)
            return
        host.retried(node)
        host.later(backoff_s(self._senses, p.cw_min, p.backoff_slot_s, self.rng.random()), self._attempt)
