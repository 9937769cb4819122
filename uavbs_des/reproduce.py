"""Reproduce the paper's evaluation: DQLSI and the baselines on the five paper settings.

The paper's three baselines run in two variants each where the cited paper defines the method:
CQL and IS as their own papers define them (``cql_centroid``, Liu et al.; ``is_mozaffari``,
Mozaffari et al.) and today's stronger variants (``cql``, ``is``); ES has one.

``uavbs-des reproduce --out DIR`` runs every (method, setting, run) -- 6 x 5 x 20 by default,
100 learning + 5 evaluation episodes each -- in parallel over local processes, and writes:

* ``DIR/results.csv`` -- one row per (method, setting, run) (:data:`RESULT_COLUMNS`);
* ``DIR/table.md`` -- mean and 95 % confidence interval per (method, setting), beside the
  paper's numbers;
* ``DIR/agent_curves.csv``, ``DIR/network_curves.csv`` -- per-episode means over the runs (per
  agent for the learners; per network for every method), for the paper's Figs 3-7;
* ``DIR/snapshot.csv`` -- UAVs and devices of one DQLSI evaluation episode (Fig. 2);
* ``DIR/manifest.json`` -- the plan, the seeds and the version;
* ``DIR/figures/*.png`` -- drawn by :mod:`uavbs_des.plots` (``uavbs-des plot DIR`` redraws them).

Every run's seed comes from one master seed through :class:`numpy.random.SeedSequence`; run
``r`` has the same seed in every method and setting (paired runs: same devices, same mobile
paths). A run depends only on its scenario and seed, and the rows are written in a fixed order,
so the files are byte-identical whatever the number of workers.
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from uavbs_des import __version__
from uavbs_des.models.config import ScenarioError, load_scenario
from uavbs_des.results import csv_text, json_text, write_atomic

SETTINGS = ("static", "dynamic_even_rw", "dynamic_even_rwp", "dynamic_uneven_rw", "dynamic_uneven_rwp")
#: The paper's name of each setting's group: static, dynamic even, dynamic uneven.
GROUP = {
    "static": "S",
    "dynamic_even_rw": "D",
    "dynamic_even_rwp": "D",
    "dynamic_uneven_rw": "UD",
    "dynamic_uneven_rwp": "UD",
}
METHODS = ("dqlsi", "cql_centroid", "cql", "is_mozaffari", "is", "es")
LEARNERS = ("dqlsi", "cql", "cql_centroid")
LABEL = {
    "dqlsi": "DQLSI",
    "cql_centroid": "CQL (Liu)",
    "cql": "CQL (ours)",
    "is_mozaffari": "IS (Mozaffari)",
    "is": "IS (ours)",
    "es": "ES",
}
#: The paper's baseline each method stands for (both variants of CQL and of IS).
PAPER_METHOD = {"cql_centroid": "cql", "is_mozaffari": "is"}
#: The paper's mean % of devices connected (Sec. V-D); None where it gives no number.
PAPER_CONNECTED: dict[tuple[str, str], float | None] = {
    ("es", "S"): 96.0,
    ("es", "D"): 93.0,
    ("es", "UD"): 92.0,
    ("dqlsi", "S"): 93.0,
    ("dqlsi", "D"): 89.0,
    ("dqlsi", "UD"): 88.0,
    ("cql", "S"): 89.0,
    ("cql", "D"): 33.0,
    ("cql", "UD"): None,
    ("is", "S"): 62.0,
    ("is", "D"): 48.0,
    ("is", "UD"): None,
}
#: The paper's energy (Sec. V-A to V-D): DQLSI per agent after convergence; ES, IS in words.
PAPER_ENERGY = {
    ("dqlsi", "static"): "26-52 kJ/agent",
    ("dqlsi", "dynamic_even_rw"): "27-66 kJ/agent",
    ("dqlsi", "dynamic_even_rwp"): "26-46 kJ/agent",
    ("dqlsi", "dynamic_uneven_rw"): "36-67 kJ/agent",
    ("dqlsi", "dynamic_uneven_rwp"): "36-71 kJ/agent",
    ("es", None): "hundreds of kJ",
    ("is", None): "hundreds of kJ",
    ("cql", None): "far below ES, IS",
}


def paper_connected(method: str, setting: str) -> float | None:
    """The paper's mean % connected for a method's baseline in a setting's group (None if none)."""
    return PAPER_CONNECTED.get((PAPER_METHOD.get(method, method), GROUP[setting]))


def paper_energy(method: str, setting: str) -> str:
    """The paper's energy for a method's baseline in a setting, in its words ("" if none)."""
    m = PAPER_METHOD.get(method, method)
    return PAPER_ENERGY.get((m, setting), PAPER_ENERGY.get((m, None), ""))


RESULT_COLUMNS = (
    "method",
    "setting",
    "run",
    "seed",
    "placement_connected_fraction",
    "placement_time_s",
    "placement_energy_kj",
    "placement_service_left_s",
    "placed_episodes",
    "connected_fraction",
    "connected_steady",
    "energy_kj",
    "energy_kj_per_agent",
    "fairness",
    "area_km2",
    "search_energy_kj",
    "search_complete",
    "deaths_per_episode",
    "broadcast_bits",
    "control_bits",
)
AGENT_CURVE_COLUMNS = ("method", "setting", "episode", "phase", "agent", "runs") + tuple(
    f"{k}_{s}" for k in ("reward", "energy_kj", "connected") for s in ("mean", "sd")
)
NETWORK_CURVE_COLUMNS = ("method", "setting", "episode", "phase", "runs") + tuple(
    f"{k}_{s}" for k in ("connected_fraction", "fairness", "area_km2", "energy_kj") for s in ("mean", "sd")
)
SNAPSHOT_COLUMNS = ("kind", "x_m", "y_m", "h_m", "serving")
CALIBRATION_COLUMNS = ("sinr_threshold_db", "run", "seed", "connected_fraction", "connected_steady", "es_best_fraction")


@dataclass(frozen=True)
class Plan:
    """What a reproduction runs.

    Attributes:
        runs: Independent runs per (method, setting).
        episodes: Learning episodes per run (``learning.episodes``).
        eval_episodes: Evaluation episodes per run (``learning.eval_episodes``).
        master_seed: Seed of the :class:`numpy.random.SeedSequence` that gives every run's seed.
        methods: Methods to run.
        settings: Paper settings (scenario file stems) to run.
        overrides: Extra ``KEY=VALUE`` overrides for every run (e.g. shorter episodes in tests).
        snapshot_setting: Setting of the Fig. 2 snapshot (DQLSI, run 0).
        snapshot_time_s: Instant of the snapshot in its evaluation episode (s).
    """

    runs: int = 20
    episodes: int = 100
    eval_episodes: int = 5
    master_seed: int = 0
    methods: tuple[str, ...] = METHODS
    settings: tuple[str, ...] = SETTINGS
    overrides: tuple[str, ...] = ()
    snapshot_setting: str = "dynamic_even_rw"
    snapshot_time_s: float = 150.0


#: ``--quick``: the same code path, 3 runs of 25 learning episodes (enough for ES's sweep).
QUICK = Plan(runs=3, episodes=25, eval_episodes=3)


def run_seeds(master_seed: int, runs: int) -> list[int]:
    """The seed of every run: one 32-bit word of each child of ``SeedSequence(master_seed)``."""
    children = np.random.SeedSequence(master_seed).spawn(runs)
    return [int(c.generate_state(1, dtype=np.uint32)[0]) for c in children]


def scenario_dir() -> Path:
    """The shipped paper scenarios (``paper/`` of :func:`uavbs_des.shipped.root`: the installed
    package's copy, or the source tree's ``scenarios/paper``)."""
    from uavbs_des import shipped

    return shipped.folder("paper") or Path(__file__).resolve().parents[1] / "scenarios" / "paper"


def _missing(path: Path) -> ScenarioError:
    return ScenarioError(
        str(path), None, "no such file: give the folder of the five paper scenarios with --scenarios DIR"
    )


@dataclass(frozen=True)
class Task:
    """One run of one method in one setting."""

    method: str
    setting: str
    run: int
    seed: int
    path: str
    overrides: tuple[str, ...]
    snapshot_time_s: float | None = None


def _scenario(task: Task):
    return load_scenario(task.path, [*task.overrides, f"method={task.method}", f"seed={task.seed}"])


def _eval_samples(result, eval_eps: set[int], durations: dict[int, float]) -> float:
    """Mean connected fraction over the second half of every evaluation episode (placed service)."""
    per_ep: dict[int, list[float]] = {}
    for r in result.sample_rows:
        ep = r["episode"]
        if ep in eval_eps and r["time_s"] >= durations[ep] / 2.0:
            per_ep.setdefault(ep, []).append(r["connected_fraction"])
    return float(np.mean([np.mean(v) for v in per_ep.values()])) if per_ep else 0.0


def run_method(scenario, seed: int):
    """:func:`uavbs_des.run.run`, without the learning episodes that cannot change the evaluation.

    IS (either variant) keeps nothing from one episode to the next, and ES, once its sweep has ended, only holds
    its best combination in the learning episodes left; so IS runs its evaluation episodes only,
    and ES stops learning when its sweep ends. The evaluation episodes keep their numbers (and so
    their streams): they are the same as in a full run (tests/test_reproduce.py checks it).
    """
    from actors.controller import team_of
    from uavbs_des.run import SAMPLE_COLUMNS, episode_rows, make_policies, run, run_episode

    method = scenario["method"]
    if method in ("is", "is_mozaffari"):
        return run(scenario, seed, learn=False)
    if method != "es":
        return run(scenario, seed)
    policies = make_policies(scenario, seed)
    team = team_of(policies)
    learned = []
    for ep in range(scenario["learning.episodes"]):
        world = run_episode(scenario, seed, ep, policies, True)
        smp = world.monitor.samples
        samples = [
            {"episode": ep, "phase": "learn", **{k: getattr(smp, k)[i] for k in SAMPLE_COLUMNS[2:]}}
            for i in range(len(smp.time_s))
        ]
        learned.append((*episode_rows(world, "learn"), samples))
        if team.es.complete:
            break
    result = run(scenario, seed, policies=policies, learn=False)
    result.agent_rows[:0] = [a for agents, _, _ in learned for a in agents]
    result.episode_rows[:0] = [overall for _, overall, _ in learned]
    result.sample_rows[:0] = [x for _, _, samples in learned for x in samples]
    return result


def run_task(task: Task) -> dict[str, Any]:
    """Run one task; returns its results row, its per-episode rows and its snapshot (if asked)."""
    from actors.controller import team_of

    scenario = _scenario(task)
    result = run_method(scenario, task.seed)
    n = scenario["uavs.count"]
    ev = [r for r in result.episode_rows if r["phase"] == "eval"]
    learn = [r for r in result.episode_rows if r["phase"] == "learn"]
    eval_eps = {r["episode"] for r in ev}
    durations = {r["episode"]: r["duration_s"] for r in result.episode_rows}
    team = team_of(result.policies)
    stats = team.stats() if team is not None else {"episodes": []}
    ctl = {e["episode"]: e for e in stats["episodes"]}
    control_bits = float(np.mean([ctl[e]["control_bits"] for e in eval_eps])) if ctl else 0.0
    if task.method == "es":
        search, complete = stats["es_search_energy_kj"], float(stats["es_complete"])
    elif task.method in ("is", "is_mozaffari"):  # take-off to the end of the search
        search = float(np.mean([ctl[e]["is_search_energy_kj"] for e in eval_eps]))
        complete = float(np.mean([ctl[e]["is_converged"] for e in eval_eps]))
    else:  # the learners: the energy of training
        search, complete = float(sum(r["energy_kj"] for r in learn)), 1.0

    def mean(k: str) -> float:
        return float(np.mean([r[k] for r in ev]))

    placed = result.summary()["placement"]  # means over the evaluation episodes placed

    # Energy to placement: take-off to placement in the evaluation episode; ES adds its whole
    # sweep, without which it has no placement (the paper's Fig. 9 counts it so).
    to_placement = placed["energy_kj"] + (search if task.method == "es" else 0.0)
    row = {
        "method": task.method,
        "setting": task.setting,
        "run": task.run,
        "seed": task.seed,
        "placement_connected_fraction": placed["connected_fraction"],
        "placement_time_s": placed["time_s"],
        "placement_energy_kj": to_placement,
        "placement_service_left_s": placed["service_left_s"],
        "placed_episodes": placed["episodes"],
        "connected_fraction": mean("connected_fraction"),
        "connected_steady": _eval_samples(result, eval_eps, durations),
        "energy_kj": mean("energy_kj"),
        "energy_kj_per_agent": mean("energy_kj") / n,
        "fairness": mean("fairness"),
        "area_km2": mean("area_km2"),
        "search_energy_kj": search,
        "search_complete": complete,
        "deaths_per_episode": mean("deaths"),
        "broadcast_bits": mean("bits"),
        "control_bits": control_bits,
    }
    agents = [
        (r["episode"], r["phase"], r["agent"], r["reward"], r["energy_kj"], r["connected"]) for r in result.agent_rows
    ]
    network = [
        (r["episode"], r["phase"], r["connected_fraction"], r["fairness"], r["area_km2"], r["energy_kj"])
        for r in result.episode_rows
    ]
    out = {"task": task, "row": row, "agents": agents, "network": network, "extra": _extra(task, stats)}
    if task.snapshot_time_s is not None:
        out["snapshot"] = snapshot(scenario, task.seed, result.policies, task.snapshot_time_s)
    return out


def _extra(task: Task, stats: dict[str, Any]) -> dict[str, Any]:
    keep = ("es_measured", "es_combinations", "es_best_value", "es_search_episodes", "es_end")
    return {k: stats[k] for k in keep if k in stats}


def snapshot_time(scenario, time_s: float) -> float:
    """The snapshot's instant (s): ``time_s``, or half of the longest episode if that is sooner."""
    return min(time_s, 0.5 * scenario["learning.max_steps"] * scenario["uavs.decision_period_s"])


def snapshot(scenario, seed: int, policies, time_s: float) -> list[tuple]:
    """UAVs and devices at ``time_s`` (s) of one more evaluation episode of trained policies, or
    at its end (the placement) if that comes first.

    Returns:
        Rows (kind, x_m, y_m, h_m, serving): ``static`` / ``mobile`` devices with their serving
        UAV (-1 if none), ``uav`` rows with their index, ``covered`` cells of the 50 m raster
        where the best SINR reaches gamma_th, and one ``time`` row whose x_m is the instant (s).
    """
    from actors.world import World
    from uavbs_des.models.channel import _best_sinr, coverage_grid

    episode = scenario["learning.episodes"]
    for p in policies:
        p.begin_episode(episode, False)
    world = World(scenario.params, seed, episode, policies)
    env = world.env
    env.run(until=world.done | env.timeout(snapshot_time(scenario, time_s)))
    xy = world.devices.positions()
    serving = world.association()
    rows: list[tuple] = []
    for i, (x, y) in enumerate(xy.tolist()):
        rows.append(("mobile" if world.devices.mobile[i] else "static", x, y, 0.0, int(serving[i])))
    live = np.flatnonzero(world.active)
    xyz = world.uav_xyz_now()
    rows.extend(("uav", *xyz[j].tolist(), int(j)) for j in live.tolist())
    grid, _ = coverage_grid(world.width_m, world.height_m, 50.0)
    if len(live):
        _, best = _best_sinr(grid, xyz[live], world.radio)
        rows.extend(("covered", x, y, 0.0, -1) for (x, y) in grid[best >= world.radio.threshold].tolist())
    rows.append(("time", float(env.now), 0.0, 0.0, -1))
    return rows


# --- running the plan ---------------------------------------------------------------------


def tasks(plan: Plan, scenarios: Path | None = None) -> list[Task]:
    """Every task of a plan, in the order of the output rows."""
    folder = scenarios or scenario_dir()
    seeds = run_seeds(plan.master_seed, plan.runs)
    base = (*plan.overrides, f"learning.episodes={plan.episodes}", f"learning.eval_episodes={plan.eval_episodes}")
    out = []
    for method in plan.methods:
        for setting in plan.settings:
            path = folder / f"{setting}.toml"
            if not path.is_file():
                raise _missing(path)
            for r, seed in enumerate(seeds):
                snap = (
                    plan.snapshot_time_s
                    if (method == "dqlsi" and setting == plan.snapshot_setting and r == 0)
                    else None
                )
                out.append(Task(method, setting, r, seed, str(path), base, snap))
    return out


def execute(
    todo: Sequence[Task],
    workers: int | None,
    fn: Callable[[Task], Any] = run_task,
    progress: Callable[[int, int, Task], None] | None = None,
) -> list[Any]:
    """Run tasks in this process (``workers`` 0 or 1) or on local processes; results in task order."""
    n_workers = (os.cpu_count() or 1) if workers is None else workers
    results: list[Any] = [None] * len(todo)
    if n_workers <= 1:
        for i, t in enumerate(todo):
            results[i] = fn(t)
            if progress:
                progress(i + 1, len(todo), t)
        return results
    with cf.ProcessPoolExecutor(max_workers=n_workers) as pool:
        futures = {pool.submit(fn, t): i for i, t in enumerate(todo)}
        for done, fut in enumerate(cf.as_completed(futures), 1):
            i = futures[fut]
            results[i] = fut.result()
            if progress:
                progress(done, len(todo), todo[i])
    return results


def _mean_sd(values: list[float]) -> tuple[float, float]:
    a = np.asarray(values, dtype=float)
    return float(a.mean()), float(a.std(ddof=1)) if len(a) > 1 else 0.0


def _curves(results: list[dict]) -> tuple[list[tuple], list[tuple]]:
    """Per-episode means and SDs over the runs of each (method, setting)."""
    agent_acc: dict[tuple, list[tuple]] = {}
    net_acc: dict[tuple, list[tuple]] = {}
    for res in results:
        t: Task = res["task"]
        if t.method in LEARNERS:
            for ep, phase, agent, *vals in res["agents"]:
                agent_acc.setdefault((t.method, t.setting, ep, phase, agent), []).append(vals)
        for ep, phase, *vals in res["network"]:
            net_acc.setdefault((t.method, t.setting, ep, phase), []).append(vals)
    agent_rows = []
    for key, vals in agent_acc.items():
        cols = list(zip(*vals, strict=True))
        agent_rows.append((*key, len(vals), *[x for c in cols for x in _mean_sd(list(c))]))
    net_rows = []
    for key, vals in net_acc.items():
        cols = list(zip(*vals, strict=True))
        net_rows.append((*key, len(vals), *[x for c in cols for x in _mean_sd(list(c))]))
    return agent_rows, net_rows


def t_quantile(df: int) -> float:
    """The 0.975 quantile of Student's t with ``df`` degrees of freedom (for a 95 % CI)."""
    from scipy import stats  # a dependency of scikit-learn (the baselines extra)

    return float(stats.t.ppf(0.975, df))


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
        m, sd = _mean_sd(v)
        half = t_quantile(len(v) - 1) * sd / math.sqrt(len(v)) if len(v) > 1 else math.nan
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
                f"| {LABEL[method]} | {setting} | {fmt(cols['placement_connected_fraction'], k, 100)} "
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
    m, sd = _mean_sd(d)
    return m, (t_quantile(len(d) - 1) * sd / math.sqrt(len(d)) if len(d) > 1 else math.nan)


#: The paper's orderings of % connected checked by :func:`orderings_markdown`: (a, b, what the
#: paper says of a - b, settings). ``above``: a connects more than b; ``close``: within
#: :data:`CLOSE_POINTS` of it.
ORDERINGS = (
    ("es", "dqlsi", "above", SETTINGS),
    ("dqlsi", "is_mozaffari", "above", SETTINGS),
    ("dqlsi", "is", "above", SETTINGS),
    ("dqlsi", "cql_centroid", "close", ("static",)),
    ("dqlsi", "cql", "close", ("static",)),
    ("dqlsi", "cql_centroid", "above", SETTINGS[1:]),
    ("dqlsi", "cql", "above", SETTINGS[1:]),
)
#: "Close" (the paper: CQL 89 % against DQLSI's 93 % in S): the paired 95 % CI of the difference
#: lies within this many percentage points of 0.
CLOSE_POINTS = 5.0


def _pp(x) -> str:
    if x is None:
        return ""
    return f"{100 * x[0]:+.1f} ± {100 * x[1]:.1f}" if not math.isnan(x[1]) else f"{100 * x[0]:+.1f}"


def _times(x) -> str:
    return "" if x is None else (f"{x[0]:.2f} ± {x[1]:.2f}" if not math.isnan(x[1]) else f"{x[0]:.2f}")


def shape_markdown(rows: list[dict], settings: Sequence[str] = SETTINGS) -> str:
    """The paper's expected shape, checked run by run (paired differences, 95 % CIs), for both
    variants of IS and CQL."""
    pairs = [("es", "dqlsi"), ("dqlsi", "is_mozaffari"), ("dqlsi", "is"), ("dqlsi", "cql_centroid"), ("dqlsi", "cql")]
    energies = ("es", "is_mozaffari", "is", "cql_centroid", "cql")
    lines = [
        "Paired by run (same seed, same devices), mean ± 95 % CI; percentage points of devices connected "
        "(at placement / time mean), and ratios of the energy to placement (ES: with its sweep).",
        "",
        "| setting | "
        + " | ".join(f"{LABEL[a]} − {LABEL[b]}" for a, b in pairs)
        + " | "
        + " | ".join(f"{LABEL[m]} / DQLSI energy" for m in energies)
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
    """Which of the paper's orderings (:data:`ORDERINGS`) hold, per variant and setting.

    Per setting, from the paired 95 % CI of a - b (percentage points; at placement / time mean):
    ``holds`` when the CI is on the paper's side (above 0, or within +-:data:`CLOSE_POINTS`),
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
            says = f"{LABEL[a]} {'>' if how == 'above' else '≈'} {LABEL[b]}"
            lines.append(f"| {says} | {len(cells)} | " + "; ".join(cells) + " |")
    return "\n".join(lines) + "\n"


@dataclass
class Report:
    """What :func:`reproduce` did."""

    out: Path
    tasks: int
    seconds: float
    files: list[Path] = field(default_factory=list)


def reproduce(
    out: str | Path,
    plan: Plan = Plan(),
    workers: int | None = None,
    scenarios: Path | None = None,
    progress: Callable[[int, int, Task], None] | None = None,
    figures: bool = True,
) -> Report:
    """Run a plan and write its results, table, curves, snapshot and figures to ``out``."""
    t0 = time.perf_counter()
    todo = tasks(plan, scenarios)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results = execute(todo, workers, run_task, progress)
    rows = [r["row"] for r in results]
    agent_rows, net_rows = _curves(results)
    snap_res = next((r for r in results if "snapshot" in r), None)
    snap = snap_res["snapshot"] if snap_res else []
    manifest = {
        "version": __version__,
        "plan": asdict(plan),
        "seeds": run_seeds(plan.master_seed, plan.runs),
        "snapshot_time_s": snapshot_time(_scenario(snap_res["task"]), plan.snapshot_time_s) if snap_res else None,
        "extra": [
            {"method": r["task"].method, "setting": r["task"].setting, "run": r["task"].run} | r["extra"]
            for r in results
            if r["extra"]
        ],
    }
    files = {
        "results.csv": csv_text(RESULT_COLUMNS, rows),
        "agent_curves.csv": csv_text(AGENT_CURVE_COLUMNS, agent_rows),
        "network_curves.csv": csv_text(NETWORK_CURVE_COLUMNS, net_rows),
        "snapshot.csv": csv_text(SNAPSHOT_COLUMNS, snap),
        "table.md": table_markdown(rows, plan) + "\n## The paper's shape\n\n" + shape_markdown(rows, plan.settings),
        "manifest.json": json_text(manifest),
    }
    written = []
    for name, text in files.items():
        write_atomic(out / name, text)
        written.append(out / name)
    if figures:
        from uavbs_des.plots import plot_all

        written.extend(plot_all(out))
    return Report(out, len(todo), time.perf_counter() - t0, written)


# --- calibration of gamma_th ---------------------------------------------------------------


def calibrate(
    thresholds_db: Sequence[float],
    runs: int = 20,
    master_seed: int = 0,
    episodes: int = 15,
    workers: int | None = None,
    scenarios: Path | None = None,
    overrides: Sequence[str] = (),
) -> list[dict[str, Any]]:
    """ES's connected fraction in the static setting for each gamma_th (dB).

    ES's sweep of the static setting is the same in every learning episode, and it ends within
    ``episodes`` learning episodes (checked), after which every evaluation episode holds the best
    combination; so a short run gives the evaluation of a full one.

    Returns:
        One row per (threshold, run): :data:`CALIBRATION_COLUMNS`.
    """
    folder = scenarios or scenario_dir()
    seeds = run_seeds(master_seed, runs)
    todo = [
        Task(
            "es",
            "static",
            r,
            seed,
            str(folder / "static.toml"),
            (f"channel.sinr_threshold_db={th!r}", f"learning.episodes={episodes}", *overrides),
        )
        for th in thresholds_db
        for r, seed in enumerate(seeds)
    ]
    results = execute(todo, workers, run_task)
    out = []
    for t, res in zip(todo, results, strict=True):
        extra = res["extra"]
        if extra.get("es_measured") != extra.get("es_combinations"):
            raise RuntimeError(f"ES sweep incomplete in {episodes} episodes; raise episodes")
        devices = _scenario(t)["devices.static"]
        out.append(
            {
                "sinr_threshold_db": float(t.overrides[0].split("=")[1]),
                "run": t.run,
                "seed": t.seed,
                "connected_fraction": res["row"]["connected_fraction"],
                "connected_steady": res["row"]["connected_steady"],
                "es_best_fraction": extra["es_best_value"] / devices,
            }
        )
    return out


def calibration_markdown(rows: list[dict[str, Any]]) -> str:
    """gamma_th vs ES's mean connected fractions (with 95 % CIs)."""
    by: dict[float, list[dict]] = {}
    for r in rows:
        by.setdefault(r["sinr_threshold_db"], []).append(r)
    lines = [
        "| gamma_th dB | runs | ES connected % (eval, time mean) | ES steady % | ES best combination % |",
        "|---|---|---|---|---|",
    ]
    for th in sorted(by):
        rs = by[th]
        cells = []
        for k in ("connected_fraction", "connected_steady", "es_best_fraction"):
            m, sd = _mean_sd([100 * r[k] for r in rs])
            h = t_quantile(len(rs) - 1) * sd / math.sqrt(len(rs)) if len(rs) > 1 else math.nan
            cells.append(f"{m:.1f} ± {h:.1f}")
        lines.append(f"| {th:g} | {len(rs)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_calibration(out: str | Path, rows: list[dict[str, Any]]) -> list[Path]:
    """``calibration.csv`` and ``calibration.md`` in ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_atomic(out / "calibration.csv", csv_text(CALIBRATION_COLUMNS, rows))
    write_atomic(out / "calibration.md", calibration_markdown(rows))
    return [out / "calibration.csv", out / "calibration.md"]


def plan_from_args(quick: bool, runs: int | None, episodes: int | None, master_seed: int, overrides: Sequence[str]):
    """The plan of the command line (``--quick`` preset, then explicit options)."""
    plan = QUICK if quick else Plan()
    plan = replace(plan, master_seed=master_seed, overrides=tuple(overrides))
    if runs is not None:
        plan = replace(plan, runs=runs)
    if episodes is not None:
        plan = replace(plan, episodes=episodes)
    return plan


def print_progress(done: int, total: int, task: Task) -> None:
    print(f"[{done}/{total}] {task.method} {task.setting} run {task.run}", file=sys.stderr, flush=True)


# --- command line: ``uavbs-des reproduce`` and ``uavbs-des plot`` ------------------------


def add_subcommands(sub: Any) -> None:
    """Add ``reproduce`` and ``plot`` to the CLI's subparsers."""
    r = sub.add_parser("reproduce", help="run DQLSI and the baselines on the five paper settings; table and figures")
    r.add_argument("--out", required=True, help="output folder")
    r.add_argument("--quick", action="store_true", help=f"{QUICK.runs} runs of {QUICK.episodes} episodes (minutes)")
    r.add_argument("--workers", type=int, help="local processes (default: every CPU; 0 or 1: in this process)")
    r.add_argument("--runs", type=int, help="runs per (method, setting) (default 20)")
    r.add_argument("--episodes", type=int, help="learning episodes per run (default 100)")
    r.add_argument("--master-seed", type=int, default=0, help="seed of every run's seed (default 0)")
    r.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a key in every run (repeatable)")
    r.add_argument(
        "--scenarios", metavar="DIR", help="folder of the five paper scenarios (default: the shipped ones, paper)"
    )
    r.add_argument(
        "--calibrate",
        metavar="DB,DB,...",
        help="instead: ES's connected fraction in the static setting for each gamma_th (calibration.csv/.md)",
    )
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    r.set_defaults(func=cmd_reproduce)
    p = sub.add_parser("plot", help="redraw the figures (and table.md) of a reproduction folder from its saved results")
    p.add_argument("dir", help="folder written by uavbs-des reproduce")
    p.set_defaults(func=cmd_plot)


def _check_args(args: Any) -> None:
    for name in ("workers", "runs", "episodes", "master_seed"):
        v = getattr(args, name)
        lo = 0 if name in ("workers", "master_seed") else 1
        if v is not None and v < lo:
            raise ScenarioError(f"--{name.replace('_', '-')}", None, f"must be an integer >= {lo}, got {v}")


def cmd_reproduce(args: Any) -> int:
    """``uavbs-des reproduce``: exit 0 when every file is written, 2 on bad input."""
    from uavbs_des import shipped
    from uavbs_des.models.baselines import MissingExtra, need_sklearn
    from uavbs_des.outdir import check_folder

    _check_args(args)
    check_folder(args.out)  # before any work: a file, or a place that cannot be written
    folder = scenario_dir()
    if args.scenarios:  # a folder, or the name of a shipped one (paper)
        given = Path(args.scenarios)
        folder = given if given.is_dir() else shipped.folder(args.scenarios) or given
    if not folder.is_dir():
        raise ScenarioError("--scenarios", None, f"{folder}: no such folder")
    try:
        need_sklearn()  # CQL's k-means; scipy (its dependency) gives the confidence intervals
    except MissingExtra as e:
        raise ScenarioError("reproduce", None, f"CQL {e}") from None
    progress = None if args.quiet else print_progress
    if args.calibrate:
        try:
            thresholds = [float(x) for x in args.calibrate.split(",") if x.strip()]
        except ValueError:
            raise ScenarioError(
                "--calibrate", None, f"expected numbers in dB, e.g. -3,-2,-1; got {args.calibrate!r}"
            ) from None
        if not thresholds:
            raise ScenarioError("--calibrate", None, "expected numbers in dB, e.g. -3,-2,-1")
        if not (folder / "static.toml").is_file():
            raise _missing(folder / "static.toml")
        load_scenario(folder / "static.toml", args.set or [])  # bad input fails before any run
        rows = calibrate(
            thresholds,
            args.runs or Plan().runs,
            args.master_seed,
            workers=args.workers,
            scenarios=folder,
            overrides=args.set or (),
        )
        write_calibration(args.out, rows)
        if not args.quiet:
            print(calibration_markdown(rows), end="")
        return 0
    plan = plan_from_args(args.quick, args.runs, args.episodes, args.master_seed, args.set or [])
    for key in ("learning.episodes", "learning.eval_episodes"):
        if any(o.split("=")[0].strip() == key for o in plan.overrides):
            raise ScenarioError("--set", key, "is set by the plan: use --episodes (or --quick)")
    for setting in plan.settings:  # bad input fails before any run
        path = folder / f"{setting}.toml"
        if not path.is_file():
            raise _missing(path)
        load_scenario(path, list(plan.overrides))
    report = reproduce(args.out, plan, args.workers, folder, progress)
    if not args.quiet:
        print(f"{report.tasks} runs in {report.seconds:.0f} s -> {report.out} (table.md, results.csv, figures/)")
    return 0


def cmd_plot(args: Any) -> int:
    """``uavbs-des plot DIR``: redraw the figures from DIR's saved results."""
    from uavbs_des.plots import plot_all

    folder = Path(args.dir)
    if not (folder / "results.csv").is_file():
        raise ScenarioError(str(folder), None, "no results.csv here: not a folder written by uavbs-des reproduce")
    from uavbs_des.outdir import check_folder

    check_folder(folder / "figures", "plot")  # before drawing: a folder that cannot be written
    files = plot_all(folder)
    if (folder / "manifest.json").is_file():
        rewrite_table(folder)
    print(f"{len(files)} figures -> {folder / 'figures'}; table.md")
    return 0


def rewrite_table(folder: str | Path) -> Path:
    """Write ``table.md`` again from ``results.csv`` and ``manifest.json`` (no simulation)."""
    import csv
    import json

    folder = Path(folder)
    with open(folder / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        r["run"] = int(r["run"])
    plan_d = json.loads((folder / "manifest.json").read_text())["plan"]
    plan = Plan(**{k: tuple(v) if isinstance(v, list) else v for k, v in plan_d.items()})
    text = table_markdown(rows, plan) + "\n## The paper's shape\n\n" + shape_markdown(rows, plan.settings)
    write_atomic(folder / "table.md", text)
    return folder / "table.md"
