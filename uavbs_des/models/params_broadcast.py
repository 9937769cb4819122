"""The ``broadcast.*`` section of :class:`uavbs_des.models.params.Params`: the UAV-to-UAV medium,
one field per scenario key."""

from __future__ import annotations

import math
from dataclasses import dataclass

from uavbs_des.models.checks import choice, integer, number
from uavbs_des.models.constants import POSITION_BITS
from uavbs_des.models.keys import (
    BITS_MAX,
    DELAY,
    OURS,
    PAPER_IV,
    PROBABILITY,
    RANGE_MAX_M,
    key,
    shared,
)
from uavbs_des.models.link import LINK_MODELS
from uavbs_des.models.mac import mac_name
from uavbs_des.models.mac.np_csma import NonPersistentCSMA
from uavbs_des.models.messaging import EveryK, OnChange, Quantised, messaging_name
from uavbs_des.models.reception import RECEPTIONS, SINR_PARAMS

#: Models of broadcast losses: independent per copy, or bursty (Gilbert-Elliott).
LOSS_MODELS = ("iid", "gilbert_elliott")


@dataclass(frozen=True)
class BroadcastParams:
    """``broadcast.*``: the UAV-to-UAV channel (the field names are the keys').

    The defaults are the paper's perfect channel: lossless, instant, every UAV in range.

    Attributes:
        message_bits: E, bits of one copy.
        delay_s: Fixed one-way delay (s).
        delay_jitter_s: Extra delay uniform in [0, jitter] per copy (s).
        loss_probability: Loss probability of a copy (of the good state for GE).
        loss_model: ``iid`` or ``gilbert_elliott``.
        ge_p_good_to_bad, ge_p_bad_to_good: GE transition probabilities per copy on a link.
        ge_loss_bad: Loss probability in the GE bad state.
        range_m: Largest UAV-to-UAV distance of a link (m).
        link_rate_bps: Link rate (bit/s); each copy is delayed E / rate more (serialisation).
        link_model: ``ideal`` (copies serialised in parallel), ``queue`` (one at a time,
            FIFO) or ``shared`` (one frame per broadcast on a medium shared by all in range).
        queue_copies: ``queue``: a sender's buffer (copies, the one on the air included);
            ``shared``: the frames a sender holds waiting for the medium.
        header_bits: ``shared``: MAC header and FCS of a frame (bit); ``dcf_80211`` and
            ``csma_ca_802154`` add their PHY preamble and header to it.
        mac: ``shared``: the medium access (:mod:`uavbs_des.models.mac`: ``aloha``,
            ``slotted_aloha``, ``np_csma``, ``dcf_80211``, ``csma_ca_802154``, ``tdma``).
        backoff_slot_s: ``np_csma``: the backoff slot (s).
        cw_min: ``np_csma``: the first backoff window (slots), doubled at each busy sense.
        retry_limit: ``np_csma``: busy senses retried before a frame is given up.
        reception: ``shared``: ``disc`` (range and overlap) or ``sinr`` (:mod:`uavbs_des.models.reception`).
        tx_power_dbm, noise_dbm, sinr_threshold_db, frequency_hz, cs_threshold_dbm: ``sinr``: the
            radio's transmit power (dBm), noise (dBm), reception threshold (dB), carrier (Hz)
            and carrier-sense threshold (dBm).
        policy: The messaging policy (:mod:`uavbs_des.models.messaging`).
        change_threshold: ``on_change``: score change (devices) that triggers a send.
        heartbeat_s: ``on_change``: longest silence (s).
        score_bits: ``quantised``: bits of the score (E).
        period_steps: ``every_k``: an agent broadcasts at every k-th of its decisions.
        max_age_s: Received scores older than this count as missing (s).
        carries_position: Copies carry the sender's position (``sensing.neighbours =
            "messages"``); derived from the ``sensing`` section, not a key of its own.
        score_payload_bits: The score's bits when the messaging policy sets them (``quantised``:
            ``score_bits``), else None (``message_bits``); derived, not a key.
    """

    message_bits: int = key(integer(1, BITS_MAX), 32, "bit", "E, size of one connection-score message.", OURS)
    delay_s: float = key(DELAY, 0.0, "s", "Fixed one-way delay of every message.", PAPER_IV)
    delay_jitter_s: float = key(DELAY, 0.0, "s", "Extra delay, uniform in [0, jitter], per copy.", PAPER_IV)
    loss_probability: float = key(
        PROBABILITY, 0.0, "", "Probability that one copy is lost (iid; the good state of GE).", PAPER_IV
    )
    loss_model: str = key(choice(*LOSS_MODELS), "iid", "", "iid losses, or bursty Gilbert-Elliott.", OURS)
    ge_p_good_to_bad: float = key(PROBABILITY, 0.05, "", "GE: chance per copy of entering the bad state.", OURS)
    ge_p_bad_to_good: float = key(PROBABILITY, 0.5, "", "GE: chance per copy of leaving the bad state.", OURS)
    ge_loss_bad: float = key(PROBABILITY, 1.0, "", "GE: loss probability in the bad state.", OURS)
    range_m: float = key(
        number(0, RANGE_MAX_M, lo_open=True, inf_ok=True),
        math.inf,
        "m",
        "UAV-to-UAV range; copies go only to UAVs within it.",
        PAPER_IV,
    )
    link_rate_bps: float = key(
        number(1, 1e12, inf_ok=True),
        math.inf,
        "bit/s",
        "Link rate; each copy is delayed E / rate more (serialisation; queued with link_model = queue).",
        PAPER_IV,
    )
    link_model: str = key(
        choice(*LINK_MODELS),
        "ideal",
        "",
        "ideal: every copy serialised at once, in parallel (no queue); queue: a sender transmits one "
        "copy at a time at link_rate_bps through a FIFO buffer of queue_copies; shared: one frame per "
        "broadcast on one channel shared by every UAV in range, with collisions (docs/MODEL.md).",
        OURS,
    )
    queue_copies: int = key(
        integer(1, 1_000_000),
        30,
        "copy",
        "queue link: most copies in a sender's buffer, the one on the air included; more are dropped "
        "(ours: ten broadcasts of the paper's four UAVs); shared link: most frames a sender holds.",
        OURS,
    )
    header_bits: int = key(
        integer(0, BITS_MAX),
        224,
        "bit",
        "shared link: MAC overhead of a frame, added to E on the air (802.11: a 24-byte MAC header "
        "and a 4-byte FCS); airtime is (E + header_bits) / link_rate_bps, plus the PHY preamble and "
        "header with dcf_80211 and csma_ca_802154 (docs/MODEL.md).",
        OURS,
    )
    mac: str = key(
        mac_name,
        "aloha",
        "",
        "shared link: medium access, aloha (send at once), slotted_aloha (at the next slot of one "
        "frame time), np_csma (non-persistent carrier sense, Kleinrock-Tobagi; once csma), dcf_80211 "
        "(IEEE 802.11 DCF for broadcast, OFDM), csma_ca_802154 (IEEE 802.15.4 unslotted CSMA-CA) or "
        "tdma (one slot per UAV); docs/MODEL.md.",
        OURS,
    )
    backoff_slot_s: float = shared(NonPersistentCSMA.params["broadcast.backoff_slot_s"])
    cw_min: int = shared(NonPersistentCSMA.params["broadcast.cw_min"])
    retry_limit: int = shared(NonPersistentCSMA.params["broadcast.retry_limit"])
    reception: str = key(
        choice(*RECEPTIONS),
        "disc",
        "",
        "shared link: disc (every UAV in range receives a frame nothing overlaps) or sinr (received "
        "while its SINR stays above sinr_threshold_db; free-space path loss, capture; docs/MODEL.md).",
        OURS,
    )
    tx_power_dbm: float = shared(SINR_PARAMS["broadcast.tx_power_dbm"])
    noise_dbm: float = shared(SINR_PARAMS["broadcast.noise_dbm"])
    sinr_threshold_db: float = shared(SINR_PARAMS["broadcast.sinr_threshold_db"])
    frequency_hz: float = shared(SINR_PARAMS["broadcast.frequency_hz"])
    cs_threshold_dbm: float = shared(SINR_PARAMS["broadcast.cs_threshold_dbm"])
    policy: str = key(
        messaging_name,
        "always",
        "",
        "What an agent sends, when: always (its score every decision, the paper's), every_k (every "
        "period_steps), on_change, quantised or learned (docs/MODEL.md).",
        PAPER_IV,
    )
    change_threshold: float = shared(OnChange.params["broadcast.change_threshold"])
    heartbeat_s: float = shared(OnChange.params["broadcast.heartbeat_s"])
    score_bits: int = shared(Quantised.params["broadcast.score_bits"])
    period_steps: int = shared(EveryK.params["broadcast.period_steps"])
    max_age_s: float = key(
        number(0, 1e9, lo_open=True, inf_ok=True),
        math.inf,
        "s",
        "Received scores (and positions, with sensing.neighbours = messages) older than this count as missing.",
        OURS,
    )
    carries_position: bool = False  # not a key: derived from sensing.neighbours (Params.from_values)
    score_payload_bits: int | None = None  # not a key: derived from broadcast.policy (Params.from_values)

    @property
    def copy_bits(self) -> int:
        """E of one copy (bit): ``message_bits`` (or the messaging policy's own, e.g.
        ``quantised``'s ``score_bits``), plus the position if it carries one."""
        score = self.message_bits if self.score_payload_bits is None else self.score_payload_bits
        return score + (POSITION_BITS if self.carries_position else 0)
