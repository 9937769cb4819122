"""Imports flow one way: pure models <- SimPy actors <- the front (run API, CLI, plots).

The layer of a module is its package: ``uavbs_des/models/`` holds the pure numpy models,
``actors/`` the SimPy actors, and every other module of ``uavbs_des/`` is the front. A new file
is held to its folder's rule from the moment it exists.
"""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx
import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {"models": ROOT / "uavbs_des" / "models", "actors": ROOT / "actors", "front": ROOT / "uavbs_des"}


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    return ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)


def files(layer: str) -> list[Path]:
    return sorted(PACKAGES[layer].glob("*.py"))


ALL = [p for layer in PACKAGES for p in files(layer)]
KNOWN = {module_name(p) for p in ALL}


def imported(path: Path) -> set[str]:
    """Every module of ours that ``path`` imports: at module level, in functions, for type checking."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            names |= {f"{node.module}.{a.name}" for a in node.names}
    return names


def layer_of(module: str) -> str | None:
    if module.startswith("uavbs_des.models"):
        return "models"
    if module == "actors" or module.startswith("actors."):
        return "actors"
    if module.startswith("uavbs_des.") and module.split(".")[1] not in ("__init__", "__main__"):
        return "front"
    return None


def ours(path: Path) -> set[str]:
    """The modules of ours that ``path`` imports, as module names (``from a import b`` -> ``a.b`` if a module)."""
    out = set()
    for n in imported(path):
        if n in KNOWN:
            out.add(n)
    return out - {module_name(path)}


@pytest.mark.parametrize("path", files("models"), ids=lambda p: p.stem)
def test_models_import_neither_simpy_nor_actors_nor_the_front(path: Path):
    names = imported(path)
    assert not {n for n in names if n.split(".")[0] in ("simpy", "actors")}, names
    assert {layer_of(n) for n in names} <= {"models", None}, names


@pytest.mark.parametrize("path", files("actors"), ids=lambda p: p.stem)
def test_actors_import_only_models(path: Path):
    names = imported(path)
    assert "front" not in {layer_of(n) for n in names}, sorted(n for n in names if layer_of(n) == "front")


def test_no_import_loop():
    g = nx.DiGraph()
    for p in ALL:
        g.add_node(module_name(p))
        g.add_edges_from((module_name(p), m) for m in ours(p))
    loops = sorted(sorted(c) for c in nx.simple_cycles(g) if len(c) > 1)
    assert not loops, loops


def test_the_front_is_what_is_left():
    front = {p.stem for p in files("front")}
    assert {"run", "results", "cli", "sweep", "reproduce", "env", "animate"} <= front
    assert not (front & {p.stem for p in files("models")}) - {"__init__"}
