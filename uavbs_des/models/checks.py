"""Value checkers for scenario keys and event parameters.

Each checker takes a raw value (as read from TOML) and returns it normalised, or raises
``ValueError`` whose message says what is allowed (``"a number >= 0"``). :mod:`config` and
:mod:`event_types` both build on these, so neither imports the other to share them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any


class SubkeyError(ValueError):
    """A checker's error about one part of a structured value (``[1].uav`` of ``events``)."""

    def __init__(self, subkey: str, message: str) -> None:
        self.subkey, self.message = subkey, message
        super().__init__(f"{subkey}: {message}")


class _Required:
    def __repr__(self) -> str:
        return "required"


#: Default of a parameter that must be given.
REQUIRED: Any = _Required()


@dataclass(frozen=True)
class Param:
    """One declared parameter of an extension (an event type, a mobility model).

    Attributes:
        check: Checker returning the normalised value or raising ``ValueError(allowed)`` (the
            checkers below: ``integer(0)``, ``number(0, 1)``, ...).
        default: Its value when absent; :data:`REQUIRED` if it must be given; None if it is
            optional without a value (the extension then decides, e.g. a random UAV).
        unit: Unit, for the docs.
        doc: Meaning, for the docs.
    """

    check: Callable[[Any], Any]
    default: Any = REQUIRED
    unit: str = ""
    doc: str = ""


# --- value checkers: each returns the normalised value or raises ValueError(allowed) ---------


def _num(kind: type, lo: float | None, hi: float | None, lo_open: bool, hi_open: bool):
    def describe() -> str:
        name = "an integer" if kind is int else "a number"
        parts = []
        if lo is not None:
            parts.append(f"{'>' if lo_open else '>='} {lo:g}")
        if hi is not None:
            parts.append(f"{'<' if hi_open else '<='} {hi:g}")
        return f"{name} {' and '.join(parts)}".strip()

    def check(v: Any) -> Any:
        ok_type = isinstance(v, int) if kind is int else isinstance(v, (int, float))
        if isinstance(v, bool) or not ok_type:
            raise ValueError(describe())
        if kind is float:
            v = float(v)
            if math.isnan(v):
                raise ValueError(describe())
        if lo is not None and (v <= lo if lo_open else v < lo):
            raise ValueError(describe())
        if hi is not None and (v >= hi if hi_open else v > hi):
            raise ValueError(describe())
        return v

    check.describe = describe  # type: ignore[attr-defined]
    return check


def integer(lo: int | None = None, hi: int | None = None):
    return _num(int, lo, hi, False, False)


def number(lo: float | None = None, hi: float | None = None, lo_open=False, hi_open=False):
    return _num(float, lo, hi, lo_open, hi_open)


def choice(*allowed: str):
    def check(v: Any) -> str:
        if not isinstance(v, str) or v not in allowed:
            raise ValueError(f"one of {', '.join(repr(a) for a in allowed)}")
        return v

    return check


def text(v: Any) -> str:
    if not isinstance(v, str):
        raise ValueError("a string")
    return v


def identifier(v: Any) -> str:
    """A name such as a registered method's: a Python identifier (letters, digits, _)."""
    if not isinstance(v, str) or not v.isidentifier():
        raise ValueError("a name (letters, digits and _, not starting with a digit)")
    return v


def boolean(v: Any) -> bool:
    if not isinstance(v, bool):
        raise ValueError("true or false")
    return v


def numbers(length: int | None = None, lo: float | None = None, increasing: bool = False):
    item = number(lo)

    def check(v: Any) -> list[float]:
        what = f"a list of {length if length else 'any number of'} numbers" + (f" >= {lo:g}" if lo is not None else "")
        if increasing:
            what += ", increasing"
        if not isinstance(v, list) or (length is not None and len(v) != length):
            raise ValueError(what)
        try:
            out = [item(x) for x in v]
        except ValueError:
            raise ValueError(what) from None
        if increasing and any(b <= a for a, b in zip(out, out[1:], strict=False)):
            raise ValueError(what)
        return out

    return check


def points3(v: Any) -> list[list[float]]:
    what = "a list of [x_m, y_m, h_m] triples of numbers"
    if not isinstance(v, list):
        raise ValueError(what)
    try:
        return [numbers(3)(p) for p in v]
    except ValueError:
        raise ValueError(what) from None
