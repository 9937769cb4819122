"""Every scenario key declared once: on a field of the typed, frozen parameters.

A scenario key is a field of one of the frozen dataclasses that the actors receive
(:mod:`uavbs_des.models.params`, and the models' own :class:`~uavbs_des.models.energy.RotorcraftParams`
and :class:`~uavbs_des.models.sensing.SensingParams`), declared with :func:`key`::

    @dataclass(frozen=True)
    class UAVParams:
        count: int = key(integer(1, 10_000), 4, "", "Number of UAV-BSs (up to 10,000).", PAPER_V)

The field gives the key's name (section + field: ``uavs.count``) and its type (the annotation,
for type checkers); the :func:`key` call gives everything else in one place, kept in the
field's metadata as a :class:`~uavbs_des.models.checks.Param`: the checker with its bounds,
the default, the unit, the meaning and the source of the default. The scenario schema
(``config.SCHEMA``: validation, defaults, the README's key table) is derived from those
fields by :func:`declared_keys`; nothing else declares a key.

A key that an extension declares (a built-in mobility model's ``devices.leg_s``) is declared
there and only referred to by its field, with :func:`shared`.
"""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Callable
from typing import Any

from uavbs_des.models.checks import Param, integer, number

#: Name of the field metadata entry that holds a key's declaration.
METADATA = "key"

# Sources of the defaults, as the docs cite them.
#: Omoniwa, Galkin & Dusparic, the paper this simulator reproduces: its system model (Sec. III),
#: DQLSI (Sec. IV) and its evaluation settings (Sec. V).
PAPER_III, PAPER_IV, PAPER_V = "paper, Sec. III", "paper, Sec. IV", "paper, Sec. V"
ZENG = "Zeng 2019"  #: Zeng, Xu & Zhang, "Energy minimization for wireless communication with rotary-wing UAV"
AUTHORS = "authors' code"  #: the paper's authors' MATLAB code, github.com/tunjiomoniwa/DMARL
OURS = "ours"  #: our choice where the paper and the authors' code are silent
#: Al-Hourani, Kandeepan & Lardner, "Optimal LAP altitude for maximum coverage", IEEE WCL 2014
#: (the air-to-ground channel, :mod:`uavbs_des.models.air_to_ground`)
AL_HOURANI = "Al-Hourani 2014"

# Limits shared by several keys. Every numeric key is bounded: the bounds are physical and
# generous, every shipped scenario and documented use lies well inside them, and every value
# inside keeps the arithmetic finite and the event rate of a run bounded.
#: Largest side of the area (m): 100 km (the 1,000-UAV benchmark's 1M devices need 50 km).
AREA_MAX_M = 1e5
#: Largest altitude, step or spread (m).
LENGTH_MAX_M = 1e4
#: Shortest period of anything that recurs (decisions, samples, device legs, scans) (s): it
#: bounds the event rate of a run.
PERIOD_MIN_S = 0.01
#: Longest period, delay or pause (s): about 11.6 days, finite so that time stays a number.
TIME_MAX_S = 1e6
#: Latest instant of an event (s): about 32 years; later than any episode, finite.
INSTANT_MAX_S = 1e9
#: Longest distance of a range (m), when not inf (no limit).
RANGE_MAX_M = 1e7
#: Most devices of one kind, and the largest device cap of a UAV.
DEVICES_MAX = 10_000_000
#: Most episodes or decisions per episode.
STEPS_MAX = 10_000_000
#: Largest message or control-message size (bit): a megabit.
BITS_MAX = 1_000_000
#: Largest seed: seeds are written as signed 64-bit integers (sweep results).
SEED_MAX = 2**63 - 1

# Checkers shared by several sections' keys.
#: A length above 0 (m).
POSITIVE_LENGTH = number(0, LENGTH_MAX_M, lo_open=True)
#: A probability.
PROBABILITY = number(0, 1)
#: A delay (s).
DELAY = number(0, TIME_MAX_S)
#: A period (s).
PERIOD = number(PERIOD_MIN_S, TIME_MAX_S)
#: A size in bits.
BITS = integer(0, BITS_MAX)


def frozen(value: Any) -> Any:
    """A TOML value made immutable for a frozen field: lists become tuples, recursively."""
    return tuple(frozen(v) for v in value) if isinstance(value, list) else value


def key(check: Callable[[Any], Any], default: Any, unit: str = "", doc: str = "", source: str = OURS) -> Any:
    """Declare a scenario key as a dataclass field (use it as the field's default).

    Args:
        check: Checker with the key's type and bounds (:mod:`uavbs_des.models.checks`:
            ``integer(1, 10_000)``, ``number(0, 1e5, lo_open=True)``, ``choice(...)``, ...):
            it returns the normalised value or raises ``ValueError(allowed)``.
        default: The value when a scenario does not set the key, as TOML gives it (a list
            for a list; the field's own default is its frozen copy, a tuple).
        unit: Unit (m, s, W, dB, ...), for the key table.
        doc: Meaning, one sentence, for the key table.
        source: Where the default comes from: :data:`PAPER_V` (the paper, with its section), :data:`ZENG`,
            :data:`AUTHORS` or :data:`OURS`.

    Returns:
        A ``dataclasses.field`` whose metadata holds the declaration.
    """
    return shared(Param(check, default, unit, doc, source))


def shared(param: Param) -> Any:
    """A field for a key declared elsewhere, as a :class:`Param` (a built-in mobility model's)."""
    return dataclasses.field(default=frozen(param.default), metadata={METADATA: param})


def declaration(f: dataclasses.Field) -> Param | None:
    """The key declared by a dataclass field, or None for a field that is not a key
    (derived from other keys or built from them, e.g. ``broadcast.carries_position``)."""
    return f.metadata.get(METADATA)


def key_fields(cls: type) -> list[dataclasses.Field]:
    """The fields of a dataclass that declare keys, in declaration order."""
    return [f for f in dataclasses.fields(cls) if declaration(f) is not None]


def sections(root: type) -> dict[str, type]:
    """The fields of ``root`` that are sections (a dataclass declaring keys), by name."""
    hints = typing.get_type_hints(root)
    return {
        f.name: hints[f.name]
        for f in dataclasses.fields(root)
        if dataclasses.is_dataclass(hints[f.name]) and key_fields(hints[f.name])
    }


def declared_keys(root: type) -> dict[str, Param]:
    """Every key declared under ``root``, in field order: dotted name -> declaration.

    A field of ``root`` declared with :func:`key` is a top-level key (``seed``); a field whose
    type is a dataclass with key fields is a section, whose key fields are ``section.field``.
    """
    secs = sections(root)
    out: dict[str, Param] = {}
    for f in dataclasses.fields(root):
        if (p := declaration(f)) is not None:
            out[f.name] = p
        elif f.name in secs:
            out.update({f"{f.name}.{g.name}": declaration(g) for g in key_fields(secs[f.name])})  # type: ignore[misc]
    return out
