"""The reproduction's statistics and its Markdown: per-episode curves, means with 95 %
confidence intervals (Student t), and the table beside the paper's numbers
(:mod:`uavbs_des.experiments.paper`) with the paper's orderings checked run by run.

Every function here reads results rows (dicts of :data:`uavbs_des.experiments.reproduce_tasks.RESULT_COLUMNS`,
numbers or the strings of ``results.csv``) and runs no simulation, so ``uavbs-des plot`` can
write ``table.md`` again from a folder's saved files.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from uavbs_des.experiments.paper import (
    CLOSE_POINTS,
    ORDERINGS,
    SETTINGS,
    SHAPE_ENERGIES,
    SHAPE_PAIRS,
    paper_connected,
    paper_energy,
)
from uavbs_des.experiments.reproduce_tasks import RESULT_COLUMNS, Plan, Task
from uavbs_des.io.results import write_atomic
from uavbs_des.methods import method_of
from uavbs_des.models.statistics import t_quantile

AGENT_CURVE_COLUMNS = ("method", "setting", "episode", "phase", "agent", "runs") + tuple(
    f"{k}_{s}" for k in ("reward", "energy_kj", "connected") for s in ("mean", "sd")
)
NETWORK_CURVE_COLUMNS = ("method", "setting", "episode", "phase", "runs") + tuple(
    f"{k}_{s}" for k in ("connected_fraction", "fairness", "area_km2", "energy_kj") for s in ("mean", "sd")
)


def label(method: str) -> str:
    """A method's label in tables (its name if it is not registered here)."""
    try:
        return method_of(method).label
    except ValueError:
        return method


def mean_sd(values: list[float]) -> tuple[float, float]:
    """Mean and sample SD (0 for one value)."""
    a = np.asarray(values, dtype=float)
    return float(a.mean()), float(a.std(ddof=1)) if len(a) > 1 else 0.0


def curves(todo: Sequence[Task], results: Sequence[dict[str, Any]]) -> tuple[list[tuple], list[tuple]]:
    """Per-episode means and SDs over the runs of each (method, setting): per agent for the
    methods that learn, per network for every method."""
    agent_acc: dict[tuple, list[tuple]] = {}
    net_acc: dict[tuple, list[tuple]] = {}
    for t, res in zip(todo, results, strict=True):
        if method_of(t.method).learns:
            for ep, phase, agent, *vals in res["agents"]:
                agent_acc.setdefault((t.method, t.setting, ep, phase, agent), []).append(vals)
        for ep, phase, *vals in res["network"]:
            net_acc.setdefault((t.method, t.setting, ep, phase), []).append(vals)
    agent_rows = []
    for key, vals in agent_acc.items():
        cols = list(zip(*vals, strict=True))
        agent_rows.append((*key, len(vals), *[x for c in cols for x in mean_sd(list(c))]))
    net_rows = []
    for key, vals in net_acc.items():
        cols = list(zip(*vals, strict=True))
        net_rows.append((*key, len(vals), *[x for c in cols for x in mean_sd(list(c))]))
    return agent_rows, net_rows


def summarise(rows: list[dict], key: str) -> dict[tuple[str, str], tuple[float, float, int]]:
    """(mean, 95 % CI half-width, n) of column ``key`` per (method, setting), over the runs that
    have a value (a run never placed has none at placement)."""
    acc: dict[tuple[str, str], list[float]] = {}
    for r in rows:
        v = float(r[key]) if r[key] != "" else math.nan
        if not math.isnan(v):
            acc.setdefault((r["method"], r["setting"]), []).append(v)
    out = {}
    for k, v in acc.items():
        m, sd = mean_sd(v)
        half = t_quantile(0.975, len(v) - 1) * sd / math.sqrt(len(v)) if len(v) > 1 else math.nan
        out[k] = (m, half, len(v))
    return out


def table_markdown(rows: list[dict], plan: Plan) -> str:
    """Mean +- 95 % CI per (method, setting), beside the paper's numbers."""

    def fmt(s, k, scale=1.0, digits=1):
        if k not in s:
            return ""
        m, h, _ = s[k]
        return f"{m * scale:.{digits}f} ± {h * scale:.{digits}f}" if not math.isnan(h) else f"{m * scale:.{digits}f}"

    cols = {k: summarise(rows, k) for k in RESULT_COLUMNS[4:]}
    n_runs = max((v[2] for v in cols["connected_fraction"].values()), default=0)
    tot = summarise(rows, "placement_energy_kj")
    lines = [
        f"# Reproduction of Omoniwa et al. (arXiv 2106.00845), Sec. V-D: {n_runs} runs per cell",
        "",
        f"{plan.episodes} learning + {plan.eval_episodes} evaluation episodes per run; mean ± 95 % confidence "
        "interval (Student t) over the runs. *placed* is the headline: % of devices connected at placement, "
        "the instant every flying UAV holds at its goal, as the paper counts them; *time mean* is the mean "
        "from take-off to the episode's end. *to placement* is the time and all UAVs' propulsion energy from "
        "take-off to placement (ES: plus its whole sweep); *search* the energy spent to get the placement: "
        "the sweep (ES), take-off to convergence (IS), or all learning episodes (DQLSI, CQL). See "
        "docs/REPRODUCTION.md.",
        "",
        "| method | setting | placed % | paper % | time mean % | to placement s | to placement kJ | search kJ "
        "| paper energy | fairness | area km² |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for method in plan.methods:
        for setting in plan.settings:
            k = (method, setting)
            if k not in cols["connected_fraction"]:
                continue
            paper = paper_connected(method, setting)
            pe = paper_energy(method, setting)
            lines.append(
                f"| {label(method)} | {setting} | {fmt(cols['placement_connected_fraction'], k, 100)} "
                f"| {'' if paper is None else f'{paper:.0f}'} | {fmt(cols['connected_fraction'], k, 100)} "
                f"| {fmt(cols['placement_time_s'], k, 1, 0)} | {fmt(tot, k, 1, 0)} "
                f"| {fmt(cols['search_energy_kj'], k, 1, 0)} | {pe} "
                f"| {fmt(cols['fairness'], k, 1, 3)} | {fmt(cols['area_km2'], k, 1, 3)} |"
            )
    return "\n".join(lines) + "\n"


def _paired(rows: list[dict], a: str, b: str, setting: str, key: str, key_b: str | None = None, ratio=False):
    """Mean and 95 % CI over runs of a[key] - b[key_b] (or a / b), paired by run."""

    def values(method: str, k: str) -> dict[int, float]:
        out = {r["run"]: float(r[k]) for r in rows if r["method"] == method and r["setting"] == setting and r[k] != ""}
        return {run: v for run, v in out.items() if not math.isnan(v)}  # runs never placed have no value

    va, vb = values(a, key), values(b, key_b or key)
    runs = sorted(set(va) & set(vb))
    if not runs:
        return None
    d = [va[k] / vb[k] if ratio else va[k] - vb[k] for k in runs]
    m, sd = mean_sd(d)
    return m, (t_quantile(0.975, len(d) - 1) * sd / math.sqrt(len(d)) if len(d) > 1 else math.nan)


def _pp(x) -> str:
    if x is None:
        return ""
    return f"{100 * x[0]:+.1f} ± {100 * x[1]:.1f}" if not math.isnan(x[1]) else f"{100 * x[0]:+.1f}"


def _times(x) -> str:
    return "" if x is None else (f"{x[0]:.2f} ± {x[1]:.2f}" if not math.isnan(x[1]) else f"{x[0]:.2f}")


def shape_markdown(rows: list[dict], settings: Sequence[str] = SETTINGS) -> str:
    """The paper's expected shape, checked run by run (paired differences, 95 % CIs), for both
    variants of IS and CQL."""
    pairs, energies = SHAPE_PAIRS, SHAPE_ENERGIES
    lines = [
        "Paired by run (same seed, same devices), mean ± 95 % CI; percentage points of devices connected "
        "(at placement / time mean), and ratios of the energy to placement (ES: with its sweep).",
        "",
        "| setting | "
        + " | ".join(f"{label(a)} − {label(b)}" for a, b in pairs)
        + " | "
        + " | ".join(f"{label(m)} / DQLSI energy" for m in energies)
        + " |",
        "|---|" + "---|" * (len(pairs) + len(energies)),
    ]
    for st in settings:
        cells = []
        for a, b in pairs:
            t = _paired(rows, a, b, st, "placement_connected_fraction")
            s_ = _paired(rows, a, b, st, "connected_fraction")
            cells.append("" if t is None else f"{_pp(t)} / {_pp(s_)}")
        for m in energies:
            cells.append(_times(_paired(rows, m, "dqlsi", st, "placement_energy_kj", ratio=True)))
        if any(cells):
            lines.append(f"| {st} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n" + "\n" + orderings_markdown(rows, settings)


def orderings_markdown(rows: list[dict], settings: Sequence[str] = SETTINGS) -> str:
    """Which of the paper's orderings (:data:`uavbs_des.experiments.paper.ORDERINGS`) hold, per variant and setting.

    Per setting, from the paired 95 % CI of a - b (percentage points; at placement / time mean):
    ``holds`` when the CI is on the paper's side (above 0, or within
    +-:data:`uavbs_des.experiments.paper.CLOSE_POINTS`),
    ``reversed`` when it is on the other side, ``open`` when it straddles.
    """

    def verdict(x, how: str) -> str:
        if x is None or math.isnan(x[1]):
            return "?"
        lo, hi = 100 * (x[0] - x[1]), 100 * (x[0] + x[1])
        if how == "close":
            return "holds" if -CLOSE_POINTS <= lo and hi <= CLOSE_POINTS else "open" if lo <= 0 <= hi else "not close"
        return "holds" if lo > 0 else "reversed" if hi < 0 else "open"

    lines = [
        "The paper's orderings, per setting: verdicts at placement / on the time mean (see orderings_markdown).",
        "",
        "| paper says | settings | verdict per setting |",
        "|---|---|---|",
    ]
    for a, b, how, where in ORDERINGS:
        sts = [st for st in where if st in settings]
        cells = []
        for st in sts:
            t = _paired(rows, a, b, st, "placement_connected_fraction")
            s_ = _paired(rows, a, b, st, "connected_fraction")
            if t is not None:
                cells.append(f"{st}: {verdict(t, how)} / {verdict(s_, how)}")
        if cells:
            says = f"{label(a)} {'>' if how == 'above' else '≈'} {label(b)}"
            lines.append(f"| {says} | {len(cells)} | " + "; ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def table_text(rows: list[dict], plan: Plan, trivial: Sequence[dict] = ()) -> str:
    """``table.md``: the table beside the paper's numbers, then the paper's shape, then (with
    ``trivial`` rows, :mod:`uavbs_des.experiments.reproduce_trivial`) every method against the
    trivial baselines."""
    from uavbs_des.experiments.reproduce_trivial import trivial_markdown

    text = table_markdown(rows, plan) + "\n## The paper's shape\n\n" + shape_markdown(rows, plan.settings)
    if trivial:
        text += "\n## Against the trivial baselines\n\n" + trivial_markdown(rows, trivial, plan)
    return text


def rewrite_table(folder: str | Path) -> Path:
    """Write ``table.md`` again from ``results.csv``, ``manifest.json`` and ``trivial.csv`` (no simulation)."""
    folder = Path(folder)
    write_atomic(folder / "table.md", table_of(folder))
    return folder / "table.md"


def table_of(folder: str | Path) -> str:
    """The text of ``table.md`` from a reproduction folder's saved files, every one read first.

    Raises:
        ScenarioError: A file that is missing or does not read as the reproduction's (naming
            the file, and the row or key).
    """
    import csv
    import json

    from uavbs_des.models.config import ScenarioError

    folder = Path(folder)

    def rows_of(name: str) -> list[dict[str, Any]]:
        path = folder / name
        try:
            with open(path, newline="", encoding="utf-8") as f:
                return list(csv.DictReader(f))
        except (OSError, UnicodeDecodeError, csv.Error) as e:
            raise ScenarioError(str(path), None, f"cannot be read as CSV: {e}") from None

    rows = rows_of("results.csv")
    for i, r in enumerate(rows):
        try:
            r["run"] = int(r["run"])
        except (KeyError, TypeError, ValueError):
            raise ScenarioError(
                str(folder / "results.csv"), None, f"row {i + 2}: run {r.get('run')!r} is not a run number"
            ) from None
    manifest = folder / "manifest.json"
    try:
        plan_d = json.loads(manifest.read_text(encoding="utf-8"))["plan"]
        plan = Plan(**{k: tuple(v) if isinstance(v, list) else v for k, v in plan_d.items()})
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError, AttributeError) as e:
        why = "not valid JSON" if isinstance(e, json.JSONDecodeError) else "no plan of a reproduction"
        raise ScenarioError(str(manifest), None, f"{why} ({type(e).__name__}: {e})") from None
    trivial = rows_of("trivial.csv") if (folder / "trivial.csv").is_file() else []  # older ones have none
    try:
        return table_text(rows, plan, trivial)
    except (KeyError, TypeError, ValueError, IndexError, ZeroDivisionError) as e:
        raise ScenarioError(
            str(folder / "results.csv"), None, f"does not read as the results of {manifest.name}'s plan: {e!r}"
        ) from None
