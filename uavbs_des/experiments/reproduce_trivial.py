"""The reproduction's trivial baselines: what a placement is worth without any method.

Every UAV flying forward, hovering where it started, drawing uniformly among the actions its
mask allows, and every other constant action (:mod:`uavbs_des.models.trivial`) run on each
setting and run of a plan -- the run's seed and scenario, the plan's evaluation episodes
(episodes ``plan.episodes`` ... of the run, the same devices and mobile paths as every method's
evaluation) -- through the run API (:func:`uavbs_des.trivial.evaluate`). Nothing is learned, so
no learning episode runs: about 0.02 CPU s an episode, seconds for ``--quick``, about a minute
for the full plan, in this process.

:func:`trivial_markdown` is the section of ``table.md`` that reads every method against them:
the baselines' placed % per setting, and each method's placed % minus the best baseline's,
paired by run (the same seed). Rows are dicts of :data:`TRIVIAL_COLUMNS`, numbers or the
strings of ``trivial.csv``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from uavbs_des.experiments.reproduce_tasks import Plan, run_seeds, scenario_dir
from uavbs_des.models.config import load_scenario
from uavbs_des.models.statistics import t_interval
from uavbs_des.models.trivial import CONSTANTS

#: The columns of ``trivial.csv``: one row per (policy, setting, run).
TRIVIAL_COLUMNS = (
    "policy",
    "setting",
    "run",
    "seed",
    "placement_connected_fraction",
    "placement_energy_kj",
    "placed_episodes",
)
#: The policies run: uniform random and every constant (forward and hover are two of them).
POLICIES = ("random", *CONSTANTS)
#: The baselines shown, by their name in the table, and the policy each is.
SHOWN = {"forward": "constant_forward", "hover": "constant_stationary", "random": "random"}


def run_trivial(plan: Plan, scenarios: Path | None = None) -> list[dict[str, Any]]:
    """Every policy of :data:`POLICIES` on every setting and run of ``plan`` (its overrides, its
    evaluation episodes), in a fixed order."""
    from uavbs_des.trivial import evaluate

    folder = scenarios or scenario_dir()
    seeds = run_seeds(plan.master_seed, plan.runs)
    rows = []
    for setting in plan.settings:
        base = load_scenario(folder / f"{setting}.toml", list(plan.overrides))
        for r, seed in enumerate(seeds):
            scen = base.with_overrides({"seed": seed}, "reproduce")
            for name in POLICIES:
                o = evaluate(scen, name, seed, plan.eval_episodes, first_episode=plan.episodes, through="run")
                rows.append(
                    {
                        "policy": name,
                        "setting": setting,
                        "run": r,
                        "seed": seed,
                        "placement_connected_fraction": o.placement_connected_fraction,
                        "placement_energy_kj": o.placement_energy_kj,
                        "placed_episodes": o.placed,
                    }
                )
    return rows


def _values(rows: Sequence[dict[str, Any]], key: str, name: str, setting: str, col: str) -> dict[int, float]:
    """``col`` per run of the rows whose ``key`` is ``name`` in ``setting`` (runs without a value left out)."""
    out = {}
    for r in rows:
        if r[key] == name and r["setting"] == setting and r[col] != "":
            v = float(r[col])
            if not math.isnan(v):
                out[int(r["run"])] = v
    return out


def _mean_ci(values: Sequence[float], scale: float = 100.0, signed: bool = False) -> str:
    """'mean ± 95 % Student-t half-width' of ``values`` x ``scale`` (the mean alone for one value)."""
    if not values:
        return ""
    mean, half, n = t_interval([v * scale for v in values])
    sign = "+" if signed else ""
    if n < 2:
        return f"{mean:{sign}.1f}"
    return f"{mean:{sign}.1f} ± {half:.1f}"


def best_policy(trivial: Sequence[dict[str, Any]], setting: str) -> str:
    """The baseline with the highest mean placed % in ``setting``: the best constant, or random
    (the constant on a tie; the first in action order among tied constants)."""
    means = {}
    for name in POLICIES:
        v = _values(trivial, "policy", name, setting, "placement_connected_fraction")
        if v:
            means[name] = sum(v.values()) / len(v)
    if not means:
        return ""
    order = {n: i for i, n in enumerate((*CONSTANTS, "random"))}
    return max(means, key=lambda n: (means[n], -order[n]))


def _name(policy: str) -> str:
    return "random" if policy == "random" else policy.removeprefix("constant_")


def trivial_markdown(rows: Sequence[dict[str, Any]], trivial: Sequence[dict[str, Any]], plan: Plan) -> str:
    """The trivial baselines per setting, and every method's placed % minus the best of them,
    paired by run; empty without trivial rows."""
    from uavbs_des.methods import method_of

    if not trivial:
        return ""
    settings = [s for s in plan.settings if any(t["setting"] == s for t in trivial)]
    lines = [
        "What a placement is worth without any method, on the same runs (seeds) and evaluation episodes: every "
        "UAV flying forward (north, from the southern launch line), hovering at the start, drawing uniformly among "
        "the moves that move it, or the best of the seven constant actions (chosen on these runs); each holds at "
        "the scenario's goal as DQLSI does. % of devices connected at placement, mean ± 95 % CI over the runs.",
        "",
        "| setting | forward | hover | random | best constant | best trivial |",
        "|---|---|---|---|---|---|",
    ]
    best = {}
    for st in settings:
        cells = [_mean_ci(list(_values(trivial, "policy", SHOWN[n], st, "placement_connected_fraction").values()))
                 for n in ("forward", "hover", "random")]  # fmt: skip
        const = best_policy([t for t in trivial if t["policy"] != "random"], st)
        cells.append(
            f"{_name(const)}: "
            + _mean_ci(list(_values(trivial, "policy", const, st, "placement_connected_fraction").values()))
        )
        best[st] = best_policy(trivial, st)
        lines.append(f"| {st} | " + " | ".join(cells) + f" | {_name(best[st])} |")
    lines += [
        "",
        "Each method minus the best trivial baseline of the setting, paired by run: percentage points of devices "
        "connected at placement, mean ± 95 % CI over the runs placed by both (in brackets: how many "
        "runs fall below the baseline).",
        "",
        "| method | " + " | ".join(settings) + " |",
        "|---|" + "---|" * len(settings),
    ]
    for method in plan.methods:
        cells = []
        for st in settings:
            mine = _values(rows, "method", method, st, "placement_connected_fraction")
            base = _values(trivial, "policy", best[st], st, "placement_connected_fraction")
            d = {r: mine[r] - base[r] for r in sorted(set(mine) & set(base))}
            below = [r for r, v in d.items() if v < 0]
            cells.append(_mean_ci(list(d.values()), signed=True) + (f" ({len(below)} below)" if below else ""))
        if any(cells):
            lines.append(f"| {method_of(method).label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
