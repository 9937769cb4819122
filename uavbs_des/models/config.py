"""Scenario schema, loading, ``--set`` overrides and validation.

A scenario is a TOML file whose tables mirror the dotted keys of :data:`SCHEMA`
(``[uavs] count = 4`` is ``uavs.count``). Every key has a default, so a file states only what
it changes; every value is checked for type and range, and every error names the file and key
in one line (:class:`ScenarioError`).
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

from uavbs_des.models import gauss_markov as _gauss_markov  # noqa: F401  (registers a shipped model: mobility.SHIPPED)
from uavbs_des.models import mobility
from uavbs_des.models.checks import (  # the checkers, also for extensions that import them from here
    REQUIRED,
    Param,
    SubkeyError,
    boolean,
    choice,
    identifier,
    integer,
    number,
    numbers,
    points3,
    shown,
    text,
)
from uavbs_des.models.constants import POSITION_BITS
from uavbs_des.models.event_types import cross_check, uav_slots
from uavbs_des.models.generated import replace_block
from uavbs_des.models.keys import declared_keys
from uavbs_des.models.mac import MACS, mac_class
from uavbs_des.models.messaging import MESSAGING_POLICIES
from uavbs_des.models.params import LOSS_MODELS, Params
from uavbs_des.models.reception import SINR_PARAMS

#: The built-in mobility models; others register themselves (uavbs_des.models.mobility)
MOBILITY_MODELS = mobility.BUILT_INS
__all__ = [
    "LOSS_MODELS",
    "MOBILITY_MODELS",
    "SCHEMA",
    "Key",
    "Scenario",
    "ScenarioError",
    "boolean",
    "choice",
    "identifier",
    "integer",
    "number",
    "numbers",
    "points3",
    "text",
]


class ScenarioError(ValueError):
    """A scenario that cannot be used; ``str()`` is the one-line message for the user."""

    def __init__(self, source: str, key: str | None, message: str) -> None:
        self.source, self.key, self.message = source, key, message
        super().__init__(source, key, message)  # its args rebuild it (pickle, SimPy's re-raise)

    def __str__(self) -> str:
        return f"{self.source}: {self.key}: {self.message}" if self.key else f"{self.source}: {self.message}"


#: One scenario key's declaration: its checker (type and bounds), default, unit, meaning and
#: source (:class:`uavbs_des.models.checks.Param`).
Key = Param

#: Every scenario key, in the order of the files written (``summary.json``'s config): derived
#: from the fields of :class:`~uavbs_des.models.params.Params` and its sections, where each key
#: is declared once (:func:`uavbs_des.models.keys.key`). The built-in mobility models' keys
#: are among them; a registered model's own keys join a scenario that uses it.
SCHEMA: dict[str, Key] = declared_keys(Params)

#: Most UAVs of a scenario: ``uavs.count`` plus one per ``uav_join`` event.
MAX_UAVS = 10_000
#: Most cells of the raster of the area estimate (metrics.area_cell_m): 10^7 cell centres.
RASTER_CELLS_MAX = 10_000_000
#: Most state boxes per side (learning.cell_m): a state's indices are packed as 16-bit words.
STATE_BOXES_MAX = 65_535


_BUILT_IN_MODEL_KEYS = frozenset(mobility.scenario_keys(MOBILITY_MODELS))
#: Keys of SINR reception (declared in uavbs_des.models.reception), refused with broadcast.reception = "disc".
SINR_KEYS = tuple(SINR_PARAMS)


def mac_keys() -> tuple[str, ...]:
    """Every scenario key owned by a MAC (declared in its class's ``params``: np_csma's backoff),
    in the registry's order: another MAC refuses it off its default (the standards' MACs use
    their constants)."""
    return tuple(k for cls in MACS.values() for k in cls.params if k in SCHEMA)


def shared_keys() -> tuple[str, ...]:
    """Keys of the shared medium, refused (away from their defaults) by the other link models."""
    return ("broadcast.header_bits", "broadcast.mac", *mac_keys(), "broadcast.reception", *SINR_KEYS)


def messaging_keys() -> set[str]:
    """Every scenario key owned by a messaging policy (the others refuse it off its default)."""
    return {k for cls in MESSAGING_POLICIES.values() for k in cls.keys if k in SCHEMA}


def schema_markdown() -> str:
    """The table of every scenario key (README.md holds a copy; a test keeps them equal)."""
    lines = ["| key | default | range | unit | meaning | source |", "|---|---|---|---|---|---|"]
    for key, spec in SCHEMA.items():
        d = spec.default
        default = f"{d:.6g}" if isinstance(d, float) else ("[]" if d == [] else repr(d).replace("'", '"'))
        lines.append(f"| `{key}` | {default} | {spec.range} | {spec.unit} | {spec.doc} | {spec.source} |")
    # The shipped models registered like plugins: their keys exist only where a model is used.
    for name in mobility.SHIPPED:
        for key, p in mobility.scenario_keys([name]).items():
            if key not in SCHEMA:
                doc = f"{p.doc} (only with mobility {name})"
                lines.append(f"| `{key}` | {p.default:.6g} | {p.range} | {p.unit} | {doc} | {p.source} |")
    return "\n".join(lines) + "\n"


def with_key_table(readme: str) -> str:
    """``readme`` (the text of README.md) with its key table replaced by :func:`schema_markdown`:
    ``python -m uavbs_des.models.config README.md`` rewrites it after a key changed."""
    return replace_block(readme, "keys", schema_markdown())


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: every key of :data:`SCHEMA` with its value.

    Attributes:
        values: Dotted key -> value.
        source: Where it came from (file path or ``<dict>``), for error messages.
        params: The same values as typed, frozen :class:`uavbs_des.models.params.Params`.
    """

    values: Mapping[str, Any]
    source: str = "<scenario>"
    overrides: tuple[str, ...] = field(default=())

    def __getitem__(self, key: str) -> Any:
        return self.values[key]

    @cached_property
    def params(self) -> Params:
        """The typed, frozen parameters (:mod:`uavbs_des.models.params`), built once: what the
        actors and policies receive instead of the dotted keys."""
        return Params.from_values(self.values, self.source)

    def with_overrides(self, overrides: Mapping[str, Any], source: str = "--set") -> Scenario:
        """A new validated scenario with some dotted keys replaced (values already typed)."""
        vals = dict(self.values)
        for key, value in overrides.items():
            vals[key] = _check_key(source, key, value)
        done = tuple(f"{k}={v!r}" for k, v in overrides.items())
        return _cross_check(Scenario(vals, self.source, self.overrides + done))

    def nested(self) -> dict[str, Any]:
        """The values as nested tables (for JSON and TOML output)."""
        out: dict[str, Any] = {}
        for key, value in self.values.items():
            *tables, leaf = key.split(".")
            node = out
            for t in tables:
                node = node.setdefault(t, {})
            node[leaf] = value
        return out


def flatten_tables(table: Mapping[str, Any], prefix: str = "") -> Iterable[tuple[str, Any]]:
    """(dotted key, value) of nested TOML tables; a table the schema knows as a key stays whole."""
    for k, v in table.items():
        dotted = f"{prefix}{k}"
        # A table is a section unless the schema knows the dotted key itself.
        if isinstance(v, dict) and dotted not in SCHEMA:
            if not v and not _is_section(dotted):  # an empty table the schema has no keys under: [a]
                yield dotted, v
            yield from flatten_tables(v, dotted + ".")
        else:
            yield dotted, v


def _is_section(dotted: str) -> bool:
    """Whether some scenario key lies under the table ``dotted`` (a model's keys are under
    ``devices``, a section of the schema)."""
    head = dotted + "."
    return any(k.startswith(head) for k in SCHEMA)


def _check_key(source: str, key: str, value: Any) -> Any:
    spec = SCHEMA.get(key) or mobility.key_spec(key)
    if spec is None:
        near = difflib.get_close_matches(key, SCHEMA, n=1)
        hint = f" (did you mean {near[0]}?)" if near else ""
        raise ScenarioError(source, key, f"unknown key{hint}")
    try:
        return spec.check(value)
    except SubkeyError as e:
        raise ScenarioError(source, key + e.subkey, e.message) from None
    except ValueError as e:
        raise ScenarioError(source, key, f"must be {e}, got {shown(value)}") from None


def _model_keys(s: Scenario) -> Scenario:
    """``s`` with the defaults of the keys of the mobility models it uses that it lacks."""
    v = s.values
    used = mobility.mobility_names(v)
    for name in used:  # a model's parameter must not be one of the other keys, e.g. devices.static
        clash = sorted(mobility.scenario_keys([name]).keys() & (SCHEMA.keys() - _BUILT_IN_MODEL_KEYS))
        if clash:
            raise ScenarioError(s.source, "devices.mobility", f"model {name!r} declares {clash[0]}, another key")
    mine = mobility.scenario_keys(used)
    for key in v:  # a model's key in a scenario that does not use the model
        if key not in SCHEMA and key not in mine and mobility.key_spec(key) is not None:
            owners = [n for n in mobility.REGISTRY if key in mobility.scenario_keys([n])]
            names = " or ".join(f'"{o}"' for o in owners)
            raise ScenarioError(
                s.source, key, f"applies to devices.mobility = {names} only (or a device_surge event of that mobility)"
            )
    missing = {k: p for k, p in mine.items() if k not in v}
    for key, p in missing.items():
        if p.default is REQUIRED:
            raise ScenarioError(s.source, key, "missing: the mobility model needs it")
    if not missing:
        return s
    return Scenario({**v, **{k: p.default for k, p in missing.items()}}, s.source, s.overrides)


def _cross_check(s: Scenario) -> Scenario:
    s = _model_keys(s)
    v, src = s.values, s.source
    if v["uavs.altitude_min_m"] > v["uavs.altitude_max_m"]:
        raise ScenarioError(src, "uavs.altitude_min_m", "must not exceed uavs.altitude_max_m")
    if v["devices.speed_min_mps"] > v["devices.speed_max_mps"]:
        raise ScenarioError(src, "devices.speed_min_mps", "must not exceed devices.speed_max_mps")
    longest = max(v["uavs.step_m"], v["uavs.vertical_step_m"])
    if longest / v["uavs.speed_mps"] > v["uavs.decision_period_s"] * (1 + 1e-12):
        raise ScenarioError(
            src,
            "uavs.speed_mps",
            "too slow: a move (step / speed) must fit in uavs.decision_period_s",
        )
    if v["devices.static"] + v["devices.mobile"] == 0:
        raise ScenarioError(src, "devices.static", "there must be at least one device")
    if v["devices.placement"] == "quadrants" and sum(v["devices.quadrant_weights"]) <= 0:
        raise ScenarioError(src, "devices.quadrant_weights", "must not all be 0")
    w, h = v["area.width_m"], v["area.height_m"]
    lo, hi = v["uavs.altitude_min_m"], v["uavs.altitude_max_m"]
    for i, (x, y, z) in enumerate(v["uavs.start_positions_m"]):
        if not (0 <= x <= w and 0 <= y <= h and lo <= z <= hi):
            raise ScenarioError(
                src,
                "uavs.start_positions_m",
                f"position {i} {[x, y, z]} lies outside the area or altitude band",
            )
    cells = math.ceil(w / v["metrics.area_cell_m"]) * math.ceil(h / v["metrics.area_cell_m"])
    if cells > RASTER_CELLS_MAX:
        raise ScenarioError(
            src,
            "metrics.area_cell_m",
            f"too small for the area: {cells:,} raster cells (area / cell^2), at most {RASTER_CELLS_MAX:,}",
        )
    boxes = math.ceil(max(w, h) / v["learning.cell_m"])
    if boxes > STATE_BOXES_MAX:
        raise ScenarioError(
            src,
            "learning.cell_m",
            f"too small for the area: {boxes:,} state boxes per side, at most {STATE_BOXES_MAX:,}",
        )
    link = v["broadcast.link_model"]
    if link in ("queue", "shared") and v["broadcast.link_rate_bps"] == math.inf:
        raise ScenarioError(src, "broadcast.link_model", f'"{link}" needs a finite broadcast.link_rate_bps')
    if link != "shared":
        for key in shared_keys():
            if v[key] != SCHEMA[key].default:
                raise ScenarioError(src, key, 'applies to broadcast.link_model = "shared" only')
    else:
        own = mac_class(v["broadcast.mac"]).params
        for key in mac_keys():
            if key not in own and v[key] != SCHEMA[key].default:
                owners = " or ".join(f'"{n}"' for n, cls in MACS.items() if key in cls.params)
                raise ScenarioError(src, key, f"applies to broadcast.mac = {owners} only")
    if link == "shared" and v["broadcast.reception"] != "sinr":
        for key in SINR_KEYS:
            if v[key] != SCHEMA[key].default:
                raise ScenarioError(src, key, 'applies to broadcast.reception = "sinr" only')
    policy = MESSAGING_POLICIES[v["broadcast.policy"]]
    for key in sorted(messaging_keys() - set(policy.keys)):
        if v[key] != SCHEMA[key].default:
            owners = [n for n, c in MESSAGING_POLICIES.items() if key in c.keys]
            names = " or ".join(f'"{o}"' for o in owners)
            raise ScenarioError(src, key, f"applies to broadcast.policy = {names} only")
    if policy.name == "quantised" and v["broadcast.message_bits"] != SCHEMA["broadcast.message_bits"].default:
        raise ScenarioError(
            src, "broadcast.message_bits", 'does not apply to broadcast.policy = "quantised": E is broadcast.score_bits'
        )
    if v["sensing.neighbours"] == "messages":
        for key in ("sensing.range_m", "sensing.noise_m"):
            if v[key] != SCHEMA[key].default:
                raise ScenarioError(src, key, 'applies to sensing.neighbours = "sensor" only')
    _check_downlink(src, v)
    slots = uav_slots(v)
    if slots > MAX_UAVS:  # before the events are built: 20,000 joins must not reach the actors
        raise ScenarioError(
            src,
            "events",
            f"uavs.count {v['uavs.count']} and {slots - v['uavs.count']} uav_join events make {slots} UAVs; "
            f"at most {MAX_UAVS:,} are allowed",
        )
    n_start = len(v["uavs.start_positions_m"])
    if n_start > v["uavs.count"]:
        raise ScenarioError(
            src,
            "uavs.start_positions_m",
            f"gives {n_start} positions for {v['uavs.count']} UAVs (uavs.count): give one per UAV at most "
            "(fewer: the others start on the launch line; [] for all)",
        )
    if v.get("events"):
        try:
            cross_check(v)
        except SubkeyError as e:
            raise ScenarioError(src, "events" + e.subkey, e.message) from None
    s.params  # noqa: B018 - built once, at validation: the actors' typed view of the scenario
    if link == "shared":
        _check_frame_size(s)
    return s


def _check_frame_size(s: Scenario) -> None:
    """Every frame on the shared medium, at the start and after each ``broadcast_settings``
    event that changes E, fits the PSDU its MAC's PHY carries (:attr:`MAC.max_psdu_bits`)."""
    v, bc = s.values, s.params.broadcast
    mac = mac_class(v["broadcast.mac"])
    if mac.max_psdu_bits is None:
        return
    position = POSITION_BITS if bc.carries_position else 0  # what copy_bits adds to E
    frames = [("broadcast.message_bits", bc.copy_bits)]
    for i, ev in enumerate(v.get("events") or []):
        if ev.get("type") == "broadcast_settings" and ev.get("message_bits") is not None:
            frames.append((f"events[{i}].message_bits", ev["message_bits"] + position))
    for key, payload in frames:
        psdu = payload + bc.header_bits
        if psdu > mac.max_psdu_bits:
            raise ScenarioError(
                s.source,
                key,
                f"a frame of {psdu} bits (E {payload} + broadcast.header_bits {bc.header_bits}) exceeds the "
                f'{mac.max_psdu_bits // 8}-octet PSDU of broadcast.mac = "{mac.name}" ({mac.max_psdu_bits} bits)',
            )


#: The channel.* keys of the al_hourani model, and those it replaces.
A2G_KEYS = ("channel.environment", "channel.los", "channel.carrier_hz")
FREE_SPACE_KEYS = ("channel.attenuation_db", "channel.path_loss_exponent")


def _check_downlink(src: str, v: Mapping[str, Any]) -> None:
    """The channel.* keys of the air-to-ground model, the channels and the powers, together."""
    model = v["channel.model"]
    for key in A2G_KEYS if model == "free_space" else FREE_SPACE_KEYS:
        if v[key] != SCHEMA[key].default:
            raise ScenarioError(
                src,
                key,
                'applies to channel.model = "al_hourani" only'
                if model == "free_space"
                else 'does not apply to channel.model = "al_hourani" (free space at channel.carrier_hz, exponent 2)',
            )
    k = v["channel.channels"]
    assignment = v["channel.assignment"]
    if k == 1 and assignment != SCHEMA["channel.assignment"].default:
        raise ScenarioError(src, "channel.assignment", "applies to channel.channels > 1 only")
    if isinstance(assignment, list) and max(assignment) >= k:
        raise ScenarioError(
            src, "channel.assignment", f"channel {max(assignment)} does not exist: channels are 0..{k - 1}"
        )
    if v["channel.interference"] == "bounded" and (model != "free_space" or k > 1 or v["channel.tx_powers_w"]):
        raise ScenarioError(
            src,
            "channel.interference",
            '"bounded" needs channel.model = "free_space", channel.channels = 1 and one transmit power '
            '(use "auto" or "exact")',
        )


def defaults() -> Scenario:
    """The scenario of all defaults."""
    return Scenario({k: spec.default for k, spec in SCHEMA.items()}, "<defaults>")


def from_mapping(table: Mapping[str, Any], source: str = "<dict>") -> Scenario:
    """Validate nested tables (as parsed from TOML) over the defaults."""
    vals = {k: spec.default for k, spec in SCHEMA.items()}
    try:
        for key, value in flatten_tables(table):
            vals[key] = _check_key(source, key, value)
    except RecursionError:
        raise ScenarioError(source, None, "tables nested too deeply") from None
    return _cross_check(Scenario(vals, source))


#: Largest scenario or sweep file read (bytes): 20,000 event tables take about 2 MiB.
MAX_FILE_BYTES = 32 * 2**20


def read_toml(path: str | Path, max_bytes: int = MAX_FILE_BYTES, what: str = "a scenario file") -> dict[str, Any]:
    """The tables of a TOML file of at most ``max_bytes`` (``what`` names it in the message).

    Raises:
        ScenarioError: The file does not exist, cannot be read or is not valid TOML.
    """
    src = str(path)
    try:
        with open(path, "rb") as f:
            data = f.read(max_bytes + 1)  # /dev/zero or a huge file: stop at the limit
        if len(data) > max_bytes:
            raise ScenarioError(src, None, f"larger than {max_bytes / 2**20:g} MiB: too large for {what}")
        return tomllib.loads(data.decode("utf-8"))
    except FileNotFoundError:
        raise ScenarioError(src, None, "no such file") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ScenarioError(src, None, f"not valid TOML: {e}") from None
    except RecursionError:
        raise ScenarioError(src, None, "nested too deeply to read") from None
    except OSError as e:
        raise ScenarioError(src, None, f"cannot read: {e.strerror}") from None


def load_scenario(path: str | Path, overrides: Iterable[str] = ()) -> Scenario:
    """Read, override and validate a scenario file.

    Args:
        path: TOML file.
        overrides: ``KEY=VALUE`` strings as given to ``--set``; VALUE is read as TOML
            (``3``, ``0.5``, ``true``, ``[1, 2]``, ``"text"``), a bare word as a string.

    Raises:
        ScenarioError: The file does not exist or parse, or a key or value is not allowed.
    """
    src = str(path)
    scenario = from_mapping(read_toml(path), src)
    parsed = parse_overrides(overrides)
    return scenario.with_overrides(parsed) if parsed else scenario


def parse_overrides(items: Iterable[str]) -> dict[str, Any]:
    """Turn ``KEY=VALUE`` strings into a dict of typed values (not yet validated)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        key, raw = key.strip(), raw.strip()
        if not sep or not key or not raw:
            raise ScenarioError("--set", None, f"{item!r}: expected KEY=VALUE, e.g. uavs.count=4")
        if any(c in item for c in "\n\r\x00"):  # TOML would read a second line as another key
            raise ScenarioError("--set", None, f"{item!r}: a value on one line, without line breaks")
        out[key] = parse_value(raw)
    return out


def parse_value(raw: str) -> Any:
    """A ``--set`` value: TOML if it parses as TOML, else the bare string."""
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw
    except RecursionError:
        raise ScenarioError("--set", None, f"{raw[:20]!r}...: nested too deeply") from None


if __name__ == "__main__":  # python -m uavbs_des.models.config README.md
    import sys

    for name in sys.argv[1:]:
        path = Path(name)
        path.write_text(with_key_table(path.read_text()))
