"""Scenario events: the contract of an event type, its registry, and the validation of
``[[events]]`` tables; the seven built-in types are :mod:`uavbs_des.models.event_types`, which
re-exports everything here (import it, so that the built-in types are registered).

A scenario declares events in ``[[events]]`` tables. Each has a ``type`` (a name in the
registry), its timing and its parameters::

    [[events]]
    type = "uav_failure"
    at_s = 30.0          # s since the episode's start
    uav = 0

Timing (every type):

* ``at_s`` -- the instant (s since the episode's start) at which it fires once; or
* ``rate_per_s`` -- a Poisson process: it fires at exponential inter-arrival times of mean
  1 / rate (s), between ``from_s`` (default 0) and ``until_s`` (default inf);
* ``episode`` -- only in this episode (an integer, 0-based) or these episodes (a list); every
  episode when absent;
* ``phase`` -- ``"all"`` (default), ``"learn"`` (learning episodes only) or ``"eval"``
  (evaluation episodes only).

An event type is a plain class, a subclass of :class:`Event` registered by name with
:func:`register_event`. It declares its parameters in :attr:`Event.params` (checker, default,
unit, meaning: the same checkers as the scenario keys) and does its work in
:meth:`Event.fire`, through the public hooks of the world it is handed (the view
``actors.events.EventWorld``: ``world.uavs[j].kill(cause)``, ``world.uavs[j].drain_battery(f)``,
``world.impair(...)``, ``world.add_devices(...)``, ``world.join_uav(...)``, ...). This module
is a model: it imports neither SimPy nor the actors; the SimPy side (a process per event that
waits for its instants and calls :meth:`Event.fire`) is :mod:`actors.events`.
"""

from __future__ import annotations

import difflib
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

from uavbs_des.models.checks import REQUIRED, Param, SubkeyError, choice, integer, number, shown
from uavbs_des.models.keys import INSTANT_MAX_S, PERIOD_MIN_S
from uavbs_des.models.registry import Registry

#: Entry-point group through which installed packages can provide event types.
ENTRY_POINT_GROUP = "uavbs_des.models.event_types"
PHASES = ("all", "learn", "eval")


def _episodes(v: Any) -> list[int]:
    check = integer(0)
    try:
        return [check(v)] if not isinstance(v, list) else [check(x) for x in v]
    except ValueError:
        raise ValueError("an integer >= 0 or a list of them") from None


#: Timing keys shared by every event type.
TIMING: dict[str, Param] = {
    "at_s": Param(number(0, INSTANT_MAX_S), None, "s", "Instant since the episode's start at which it fires once."),
    # At most one firing per PERIOD_MIN_S on average: the event rate of a run stays bounded.
    "rate_per_s": Param(
        number(0, 1 / PERIOD_MIN_S, lo_open=True), None, "1/s", "Rate of a Poisson process of firings (not with at_s)."
    ),
    "from_s": Param(number(0, INSTANT_MAX_S), 0.0, "s", "With rate_per_s: first instant at which it may fire."),
    "until_s": Param(
        number(0, INSTANT_MAX_S, lo_open=True, inf_ok=True),
        math.inf,
        "s",
        "With rate_per_s: it fires only before this instant.",
    ),
    "episode": Param(_episodes, None, "", "Only in this episode (0-based) or list of episodes; every one if absent."),
    "phase": Param(choice(*PHASES), "all", "", "Only in learning or evaluation episodes (all, learn, eval)."),
}


@dataclass(frozen=True)
class Timing:
    """When an event fires (see the module docstring)."""

    at_s: float | None = None
    rate_per_s: float | None = None
    from_s: float = 0.0
    until_s: float = math.inf
    episode: tuple[int, ...] | None = None
    phase: str = "all"

    def applies(self, episode: int, phase: str) -> bool:
        """Whether the event takes part in ``episode`` of ``phase`` (``learn`` or ``eval``)."""
        return (self.episode is None or episode in self.episode) and self.phase in ("all", phase)


LogFn = Callable[[str, str], None]


class Event:
    """Base class of event types.

    Subclasses set :attr:`params` and implement :meth:`fire`; :func:`register_event` gives
    them their name. An instance holds its validated parameters as attributes (``self.uav``),
    its position in the scenario's list (:attr:`index`) and its :attr:`timing`.

    Attributes:
        name: The registered type name (set by :func:`register_event`).
        params: The parameters of the type.
        uav_slots: UAV slots the event needs in every episode (1 for ``uav_join``); the world
            allocates them at construction, not flying until the event makes them join.
        timed_only: True if the type cannot take ``rate_per_s``.
        index: Position in the scenario's ``[[events]]`` list (0-based).
        timing: When it fires.
        slots: Indices of the UAV slots allocated to it (empty unless ``uav_slots``).
    """

    name: ClassVar[str] = ""
    params: ClassVar[Mapping[str, Param]] = {}
    uav_slots: ClassVar[int] = 0
    timed_only: ClassVar[bool] = False

    def __init__(self, index: int, timing: Timing, values: Mapping[str, Any]) -> None:
        self.index = index
        self.timing = timing
        self.slots: range = range(0)
        for key, value in values.items():
            setattr(self, key, value)

    def check_scenario(self, scenario: Mapping[str, Any], n_slots: int) -> None:
        """Check the parameters against the rest of the scenario (dotted key -> value).

        Args:
            scenario: The scenario's values.
            n_slots: UAV slots of the scenario (``uavs.count`` plus the joins).

        Raises:
            SubkeyError: With the parameter's name as ``subkey`` (e.g. ``".uav"``).
        """

    def fire(self, world: Any, log: LogFn) -> None:
        """Do the event's work now.

        Args:
            world: The world as events see it (``actors.events.EventWorld``): ``now``,
                ``uavs``, ``flying()``, ``impair()``, ``add_devices()``, ``join_uav()``,
                ``rng`` (this firing's own stream), ``params`` (the typed scenario,
                :class:`uavbs_des.models.params.Params`), ``world`` (the World).
            log: ``log(target, effect)`` adds a row to ``events.csv``; call it once per
                thing affected (a firing that logs nothing gets one row with empty fields).
        """
        raise NotImplementedError

    def describe(self) -> str:
        """A short name of this event for logs and plots, e.g. ``uav_failure #0``."""
        return f"{self.name} #{self.index}"


def _no_timing_params(name: str, cls: type[Event], old: type[Event] | None) -> None:
    bad = set(cls.params) & (set(TIMING) | {"type"})
    if bad:
        raise ValueError(f"event type {name!r}: parameters {sorted(bad)} clash with the timing keys")


class OldName(FutureWarning):
    """A scenario names an event type by its old name (:data:`OLD_NAMES`): accepted, with a note
    (the command line prints it as one line, ``note: ...``)."""


#: Old names of event types, still accepted: old -> current.
OLD_NAMES = {"channel_settings": "broadcast_settings"}

#: Event types by name.
REGISTRY: Registry[type[Event]] = Registry("event type", Event, ENTRY_POINT_GROUP, _no_timing_params)
#: Class decorator registering an event type under a name (:meth:`Registry.register`).
register_event = REGISTRY.register
#: Remove an event type (for tests and notebooks).
unregister_event = REGISTRY.unregister
_lookup = REGISTRY.lookup


# --- validation ---------------------------------------------------------------------------


def _check_param(where: str, key: str, spec: Param, value: Any) -> Any:
    try:
        return spec.check(value)
    except ValueError as e:
        raise SubkeyError(f"{where}.{key}", f"must be {e}, got {shown(value)}") from None


def normalise_event(index: int, table: Any) -> dict[str, Any]:
    """Validate one ``[[events]]`` table; returns it with defaults filled in.

    Raises:
        SubkeyError: With a subkey such as ``[1].uav``.
    """
    where = f"[{index}]"
    if not isinstance(table, dict):
        raise SubkeyError(where, f"must be a table with a type, got {table!r}")
    if "type" not in table:
        raise SubkeyError(f"{where}.type", f"missing; one of {', '.join(sorted(REGISTRY))}")
    name = table["type"]
    if isinstance(name, str) and name in OLD_NAMES and _lookup(name) is None:
        name = OLD_NAMES[name]
        warnings.warn(
            OldName(f"events{where}.type: {table['type']!r} is now {name!r}; the old name will go"), stacklevel=2
        )
    cls = _lookup(name) if isinstance(name, str) else None
    if cls is None:
        near = difflib.get_close_matches(str(name), REGISTRY, n=1)
        hint = f" (did you mean {near[0]}?)" if near else ""
        raise SubkeyError(f"{where}.type", f"unknown event type {name!r}{hint}; known: {', '.join(sorted(REGISTRY))}")
    allowed = {**TIMING, **cls.params}
    for key in table:
        if key != "type" and key not in allowed:
            near = difflib.get_close_matches(key, allowed, n=1)
            hint = f" (did you mean {near[0]}?)" if near else ""
            raise SubkeyError(f"{where}.{key}", f"unknown parameter of {name}{hint}")
    out: dict[str, Any] = {"type": name}
    for key, spec in allowed.items():
        if key in table:
            out[key] = _check_param(where, key, spec, table[key])
        elif spec.default is REQUIRED:
            raise SubkeyError(f"{where}.{key}", f"missing: {name} needs {key}")
        elif spec.default is not None:
            out[key] = spec.default
    timed, rated = "at_s" in out, "rate_per_s" in out
    if timed == rated:
        raise SubkeyError(f"{where}.at_s", "give exactly one of at_s (an instant) and rate_per_s (a rate)")
    if rated and cls.timed_only:
        raise SubkeyError(f"{where}.rate_per_s", f"{name} fires at an instant only: use at_s")
    if timed and ("from_s" in table or "until_s" in table):
        raise SubkeyError(f"{where}.from_s" if "from_s" in table else f"{where}.until_s", "needs rate_per_s")
    if rated and out["from_s"] >= out["until_s"]:
        raise SubkeyError(f"{where}.from_s", "must be below until_s")
    if timed:  # the window of a rate means nothing here
        del out["from_s"], out["until_s"]
    return out


def check_events(value: Any) -> list[dict[str, Any]]:
    """Checker of the ``events`` scenario key: a list of event tables, normalised."""
    if not isinstance(value, list):
        raise ValueError("a list of [[events]] tables")
    return [normalise_event(k, t) for k, t in enumerate(value)]


def _values(scenario: Any) -> Mapping[str, Any]:
    """Dotted key -> value of a :class:`uavbs_des.models.config.Scenario` or of a plain mapping."""
    return scenario if isinstance(scenario, Mapping) else scenario.values


def build_events(scenario: Any) -> list[Event]:
    """The event objects of a scenario, with their UAV slots assigned.

    Args:
        scenario: A :class:`uavbs_des.models.config.Scenario`, or its values (dotted key -> value).

    Slots ``uavs.count``, ``uavs.count + 1``, ... go to the events that need them, in order.
    """
    scenario = _values(scenario)
    return make_events(scenario.get("events", []), scenario["uavs.count"])


def make_events(tables: Sequence[Mapping[str, Any]], first_slot: int) -> list[Event]:
    """Fresh event objects of normalised ``[[events]]`` tables (see :func:`build_events`).

    Args:
        tables: The tables, as the ``events`` checker returns them.
        first_slot: Index of the first slot of a ``uav_join`` (``uavs.count``).
    """
    out: list[Event] = []
    first = first_slot
    for k, table in enumerate(tables):
        cls = _lookup(table["type"])
        if cls is None:  # a type that was unregistered after the scenario was validated
            raise SubkeyError(f"[{k}].type", f"unknown event type {table['type']!r}")
        timing = Timing(**{key: table[key] for key in TIMING if key in table})
        if timing.episode is not None:
            timing = Timing(**{**timing.__dict__, "episode": tuple(timing.episode)})
        values = {key: table.get(key) for key in cls.params}
        ev = cls(k, timing, values)
        ev.slots = range(first, first + cls.uav_slots)
        first += cls.uav_slots
        out.append(ev)
    return out


def uav_slots(scenario: Any) -> int:
    """UAV slots of a scenario (or of its values): ``uavs.count`` plus one per ``uav_join``.

    Every per-UAV array of an episode (positions, policies, channel counters, result rows) has
    this size; the slots of the joins are not flying until their event makes them join.
    """
    scenario = _values(scenario)
    extra = 0
    for table in scenario.get("events", []):
        cls = _lookup(table["type"])
        extra += cls.uav_slots if cls is not None else 0
    return scenario["uavs.count"] + extra


def cross_check(scenario: Mapping[str, Any]) -> None:
    """Check every event against the rest of the scenario.

    Raises:
        SubkeyError: With a subkey such as ``[0].uav``.
    """
    n = uav_slots(scenario)
    for ev in build_events(scenario):
        try:
            ev.check_scenario(scenario, n)
        except SubkeyError as e:
            raise SubkeyError(f"[{ev.index}]{e.subkey}", e.message) from None
