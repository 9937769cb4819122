"""The tables and figures of benchmarks/bench_marl.py from its rows: the summary (each method
against DQLSI and the best trivial baseline, paired by seed), the learning curves' plateaus,
the figures. Imported by bench_marl.py (it re-exports these names)."""

from __future__ import annotations

import csv
import io
import itertools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from uavbs_des.models.statistics import t_interval

#: The columns of curves.csv.
COLUMNS = (
    "scenario",
    "method",
    "seed",
    "layout",
    "kind",
    "point",
    "agent_steps",
    "decisions",
    "cpu_s",
    "episodes",
    "placed",
    "placement_connected_fraction",
    "placement_energy_kj",
)


# --- outputs -------------------------------------------------------------------------------------


def method_label(method: str, reward: str) -> str:
    """The method's name in curves.csv: ``ippo`` with Eq. 8, ``ippo+level`` with the level
    reward; DQLSI always learns with Eq. 8 (its paper's reward)."""
    return method if method == "dqlsi" or reward == "eq8" else f"{method}+{reward}"


def run_key(row: dict[str, Any]) -> tuple[str, int, str, str]:
    """(scenario, seed, method, layout) of a curve row."""
    return row["scenario"], int(row["seed"]), row["method"], row["layout"]


def typed(row: dict[str, str]) -> dict[str, Any]:
    """A row of curves.csv with its numbers as numbers."""
    ints = ("seed", "point", "agent_steps", "decisions", "episodes", "placed")
    floats = ("cpu_s", "placement_connected_fraction", "placement_energy_kj")
    return row | {k: int(row[k]) for k in ints} | {k: float(row[k]) for k in floats}


def csv_text(rows: Sequence[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{r[k]:.6g}" if isinstance(r[k], float) else r[k]) for k in COLUMNS})
    return buf.getvalue()


def smooth(y: np.ndarray, window: int) -> np.ndarray:
    """Running mean over ``window`` points (NaNs skipped), the same length."""
    out = np.full(len(y), np.nan)
    for i in range(len(y)):
        part = y[max(0, i - window + 1) : i + 1]
        part = part[~np.isnan(part)]
        if len(part):
            out[i] = part.mean()
    return out


#: "Near its final level": the running mean of a run's learning curve (the figure's) within 2
#: points of the mean over the last fifth of its training rows.
PLATEAU_TOLERANCE = 0.02
#: "Levelled off" (a plateau): over the seeds, the last fifth's mean rises less than 1 point above the
#: fifth before it -- the upper end of the 95 % interval of the mean rise is below this; "still rising"
#: when its lower end is above 0 (:func:`plateau_verdict`).
PLATEAU_RISE = 0.01


def plateau(train: Sequence[dict[str, Any]], window: int) -> tuple[float, int, float]:
    """(final level, decisions, CPU s) of one run's learning curve: the level is the mean of the
    running mean over its last fifth; the first row within PLATEAU_TOLERANCE of it gives the
    decisions and CPU time to come near it. Whether the curve has levelled off there is
    :func:`last_rise`'s question."""
    y = smooth(np.array([r["placement_connected_fraction"] for r in train], dtype=float), window)
    level = float(np.nanmean(y[-max(1, len(y) // 5) :]))
    i = int(np.argmax(y >= level - PLATEAU_TOLERANCE))
    return level, int(train[i]["decisions"]), float(train[i]["cpu_s"])


def last_rise(train: Sequence[dict[str, Any]], window: int) -> float:
    """How much the running mean of a learning curve rose over its last fifth: the mean of its
    last fifth minus that of the fifth before (fraction; NaN with fewer than 5 rows)."""
    y = smooth(np.array([r["placement_connected_fraction"] for r in train], dtype=float), window)
    k = len(y) // 5
    if k < 1:
        return math.nan
    return float(np.nanmean(y[-k:]) - np.nanmean(y[-2 * k : -k]))


def plateau_verdict(rises: Sequence[float]) -> str:
    """Whether a method's curves have levelled off, from their :func:`last_rise` over the seeds:
    ``levelled`` when the 95 % Student-t interval of the mean rise lies below PLATEAU_RISE,
    ``still rising`` when it lies above 0, else ``open``; ``?`` below two seeds."""
    mean, h, n = t_interval(rises)
    if n < 2 or math.isnan(h):
        return "?"
    if mean + h < PLATEAU_RISE:
        return "levelled"
    return "still rising" if mean - h > 0 else "open"


def mean_ci(x: Sequence[float], digits: int = 3, signed: bool = False) -> str:
    """'mean +- 95 % Student-t half-width' over the finite values."""
    mean, h, n = t_interval(x)
    sign = "+" if signed else ""
    if n == 0:
        return "n/a"
    if n == 1:
        return f"{mean:{sign}.{digits}f}"
    return f"{mean:{sign}.{digits}f} +- {h:.{digits}f}"


def paired_points(rows: Sequence[dict[str, Any]], scenario: str, method: str, kind: str = "eval") -> dict[int, float]:
    """Per seed of ``method`` on ``scenario``: its ``kind`` evaluation (``eval``: greedy,
    ``eval_sampled``) minus DQLSI's greedy one on the same seed, in points of connected
    fraction at placement; seeds without a DQLSI run are left out."""
    con = "placement_connected_fraction"
    base = {
        r["seed"]: r[con] for r in rows if r["scenario"] == scenario and r["method"] == "dqlsi" and r["kind"] == "eval"
    }
    return {
        r["seed"]: 100 * (r[con] - base[r["seed"]])
        for r in rows
        if r["scenario"] == scenario and r["method"] == method and r["kind"] == kind and r["seed"] in base
    }


#: The trivial baselines shown beside the methods (uavbs_des.trivial), in their order.
TRIVIAL_SHOWN = ("forward", "hover", "random", "best_constant")


def trivial_label(name: str, best: str) -> str:
    """A trivial baseline's name in the tables and figures."""
    const = best.removeprefix("constant_")
    return f"best constant ({const})" if name == "best_constant" else name


def best_trivial(trivial: Sequence[Any], scenario: str) -> tuple[str, dict[int, float]]:
    """The best trivial baseline of ``scenario`` (uavbs_des.trivial.best_baseline): its label and
    its connected fraction at placement per seed; ("", {}) without trivial outcomes."""
    from uavbs_des.trivial import best_baseline

    if not any(o.scenario == scenario for o in trivial):
        return "", {}
    name, per_seed = best_baseline(trivial, scenario)
    return ("random" if name == "random" else f"best constant ({name.removeprefix('constant_')})"), per_seed


def summary_markdown(rows: Sequence[dict[str, Any]], trivial: Sequence[Any] = ()) -> str:
    """Per scenario and method, over its seeds: the greedy evaluation (connected fraction at
    placement, and minus DQLSI's and minus the best trivial baseline's on the same seed, in
    points), the sampled one (MARL methods), the energy to placement, the learning curve's final
    level (its last fifth), how much it still rose over that fifth and whether it had levelled
    off (:func:`plateau_verdict`), the decisions and CPU time to come within 2 points of that
    level (medians over the seeds), and what a run cost. ``trivial``: outcomes of :mod:`uavbs_des.trivial` on the
    same scenarios and seeds; the trivial baselines get rows of their own."""
    from uavbs_des.trivial import best_constant, named

    head = (
        "| scenario | method | seeds | greedy: connected at placement | greedy - DQLSI, paired (points) "
        "| greedy - best trivial, paired (points) "
        "| sampled actions: connected | greedy: energy to placement (kJ) | learning curve: last fifth (exploring) "
        "| last fifth minus the fifth before (points; levelled: below "
        f"{100 * PLATEAU_RISE:g}, rising: above 0, at 95 %) "
        "| decisions to within 2 points of it (median) | CPU s to it (median) | decisions / CPU s per run |\n|"
        + "---|" * 13
        + "\n"
    )
    con = "placement_connected_fraction"
    out = []
    for scen in sorted({r["scenario"] for r in rows} | {o.scenario for o in trivial}):
        here = [r for r in rows if r["scenario"] == scen]
        top, base = best_trivial(trivial, scen)
        dq = {r["seed"]: r[con] for r in here if r["method"] == "dqlsi" and r["kind"] == "eval"}

        def pick(method: str, kind: str, here: list[dict[str, Any]] = here) -> dict[int, dict[str, Any]]:
            return {r["seed"]: r for r in here if r["method"] == method and r["kind"] == kind}

        for m in sorted({r["method"] for r in here}, key=lambda m: (m != "dqlsi", m)):
            ev, sampled = pick(m, "eval"), pick(m, "eval_sampled")
            seeds = sorted(ev)
            diff = [d for _, d in sorted(paired_points(here, scen, m).items())] if m != "dqlsi" else []
            vs_trivial = list(_paired({s: ev[s][con] for s in seeds}, base).values())
            train = [[r for r in here if r["method"] == m and r["seed"] == s and r["kind"] == "train"] for s in seeds]
            window = 5 if m == "dqlsi" else 3
            plats = [plateau(t, window) for t in train]
            rises = [last_rise(t, window) for t in train]
            rise = f"{mean_ci([100 * r for r in rises], 1, signed=True)}: {plateau_verdict(rises)}"
            out.append(
                f"| {scen} | {m} | {len(seeds)} | {mean_ci([ev[s][con] for s in seeds])} "
                f"| {mean_ci(diff, 1, signed=True) if diff else ''} "
                f"| {mean_ci(vs_trivial, 1, signed=True) if vs_trivial else ''} "
                f"| {mean_ci([sampled[s][con] for s in seeds if s in sampled]) if sampled else ''} "
                f"| {mean_ci([ev[s]['placement_energy_kj'] for s in seeds], 1)} "
                f"| {mean_ci([p[0] for p in plats])} | {rise} "
                f"| {np.median([p[1] for p in plats]):,.0f} "
                f"| {np.median([p[2] for p in plats]):.1f} "
                f"| {np.mean([ev[s]['decisions'] for s in seeds]):,.0f} "
                f"/ {np.mean([ev[s]['cpu_s'] for s in seeds]):.1f} |"
            )
        if not any(o.scenario == scen for o in trivial):
            continue
        best = best_constant(trivial, scen)
        shown = named([o for o in trivial if o.scenario == scen])
        for name in TRIVIAL_SHOWN:
            per = {o.seed: o for o in shown if o.policy == name}
            seeds = sorted(per)
            cf = {s: per[s].placement_connected_fraction for s in seeds}
            vs_dq = list(_paired(cf, dq).values())
            vs_top = list(_paired(cf, base).values())
            out.append(
                f"| {scen} | trivial: {trivial_label(name, best)} | {len(seeds)} | {mean_ci(list(cf.values()))} "
                f"| {mean_ci(vs_dq, 1, signed=True) if vs_dq else ''} "
                f"| {mean_ci(vs_top, 1, signed=True) if vs_top else ''} "
                f"|  | {mean_ci([per[s].placement_energy_kj for s in seeds], 1)} |  |  |  |  |  |"
            )
    note = ""
    if trivial:
        note = (
            "\nTrivial baselines (uavbs_des.trivial): every UAV forward, hovering where it started, uniformly random "
            "among the actions its mask allows, or the constant action with the highest mean here (chosen on these "
            "seeds); each on the seed's devices, the env as it is (the goal terminates), 5 episodes a seed. "
            '"best trivial" is the best of them by mean, each method read against it on the same seeds.\n'
        )
    return head + "\n".join(out) + "\n" + note


def _paired(method: dict[int, float], base: dict[int, float]) -> dict[int, float]:
    """``method`` minus ``base`` per seed both have, in points (uavbs_des.trivial.paired)."""
    from uavbs_des.trivial import paired

    return paired(method, base)


def figure_png(rows: Sequence[dict[str, Any]], trivial: Sequence[Any] = ()) -> bytes:
    """Rows: connected fraction at placement, energy to placement; columns: each scenario
    against decisions and against CPU time. One line per (method, seed); DQLSI smoothed over 5
    episodes, the MARL methods over 3 batches; the greedy evaluation as a marker at the end; the
    best trivial baseline's mean over the seeds (``trivial``, uavbs_des.trivial) as a dashed
    horizontal line, uniform random's as a dotted one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    scenarios = sorted({r["scenario"] for r in rows})
    methods = sorted({r["method"] for r in rows})
    colours = dict(zip(methods, plt.rcParams["axes.prop_cycle"].by_key()["color"], strict=False))
    fig, axes = plt.subplots(2, 2 * len(scenarios), figsize=(5.2 * 2 * len(scenarios), 7.5), squeeze=False)
    metrics = (("placement_connected_fraction", "connected fraction at placement"),
               ("placement_energy_kj", "energy to placement (kJ, all UAVs)"))  # fmt: skip
    for si, scen in enumerate(scenarios):
        for xi, (xkey, xlabel) in enumerate((("decisions", "agent decisions"), ("cpu_s", "CPU time (s)"))):
            for mi, (ykey, ylabel) in enumerate(metrics):
                ax = axes[mi, 2 * si + xi]
                for (m, s), group in itertools.groupby(
                    sorted((r for r in rows if r["scenario"] == scen), key=lambda r: (r["method"], r["seed"])),
                    key=lambda r: (r["method"], r["seed"]),
                ):
                    group = list(group)
                    train = [r for r in group if r["kind"] == "train"]
                    ev = [r for r in group if r["kind"] == "eval"]
                    x = np.array([r[xkey] for r in train], dtype=float)
                    y = smooth(np.array([r[ykey] for r in train], dtype=float), 5 if m == "dqlsi" else 3)
                    ax.plot(
                        x,
                        y,
                        color=colours[m],
                        lw=1.2,
                        alpha=0.85,
                        label=m if s == min(r["seed"] for r in group) else None,
                    )
                    for r in ev:
                        ax.plot(r[xkey], r[ykey], marker="*", ms=11, color=colours[m], ls="none")
                    for r in (r for r in group if r["kind"] == "eval_sampled"):
                        ax.plot(r[xkey], r[ykey], marker="o", ms=7, mfc="none", color=colours[m], ls="none")
                top, base = best_trivial(trivial, scen)
                rand = [o.placement_connected_fraction for o in trivial if o.scenario == scen and o.policy == "random"]
                if mi == 0 and base:
                    ax.axhline(float(np.nanmean(list(base.values()))), color="black", ls="--", lw=1.0,
                               label=f"trivial: {top}")  # fmt: skip
                if mi == 0 and rand and top != "random":
                    ax.axhline(float(np.nanmean(rand)), color="grey", ls=":", lw=1.0, label="trivial: random")
                ax.set_xscale("log")
                ax.xaxis.set_minor_formatter(NullFormatter())  # decades only: the minor labels overlap
                ax.set_xlabel(xlabel)
                ax.set_ylabel(ylabel)
                ax.set_title(f"{scen}", fontsize=10)
                ax.grid(alpha=0.3)
                if mi == 0:
                    ax.set_ylim(0, 1)
    uniq: dict[str, Any] = {}
    for ax in axes[0]:  # every scenario's best trivial baseline may differ
        handles, labels = ax.get_legend_handles_labels()
        uniq |= {lab: h for lab, h in zip(labels, handles, strict=True) if lab not in uniq}
    fig.legend(uniq.values(), uniq.keys(), loc="upper center", ncol=min(len(uniq), 7), frameon=False)
    fig.text(0.5, 0.005, "lines: learning (exploring) episodes, running mean; stars: greedy evaluation after learning; "
             "circles: sampled actions (MARL methods); dashed/dotted: trivial baselines' means over the seeds",
             ha="center", fontsize=9, wrap=True)  # fmt: skip
    fig.tight_layout(rect=(0, 0.02, 1, 0.95))
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    plt.close(fig)
    return buf.getvalue()


#: The margin of "within 2 points of DQLSI" (points of connected fraction at placement).
MARGIN_POINTS = 2.0


def paired_png(rows: Sequence[dict[str, Any]], trivial: Sequence[Any] = ()) -> bytes:
    """:func:`paired_figure` as PNG bytes."""
    import matplotlib.pyplot as plt

    fig = paired_figure(rows, trivial)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    plt.close(fig)
    return buf.getvalue()


def paired_figure(rows: Sequence[dict[str, Any]], trivial: Sequence[Any] = ()):
    """One panel per scenario: for each MARL method, its greedy (filled) and sampled (hollow)
    evaluation minus DQLSI's greedy one, seed by seed (points), with the mean and its 95 %
    Student-t interval (bars; the numbers under the method), against 0 and the margin
    -MARGIN_POINTS; with ``trivial`` (uavbs_des.trivial), the best trivial baseline minus DQLSI
    the same way, in a column of its own (grey). The y range is the seeds' (an interval of few
    seeds may run off it). The caption is wrapped to the figure's width."""
    import textwrap

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenarios = sorted({r["scenario"] for r in rows})
    methods = sorted({r["method"] for r in rows} - {"dqlsi"})
    palette = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    colours = dict(zip(sorted({r["method"] for r in rows}), palette, strict=False))
    columns = methods + (["trivial"] if trivial else [])
    colours["trivial"] = "grey"
    width = max(6.0, 1.0 + 2.2 * max(1, len(columns)) * len(scenarios))
    fig, axes = plt.subplots(1, len(scenarios), figsize=(width, 5.0), squeeze=False, sharey=True)
    lowest, highest = -MARGIN_POINTS, 0.0
    for ax, scen in zip(axes[0], scenarios, strict=True):
        ticks = []
        top, base = best_trivial(trivial, scen)
        dq = {r["seed"]: r["placement_connected_fraction"] for r in rows
              if r["scenario"] == scen and r["method"] == "dqlsi" and r["kind"] == "eval"}  # fmt: skip
        for mi, m in enumerate(columns):
            label = [f"trivial: {top}" if m == "trivial" else m]
            for ki, (kind, name) in enumerate((("eval", "greedy"), ("eval_sampled", "sampled"))):
                if m == "trivial":
                    v = np.array(list(_paired(base, dq).values()) if kind == "eval" else [])
                else:
                    v = np.array(list(paired_points(rows, scen, m, kind).values()))
                if not len(v):
                    continue
                lowest, highest = min(lowest, float(v.min())), max(highest, float(v.max()))
                x0 = mi + (ki - 0.5) * 0.4
                spread = np.linspace(-0.1, 0.1, len(v)) if len(v) > 1 else np.zeros(1)
                fill = colours[m] if kind == "eval" else "none"
                ax.plot(x0 + spread, v, "o", ms=4.5, color=colours[m], mfc=fill, alpha=0.8)
                mean, h, n = t_interval(v)
                ax.errorbar(x0 + 0.16, mean, yerr=None if math.isnan(h) else h, fmt="_", ms=12, color="black",
                            capsize=4, lw=1.4)  # fmt: skip
                label.append(f"{name}: {mean:+.1f}" + ("" if math.isnan(h) else f" +- {h:.1f}") + f" ({n})")
            ticks.append("\n".join(label))
        ax.axhline(0.0, color="grey", lw=0.8)
        ax.axhline(-MARGIN_POINTS, color="black", lw=0.8, ls="--")
        ax.set_xticks(range(len(columns)), ticks, fontsize=8)
        ax.set_xlim(-0.6, len(columns) - 0.4)
        ax.set_title(scen, fontsize=10)
        ax.grid(alpha=0.3, axis="y")
    axes[0, 0].set_ylim(lowest - 3.0, highest + 3.0)
    axes[0, 0].set_ylabel("minus DQLSI on the same seed\n(points of connected fraction at placement)")
    caption = (
        "filled: greedy (the declared evaluation); hollow: sampled actions; bars: mean and 95 % "
        f"Student-t interval (seeds); dashed: -{MARGIN_POINTS:g} points"
        + ("; grey: the best trivial baseline (no learning) minus DQLSI" if trivial else "")
    )
    lines = textwrap.wrap(caption, width=int(width * 15))  # about 15 characters an inch at 8 pt
    fig.text(0.5, 0.01, "\n".join(lines), ha="center", va="bottom", fontsize=8)
    fig.tight_layout(rect=(0, 0.02 + 0.035 * len(lines), 1, 1))
    return fig
