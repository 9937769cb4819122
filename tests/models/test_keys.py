"""Every scenario key is declared once (a field of the typed parameters) and bounded.

The schema (``config.SCHEMA``), the defaults, the README's key table and the typed parameters
are all derived from one declaration per key: the :func:`uavbs_des.models.keys.key` field.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib.util
import math
import sys
from pathlib import Path

from uavbs_des.models import keys as K
from uavbs_des.models import mobility
from uavbs_des.models import params as P
from uavbs_des.models.checks import integer
from uavbs_des.models.config import SCHEMA, defaults

ROOT = Path(__file__).resolve().parents[2]
#: Fields of the parameter classes that are not keys: derived from keys or built from them.
NOT_KEYS = {
    "broadcast.carries_position",
    "broadcast.score_payload_bits",
    "n_slots",
    "reward",
    "mobility_models",
    "source",
}


def all_fields() -> dict[str, dataclasses.Field]:
    """Dotted name -> field, of every field of Params and of its sections."""
    out = {}
    for f in dataclasses.fields(P.Params):
        if f.name in P.SECTIONS:
            out.update({f"{f.name}.{g.name}": g for g in dataclasses.fields(P.SECTIONS[f.name])})
        else:
            out[f.name] = f
    return out


def test_every_key_is_exactly_one_field_and_every_field_one_key():
    fields = all_fields()
    declaring = {name: f for name, f in fields.items() if K.declaration(f) is not None}
    assert set(fields) - set(declaring) == NOT_KEYS  # a field is a key, or named here as derived
    assert list(declaring) == list(SCHEMA)  # same keys, same order (summary.json's config)
    for name, f in declaring.items():
        assert SCHEMA[name] is K.declaration(f), name  # the schema holds the field's own declaration


def test_each_default_is_the_fields_default():
    """The dataclass default, the schema's and the default scenario's are one value."""
    d = defaults()
    for name, f in all_fields().items():
        if name in NOT_KEYS:
            continue
        assert f.default == K.frozen(SCHEMA[name].default) == K.frozen(d[name]), name
    # So a section built with no arguments is the default scenario's.
    for section, kind in P.SECTIONS.items():
        built = getattr(d.params, section)
        assert kind() == (dataclasses.replace(built, carries_position=False) if section == "broadcast" else built)


def test_changing_a_default_in_its_declaration_changes_it_everywhere(monkeypatch):
    """Edit the one line that declares ``area.width_m`` (in its section's module); its schema
    default, the dataclass default and the derived key table follow."""
    source = (ROOT / "uavbs_des/models/params_uav.py").read_text()
    line = 'width_m: float = key(number(1, AREA_MAX_M), 1000.0, "m"'
    assert source.count(line) == 1  # declared on one line, once
    modules = {}
    root = (ROOT / "uavbs_des/models/params.py").read_text()
    edited_root = root.replace("models.params_uav import", "models._params_uav_edited import")
    edited_uav = source.replace(line, line.replace("1000.0", "1234.0"))
    for name, text in [("_params_uav_edited", edited_uav), ("_params_edited", edited_root)]:
        spec = importlib.util.spec_from_loader(f"uavbs_des.models.{name}", loader=None)
        mod = modules[name] = importlib.util.module_from_spec(spec)
        monkeypatch.setitem(sys.modules, spec.name, mod)
        exec(compile(text, f"{name}.py", "exec"), mod.__dict__)
    mod = modules["_params_edited"]
    schema = K.declared_keys(mod.Params)
    assert schema["area.width_m"].default == 1234.0 == mod.AreaParams().width_m
    assert list(schema) == list(SCHEMA)
    assert SCHEMA["area.width_m"].default == 1000.0  # the real one is untouched


def test_the_declarations_live_on_fields_only():
    """config.py derives the schema and declares no key; every ``key(...)`` call is the
    default of an annotated class field (a module-level table of keys would be a second
    declaration)."""
    config = ast.parse((ROOT / "uavbs_des/models/config.py").read_text())
    calls = {n.func.id for n in ast.walk(config) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)}
    assert not calls & {"Key", "Param", "key", "_k"}
    n_keys = 0
    for path in (ROOT / "uavbs_des").rglob("*.py"):
        tree = ast.parse(path.read_text())
        on_fields = {
            id(stmt.value)
            for cls in ast.walk(tree)
            if isinstance(cls, ast.ClassDef)
            for stmt in cls.body
            if isinstance(stmt, ast.AnnAssign) and stmt.value is not None
        }
        for n in ast.walk(tree):
            if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id == "key":
                assert id(n) in on_fields, f"{path}:{n.lineno}: key() outside a class field"
                n_keys += 1
    builtin_model_keys = set(mobility.scenario_keys(mobility.BUILT_INS)) | set(_model_params())
    assert n_keys == len(SCHEMA) - len(builtin_model_keys)  # the scan sees every declaration


def _model_params() -> dict:
    """The keys the messaging policies and the MACs declare in their own classes (``params``),
    and the sinr reception in its module (``SINR_PARAMS``)."""
    from uavbs_des.models.mac import MACS
    from uavbs_des.models.messaging import MESSAGING_POLICIES
    from uavbs_des.models.reception import SINR_PARAMS

    own = {k: p for reg in (MESSAGING_POLICIES, MACS) for cls in reg.values() for k, p in cls.params.items()}
    return own | SINR_PARAMS


def test_a_messaging_policys_and_a_macs_keys_are_their_own_declarations():
    """on_change, quantised, every_k, learned and np_csma declare their keys in their own
    classes, the sinr reception in its module; the sections' fields only refer to them (the
    same Param object), and each policy's ``keys`` are its declarations."""
    from uavbs_des.models.messaging import MESSAGING_POLICIES

    declared = _model_params()
    broadcast = ("change_threshold", "heartbeat_s", "score_bits", "period_steps", "backoff_slot_s", "cw_min")
    sinr = ("tx_power_dbm", "noise_dbm", "sinr_threshold_db", "frequency_hz", "cs_threshold_dbm")
    expected = {*(f"broadcast.{k}" for k in (*broadcast, *sinr)), "broadcast.retry_limit", "learning.bit_cost"}
    assert expected <= set(declared)
    for key, param in declared.items():
        assert SCHEMA[key] is param, key
    for cls in MESSAGING_POLICIES.values():
        assert cls.keys == tuple(cls.params)


def test_a_mobility_models_keys_are_its_own_declarations():
    """The built-in models declare their keys (``mobility.scenario_keys``); the fields only
    refer to them, so the model and the schema cannot disagree."""
    for key, param in mobility.scenario_keys(mobility.BUILT_INS).items():
        assert SCHEMA[key] is param


@dataclasses.dataclass(frozen=True)
class Section:
    x: int = K.key(integer(0, 9), 3, "", "An x.")
    derived: int = 0


@dataclasses.dataclass(frozen=True, kw_only=True)
class Root:
    top: int = K.key(integer(0, 5), 1, "", "A top key.")
    s: Section
    built: str


def test_a_derived_schema_follows_the_fields_of_any_root():
    assert {k: p.default for k, p in K.declared_keys(Root).items()} == {"top": 1, "s.x": 3}


# --- bounds --------------------------------------------------------------------------------

#: The keys where inf means something: no range limit, an infinitely fast link, no expiry.
INF_MEANS_SOMETHING = {
    "broadcast.range_m",
    "broadcast.link_rate_bps",
    "broadcast.max_age_s",
    "sensing.range_m",
    "learning.cooperation_range_m",  # C^o over every neighbour held, the paper's
}


def numeric(key: str) -> bool:
    d = SCHEMA[key].default
    return (isinstance(d, (int, float)) and not isinstance(d, bool)) or (
        isinstance(d, list) and key != "events" and key != "uavs.start_positions_m"
    )


def test_every_numeric_key_has_finite_bounds_and_a_range_in_the_table():
    names = [k for k in SCHEMA if numeric(k)]
    assert len(names) > 60
    for k in names:
        lo, hi = SCHEMA[k].check.bounds
        assert lo is not None and hi is not None and math.isfinite(lo) and math.isfinite(hi), k
        assert lo < hi and SCHEMA[k].range, k
        assert SCHEMA[k].check.inf_ok == (k in INF_MEANS_SOMETHING), k
        if isinstance(SCHEMA[k].default, int):
            assert hi < 2**63, k  # counts fit 64 bits
    assert {k for k in SCHEMA if getattr(SCHEMA[k].check, "inf_ok", False)} == INF_MEANS_SOMETHING
    rows = {line.split(" | ")[0]: line.split(" | ") for line in (ROOT / "README.md").read_text().splitlines()}
    for k in names:
        assert rows[f"| `{k}`"][2] == SCHEMA[k].range, k  # the README's table shows the range


def test_every_key_has_a_source():
    allowed = {K.PAPER_III, K.PAPER_IV, K.PAPER_V, K.ZENG, K.AUTHORS, K.OURS, K.AL_HOURANI}
    assert {k: p.source for k, p in SCHEMA.items() if p.source not in allowed} == {}
