"""The contract of a medium access control (MAC) on the shared medium, and its registry.

A MAC is a small state machine, one instance per station (UAV radio), driven by its *host*
(:class:`MacHost`, the SimPy side: ``actors.shared_medium``). The host hands the station's
next frame to :meth:`MAC.offer`, tells a listening MAC when the medium it senses turns busy or
idle (:meth:`MAC.medium_busy`, :meth:`MAC.medium_idle`) and when its own transmission ended
(:meth:`MAC.tx_ended`); the MAC answers by asking for timers, senses, a transmission or a drop.
Everything here is pure Python on instants (s): no SimPy, no UAV.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

from uavbs_des.models.checks import Param
from uavbs_des.models.registry import Registry

if TYPE_CHECKING:
    import numpy as np

#: Entry-point group through which installed packages can provide MACs.
ENTRY_POINT_GROUP = "uavbs_des.models.medium"


class Timer:
    """A pending call made by the host; :meth:`cancel` stops it from running."""

    __slots__ = ("fn", "cancelled")

    def __init__(self, fn: Callable[[], None]) -> None:
        self.fn = fn
        self.cancelled = False

    def cancel(self) -> None:
        self.cancelled = True

    def fire(self) -> None:
        if not self.cancelled:
            self.fn()


class MacHost(Protocol):
    """What a MAC may ask of the medium it runs on (one host serves every station)."""

    @property
    def params(self) -> Any:
        """The ``broadcast.*`` parameters in force (:class:`uavbs_des.models.params.BroadcastParams`)."""

    @property
    def n_nodes(self) -> int:
        """Stations (UAV slots) on the medium."""

    def now(self) -> float:
        """The current instant (s)."""

    def frame_s(self) -> float:
        """Airtime (s) of a frame now (the MAC's :meth:`MAC.airtime_s` of the current E)."""

    def later(self, delay_s: float, fn: Callable[[], None]) -> Timer:
        """Call ``fn`` in ``delay_s`` (s), unless the returned timer is cancelled."""

    def sensed_busy(self, node: int) -> bool:
        """The CCA state at ``node`` now: a frame it hears has been detected (the MAC's
        :attr:`MAC.detect_s` after its first bit arrived) and its last bit has not arrived."""

    def idle_since(self, node: int) -> float:
        """The instant (s) the medium last went idle at ``node`` (-inf if it never was busy)."""

    def arriving(self, node: int) -> bool:
        """Whether a frame ``node`` hears is arriving at it now (no detection delay)."""

    def energy_during(self, node: int, t0_s: float, t1_s: float) -> bool:
        """Whether a frame ``node`` hears was arriving at it at any instant of [t0, t1) (s)."""

    def transmit(self, node: int) -> None:
        """Put ``node``'s frame on the air now (the host calls :meth:`MAC.tx_ended` at its end)."""

    def give_up(self, node: int) -> None:
        """Drop ``node``'s frame (a channel-access failure); counted in ``frames_dropped_mac``."""

    def found_busy(self, node: int) -> None:
        """Count one carrier sense (CCA) of ``node`` that found the medium busy (``cca_busy``)."""

    def retried(self, node: int) -> None:
        """Count one sense of ``node`` retried after a backoff."""

    def slot_of(self, node: int) -> int:
        """``node``'s own slot in a frame of :attr:`n_nodes` slots (TDMA), drawn per episode."""


class MAC:
    """When one station's frame may go on the air. Subclass and register with :func:`register_mac`.

    Args:
        host: The medium (:class:`MacHost`).
        node: The station.
        rng: The station's own random stream.

    Class attributes:
        listens: Whether the host calls :meth:`medium_busy` and :meth:`medium_idle`.
        detect_s: Delay (s) from a frame's first bit at a station to its CCA reporting busy.
        never_drops: The MAC never gives a frame up.
        max_psdu_bits: Most bits of a frame's PSDU (MAC header, payload and FCS) its PHY
            carries; None: no limit. A scenario whose frames exceed it is refused (its
            standard defines no fragmentation of a broadcast frame).
        params: The scenario keys only this MAC uses, declared here (dotted key ->
            :class:`~uavbs_des.models.checks.Param`); ``BroadcastParams`` takes each as a field
            with :func:`uavbs_des.models.keys.shared`. Another MAC refuses them off their default.
    """

    name: ClassVar[str] = ""
    listens: ClassVar[bool] = False
    detect_s: ClassVar[float] = 0.0
    never_drops: ClassVar[bool] = True
    max_psdu_bits: ClassVar[int | None] = None
    params: ClassVar[Mapping[str, Param]] = {}

    def __init__(self, host: MacHost, node: int, rng: np.random.Generator) -> None:
        self.host, self.node, self.rng = host, node, rng

    @classmethod
    def airtime_s(cls, payload_bits: int, header_bits: int, rate_bps: float) -> float:
        """Airtime (s) of a frame of ``payload_bits`` and ``header_bits`` (MAC header and FCS)
        at ``rate_bps`` (bit/s); the PHY's own overhead is the subclass's to add."""
        return (payload_bits + header_bits) / rate_bps

    @classmethod
    def lookback_s(cls, rate_bps: float) -> float:
        """How long (s) after a frame's last bit arrived the medium must remember it, for
        :meth:`MacHost.energy_during` to look back over a CCA window."""
        return 0.0

    def offer(self) -> None:
        """The station holds a new frame to send (its previous one is done with)."""
        self.host.transmit(self.node)

    def medium_busy(self) -> None:
        """The medium sensed at this station turned busy (only if :attr:`listens`)."""

    def medium_idle(self) -> None:
        """The medium sensed at this station turned idle (only if :attr:`listens`)."""

    def tx_ended(self) -> None:
        """This station's transmission ended now."""


MACS: Registry[type[MAC]] = Registry("MAC", MAC, ENTRY_POINT_GROUP)
register_mac = MACS.register
