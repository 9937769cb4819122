"""Scenario events: the seven built-in types, and everything of :mod:`uavbs_des.models.event_base`
(the contract of an event type, its registry and the validation of ``[[events]]`` tables),
re-exported here: import this module, so that the built-in types are registered.

The seven built-in types are :class:`UAVFailure`, :class:`BatteryFault`,
:class:`ChannelBlackout`, :class:`Jamming`, :class:`DeviceSurge`, :class:`UAVJoin` and
:class:`BroadcastSettings`; docs/EVENTS.md has their parameters.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from uavbs_des.models import mobility
from uavbs_des.models.checks import REQUIRED, Param, SubkeyError, integer, number, numbers, text
from uavbs_des.models.event_base import (
    ENTRY_POINT_GROUP,
    OLD_NAMES,
    PHASES,
    REGISTRY,
    TIMING,
    Event,
    OldName,
    Timing,
    build_events,
    check_events,
    cross_check,
    make_events,
    normalise_event,
    register_event,
    uav_slots,
    unregister_event,
)

__all__ = [
    "BROADCAST_SETTINGS",
    "BUILT_INS",
    "ENTRY_POINT_GROUP",
    "OLD_NAMES",
    "PHASES",
    "REGISTRY",
    "REQUIRED",
    "SURGE_MOBILITY",
    "BatteryFault",
    "BroadcastSettings",
    "ChannelBlackout",
    "DeviceSurge",
    "Event",
    "Jamming",
    "OldName",
    "Param",
    "Timing",
    "UAVFailure",
    "UAVJoin",
    "build_events",
    "check_events",
    "cross_check",
    "events_markdown",
    "make_events",
    "normalise_event",
    "number",
    "register_event",
    "uav_slots",
    "unregister_event",
]


#: The built-in values of a device_surge's mobility; any registered mobility model is allowed.
SURGE_MOBILITY = ("static", *mobility.BUILT_INS)


def _surge_mobility(v: Any) -> str:
    if v == "static":
        return v
    try:
        return mobility.model_name(v)
    except ValueError as e:
        raise ValueError(f"'static' or {e}") from None


# --- helpers of the built-in types -----------------------------------------------------------


def _xy(v: Any) -> list[float]:
    return numbers(2)(v)


def _xyz(v: Any) -> list[float]:
    return numbers(3)(v)


def _fmt_xy(xy: Sequence[float]) -> str:
    return "(" + ", ".join(f"{c:g}" for c in xy) + ")"


def _region(center: Sequence[float] | None, radius: float) -> str:
    return "everywhere" if center is None else f"within {radius:g} m of {_fmt_xy(center)}"


def _until(end_s: float) -> str:
    return "for the rest of the episode" if end_s == math.inf else f"until {end_s:g} s"


def _check_uav(ev: Event, n_slots: int) -> None:
    uav = getattr(ev, "uav", None)
    if uav is not None and uav >= n_slots:
        raise SubkeyError(".uav", f"no UAV {uav}: the scenario has UAVs 0..{n_slots - 1}")


def _check_point(scenario: Mapping[str, Any], key: str, xy: Sequence[float] | None) -> None:
    if xy is None:
        return
    w, h = scenario["area.width_m"], scenario["area.height_m"]
    if not (0.0 <= xy[0] <= w and 0.0 <= xy[1] <= h):
        raise SubkeyError(f".{key}", f"{_fmt_xy(xy)} lies outside the {w:g} x {h:g} m area")


def _targets(ev: Event, world: Any) -> list[int]:
    """The UAV given by ``ev.uav``, or one flying UAV drawn at random; [] if none is flying."""
    if ev.uav is not None:
        return [ev.uav]
    flying = world.flying()
    return [int(world.rng.choice(flying))] if flying else []


_UAV_PARAM = Param(
    integer(0), None, "", "Index of the UAV; absent: a UAV drawn at random among those flying when it fires."
)


# --- the seven built-in types ----------------------------------------------------------------


@register_event("uav_failure")
class UAVFailure(Event):
    """A UAV dies at once (it stops serving and transmitting; its devices re-associate)."""

    params = {"uav": _UAV_PARAM}

    def check_scenario(self, scenario, n_slots):
        _check_uav(self, n_slots)

    def fire(self, world, log):
        for j in _targets(self, world) or [None]:
            if j is None:
                log("", "no UAV flying")
            else:
                log(f"uav {j}", "killed" if world.uavs[j].kill(self.name) else "not flying")


@register_event("battery_fault")
class BatteryFault(Event):
    """The remaining charge of a UAV drops by a fraction (it may then die sooner)."""

    params = {
        "uav": _UAV_PARAM,
        "fraction": Param(number(0, 1), REQUIRED, "", "Fraction of the remaining charge lost."),
    }

    def check_scenario(self, scenario, n_slots):
        _check_uav(self, n_slots)

    def fire(self, world, log):
        for j in _targets(self, world) or [None]:
            if j is None:
                log("", "no UAV flying")
                continue
            uav = world.uavs[j]
            if not uav.active:
                log(f"uav {j}", "not flying")
                continue
            lost = uav.drain_battery(self.fraction)
            log(f"uav {j}", f"lost {lost:.1f} J ({self.fraction:.0%} of the charge)")


class _Impairing(Event):
    """Shared checks of the two channel impairments."""

    def check_scenario(self, scenario, n_slots):
        _check_point(scenario, "center_m", self.center_m)
        if self.center_m is not None and self.radius_m is None:
            raise SubkeyError(".radius_m", "needed with center_m")
        if self.center_m is None and self.radius_m is not None:
            raise SubkeyError(".center_m", "needed with radius_m")


@register_event("channel_blackout")
class ChannelBlackout(_Impairing):
    """Every broadcast copy sent or received inside the region is lost, for a window."""

    params = {
        "duration_s": Param(number(0, lo_open=True), REQUIRED, "s", "Length of the blackout."),
        "center_m": Param(_xy, None, "m", "[x, y] of a circular region; absent: everywhere."),
        "radius_m": Param(number(0, lo_open=True), None, "m", "Radius of the region (with center_m)."),
    }

    def fire(self, world, log):
        world.impair(self.duration_s, 1.0, 0.0, self.center_m, self.radius_m)
        log(_region(self.center_m, self.radius_m), f"every copy lost {_until(world.now + self.duration_s)}")


@register_event("jamming")
class Jamming(_Impairing):
    """Extra loss and delay of the broadcast copies sent or received inside a region."""

    params = {
        "center_m": Param(_xy, REQUIRED, "m", "[x, y] of the jammed circle."),
        "radius_m": Param(number(0, lo_open=True), REQUIRED, "m", "Radius of the jammed circle."),
        "extra_loss": Param(number(0, 1), REQUIRED, "", "Added loss probability, 1 - (1 - p)(1 - extra)."),
        "extra_delay_s": Param(number(0), 0.0, "s", "Added delay of every copy that gets through."),
        "duration_s": Param(number(0, lo_open=True), math.inf, "s", "How long it lasts."),
    }

    def fire(self, world, log):
        world.impair(self.duration_s, self.extra_loss, self.extra_delay_s, self.center_m, self.radius_m)
        log(
            _region(self.center_m, self.radius_m),
            f"loss +{self.extra_loss:g}, delay +{self.extra_delay_s:g} s {_until(world.now + self.duration_s)}",
        )


@register_event("device_surge")
class DeviceSurge(Event):
    """``count`` devices appear, uniform in a disc (clipped to the area), static or mobile.

    Mobile ones move by their model (:mod:`uavbs_des.models.mobility`) with its ``devices.*``
    parameters.
    """

    params = {
        "count": Param(integer(1), REQUIRED, "", "Devices that appear."),
        "center_m": Param(_xy, REQUIRED, "m", "[x, y] of the crowd's centre."),
        "radius_m": Param(number(0), REQUIRED, "m", "Radius of the disc they appear in."),
        "mobility": Param(
            _surge_mobility, "static", "", "static, random_walk, random_waypoint or another registered mobility model."
        ),
    }

    def check_scenario(self, scenario, n_slots):
        _check_point(scenario, "center_m", self.center_m)

    def fire(self, world, log):
        rng = world.rng
        r = self.radius_m * np.sqrt(rng.random(self.count))
        theta = 2.0 * np.pi * rng.random(self.count)
        xy = np.asarray(self.center_m) + np.column_stack([r * np.cos(theta), r * np.sin(theta)])
        xy = np.clip(xy, 0.0, [world.width_m, world.height_m])
        added = world.add_devices(xy, None if self.mobility == "static" else self.mobility)
        log(
            f"devices {added.start}..{added.stop - 1}",
            f"{self.count} {self.mobility} devices within {self.radius_m:g} m of {_fmt_xy(self.center_m)}",
        )


@register_event("uav_join")
class UAVJoin(Event):
    """A new UAV enters at a point, with a fresh policy or one from a saved policy file.

    Its slot (index ``uavs.count + k`` for the k-th join) exists in every episode; before it
    joins (and in episodes where it does not) it is not flying and counts nowhere. Its policy
    lives across the episodes like every other; with ``policy`` it starts from agent
    ``policy_agent`` of that file (``uavbs-des run --save-policy``), whose state space must be
    this scenario's.
    """

    params = {
        "position_m": Param(_xyz, REQUIRED, "m", "[x, y, h] where it enters."),
        "battery_j": Param(number(0, lo_open=True), None, "J", "Its battery; absent: uavs.battery_j."),
        "policy": Param(text, None, "", "Saved policy file to start from (relative to the scenario file)."),
        "policy_agent": Param(integer(0), 0, "", "Which agent of that file."),
    }
    uav_slots = 1
    timed_only = True

    def check_scenario(self, scenario, n_slots):
        x, y, h = self.position_m
        lo, hi = scenario["uavs.altitude_min_m"], scenario["uavs.altitude_max_m"]
        _check_point(scenario, "position_m", (x, y))
        if not lo <= h <= hi:
            raise SubkeyError(".position_m", f"altitude {h:g} m lies outside the band {lo:g}-{hi:g} m")

    @property
    def slot(self) -> int:
        """The index of the UAV that joins."""
        return self.slots[0]

    def fire(self, world, log):
        battery = world.params.uavs.battery_j if self.battery_j is None else self.battery_j
        if not world.join_uav(self.slot, self.position_m, battery):
            log(f"uav {self.slot}", "already joined")
            return
        start = f"policy of agent {self.policy_agent} of {self.policy}" if self.policy else "its own policy"
        log(f"uav {self.slot}", f"joined at {_fmt_xy(self.position_m)} m with {start}")


#: The ``broadcast.*`` keys a ``broadcast_settings`` event can change, with their short names in its log line.
BROADCAST_SETTINGS = {"loss_probability": "loss", "delay_s": "delay", "message_bits": "E", "period_steps": "period"}


@register_event("broadcast_settings")
class BroadcastSettings(Event):
    """The broadcast channel's loss, delay, message size E or broadcast period change from now on.

    Its old name, ``channel_settings``, is still accepted (:data:`OLD_NAMES`), with a note.

    What the sliders of the live view (``uavbs-des view``) record: the same as setting the
    ``broadcast.*`` key of that name, but from this instant of the episode on. A parameter
    left out keeps its value; copies already in flight keep the delay they were sent with.
    """

    params = {
        "loss_probability": Param(number(0, 1), None, "", "New broadcast.loss_probability."),
        "delay_s": Param(number(0), None, "s", "New broadcast.delay_s."),
        "message_bits": Param(integer(1), None, "bit", "New broadcast.message_bits (E)."),
        "period_steps": Param(integer(1), None, "step", "New broadcast.period_steps."),
    }
    timed_only = True

    def check_scenario(self, scenario, n_slots):
        if all(getattr(self, key) is None for key in BROADCAST_SETTINGS):
            raise SubkeyError(".loss_probability", f"give at least one of {', '.join(BROADCAST_SETTINGS)}")

    def changes(self) -> dict[str, float]:
        """The parameters it sets (broadcast.* key without the prefix -> value)."""
        return {key: getattr(self, key) for key in BROADCAST_SETTINGS if getattr(self, key) is not None}

    def fire(self, world, log):
        changes = self.changes()
        world.retune_channel(**changes)
        log("channel", ", ".join(f"{BROADCAST_SETTINGS[k]} {v:g}" for k, v in changes.items()))


BUILT_INS = (
    "uav_failure",
    "battery_fault",
    "channel_blackout",
    "jamming",
    "device_surge",
    "uav_join",
    "broadcast_settings",
)


def events_markdown() -> str:
    """The reference table of the timing keys and of every registered type's parameters."""
    lines = ["| type | parameter | default | unit | meaning |", "|---|---|---|---|---|"]

    def row(kind: str, key: str, p: Param) -> str:
        d = p.default
        if d is REQUIRED or d is None:
            default = "required" if d is REQUIRED else ""
        else:
            default = f"{d:g}" if isinstance(d, float) else repr(d).replace("'", '"')
        return f"| {kind} | `{key}` | {default} | {p.unit} | {p.doc} |"

    lines += [row("(every type)", k, p) for k, p in TIMING.items()]
    for name in BUILT_INS:
        cls = REGISTRY[name]
        lines += [row(f"`{name}`", k, p) for k, p in cls.params.items()]
    return "\n".join(lines) + "\n"
