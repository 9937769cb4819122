"""The communication study's outputs from its sweeps (scenarios/studies/comm_study.py): the cells'
table, the answers, the medium's table and the Pareto figures."""

from __future__ import annotations

import csv
import math
import sys
from pathlib import Path
from typing import Any

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from uavbs_des.io.results import csv_text  # noqa: E402
from uavbs_des.models.config import load_scenario  # noqa: E402
from uavbs_des.models.statistics import t_interval  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))  # its sibling comm_plan.py
from comm_plan import (  # noqa: E402
    BASELINES,
    CONFIRM_SEEDS,
    GENIE,
    HERE,
    NONE,
    SEEDS,
    SERIES,
    WITHIN,
    Cell,
    Diff,
    Plan,
    paired,
    setting_of,
)

# --- reading the sweeps ----------------------------------------------------------------------

CON, TIM = "placement_connected_fraction", "placement_time_s"


def load_cells(out: Path, p: Plan) -> None:
    """Fill every cell's ``data`` (column -> values over its successful seeds) from the sweeps."""
    for key, cells in p.cells.items():
        path = out / key / "results.csv"
        if not path.is_file():
            continue
        with open(path, newline="") as f:
            rows = [r for r in csv.DictReader(f) if r["status"] == "ok"]
        # From the setting's scenario (no point moves it), not the sweep file, whose scenario path
        # is that of the checkout that ran it.
        n_uavs = load_scenario(HERE / setting_of(key).scenario)["uavs.count"]
        for i, cell in enumerate(cells):
            rs = sorted((r for r in rows if int(r["point"]) == i), key=lambda r: int(r["seed"]))
            if not rs:
                continue
            d: dict[str, np.ndarray] = {}
            for c in rs[0]:
                try:
                    d[c] = np.array([float(r[c]) if r[c] != "" else math.nan for r in rs])
                except ValueError:  # a text column
                    continue
            d["energy_kj_per_agent"] = d["placement_energy_kj"] / n_uavs
            sent = np.where(d["messages_sent"] > 0, d["messages_sent"], math.nan)
            d["collided_per_frame"] = d["messages_collided"] / sent
            d["deferred_per_frame"] = d["messages_deferred"] / sent
            cell.data = d


def ref(cells: list[Cell], name: str) -> Cell:
    return next(c for c in cells if c.kind == "reference" and c.name == name)


def bits(cell: Cell) -> float:
    """Bits per agent per step of a cell: what it sends, and 0 for no communication (its copies
    are all lost: nothing reaches anyone, whatever the sender spent)."""
    if cell.kind == "reference" and cell.name == NONE:
        return 0.0
    return float(np.mean(cell.data["bits_per_agent_step"])) if cell.data else math.nan


def _fmt(m: float, h: float, digits: int) -> str:
    if not math.isfinite(m):
        return "n/a"
    return f"{m:.{digits}f} +- {h:.{digits}f}" if math.isfinite(h) else f"{m:.{digits}f}"


def _frames(x: np.ndarray | None) -> str:
    if x is None or not np.isfinite(x).any():
        return "n/a"
    return f"{np.nanmean(x):.3f}"


def cell_rows(p: Plan) -> list[dict[str, Any]]:
    """Every cell with its statistics (the rows of cells.csv and cells.md)."""
    out = []
    for key, cells in p.cells.items():
        genie, none = ref(cells, GENIE), ref(cells, NONE)
        for c in cells:
            if not c.data:
                out.append({"setting": key, "kind": c.kind, "name": c.name, "point": c.label, "seeds": 0})
                continue
            d = c.data
            con, tim, en = t_interval(d[CON]), t_interval(d[TIM]), t_interval(d["energy_kj_per_agent"])
            vg = paired(genie.data, d, CON) if genie.data and c is not genie else None
            vn = paired(none.data, d, CON) if none.data and c is not none else None
            tg = paired(genie.data, d, TIM) if genie.data and c is not genie else None
            out.append(
                {
                    "setting": key,
                    "kind": c.kind,
                    "name": c.name,
                    "point": c.label,
                    "seeds": len(d["seed"]),
                    "placed": con[2],
                    "connected": con[0],
                    "connected_ci": con[1],
                    "vs_genie": vg.mean if vg else math.nan,
                    "vs_genie_ci": vg.half if vg else math.nan,
                    "vs_none": vn.mean if vn else math.nan,
                    "vs_none_ci": vn.half if vn else math.nan,
                    "time_s": tim[0],
                    "time_ci": tim[1],
                    "time_vs_genie": tg.mean if tg else math.nan,
                    "time_vs_genie_ci": tg.half if tg else math.nan,
                    "energy_kj_per_agent": en[0],
                    "energy_ci": en[1],
                    "bits_per_agent_step": bits(c),
                    "collided_per_frame": float(np.nanmean(d["collided_per_frame"]))
                    if np.isfinite(d["collided_per_frame"]).any()
                    else math.nan,
                    "deferred_per_frame": float(np.nanmean(d["deferred_per_frame"]))
                    if np.isfinite(d["deferred_per_frame"]).any()
                    else math.nan,
                    "_vg": vg,
                    "_vn": vn,
                    "_tg": tg,
                }
            )
    return out


def cells_markdown(rows: list[dict[str, Any]]) -> str:
    head = (
        "| setting | point | seeds (placed) | connected at placement | vs genie | vs none | time to placement s "
        "| vs genie | energy/agent kJ | bits/agent/step | collided/frame | deferred/frame |\n|" + "---|" * 12 + "\n"
    )
    lines = []
    for r in rows:
        name = r["name"] if r["kind"] != "series" else f"{r['name']} {r['point']}"
        if not r["seeds"]:
            lines.append(f"| {r['setting']} | {name} | 0 | not run |" + " |" * 8)
            continue
        lines.append(
            f"| {r['setting']} | {name} | {r['seeds']} ({r['placed']}) | {_fmt(r['connected'], r['connected_ci'], 3)} "
            f"| {r['_vg'].text() if r['_vg'] else ''} | {r['_vn'].text() if r['_vn'] else ''} "
            f"| {_fmt(r['time_s'], r['time_ci'], 1)} | {r['_tg'].text(1) if r['_tg'] else ''} "
            f"| {_fmt(r['energy_kj_per_agent'], r['energy_ci'], 2)} | {r['bits_per_agent_step']:.1f} "
            f"| {_frames(np.array([r['collided_per_frame']]))} | {_frames(np.array([r['deferred_per_frame']]))} |"
        )
    return head + "\n".join(lines) + "\n"


def cells_csv(rows: list[dict[str, Any]]) -> str:
    cols = [k for k in rows[0] if not k.startswith("_")] if rows else []
    for r in rows:
        cols += [k for k in r if not k.startswith("_") and k not in cols]
    return csv_text(cols, ({k: ("" if _nan(r.get(k)) else r.get(k, "")) for k in cols} for r in rows))


def _nan(v: Any) -> bool:
    return isinstance(v, float) and math.isnan(v)


# --- the answers -----------------------------------------------------------------------------


def _effect(d: Diff, unit_scale: float, unit: str, digits: int) -> str:
    """'yes: +x +- h' when the interval excludes 0, else 'not resolved (...; MDE m)'."""
    if d.n == 0:
        return "n/a"
    if not math.isfinite(d.half):
        return f"{d.mean * unit_scale:+.{digits}f} {unit} (one seed: no interval)"
    if d.resolved:
        return f"**yes**: {d.text(digits, unit_scale)} {unit}"
    return f"not resolved: {d.text(digits, unit_scale)} {unit}; smallest resolvable {d.mde() * unit_scale:.{digits}f}"


def fewest_bits(cells: list[Cell]) -> str:
    """The fewest bits per agent per step whose connected fraction stays within 1 point of the
    genie: shown (the paired interval's lower end above -0.01), or else the candidates whose mean
    is within 1 point but not shown. No communication counts, at 0 bits."""
    genie = ref(cells, GENIE)
    if not genie.data:
        return "n/a"
    cands = [c for c in cells if c.data and c is not genie and (c.bits_axis or (c.kind == "reference"))]
    diffs = sorted(((bits(c), c, paired(genie.data, c.data, CON)) for c in cands), key=lambda t: t[0])
    g_bits = bits(genie)
    if not any(d.n for _, _, d in diffs):
        return "n/a (no run placed)"
    shown = [(b, c, d) for b, c, d in diffs if d.n > 1 and d.lower >= -WITHIN and b < g_bits]
    if shown:
        b, c, d = shown[0]
        return f"**{b:.1f}** bits ({_name(c)}; {d.text(3)} vs genie, at {g_bits:.0f} bits)"
    near = [(b, c, d) for b, c, d in diffs if d.n > 0 and d.mean >= -WITHIN and b < g_bits]
    if near:
        b, c, d = near[0]
        need = seeds_to_show(d)
        more = f"; about {need} seeds would show it" if need else ""
        return (
            f"none shown: fewest with the mean within 1 point {b:.1f} bits ({_name(c)}; {d.text(3)}), "
            f"its interval too wide to show it{more} (the genie: {g_bits:.0f} bits)"
        )
    return f"none: every cheaper point is more than 1 point below the genie ({g_bits:.0f} bits)"


def seeds_to_show(d: Diff, power: float = 0.8) -> int | None:
    """Seeds that would show (point - genie) within 1 point, with 80 % power, if its mean and SD
    are what these seeds measured: the lower end of the paired 95 % interval above -0.01 needs
    n >= ((z_0.975 + z_power) sd / (mean + 0.01))^2 (the normal approximation, rounded up)."""
    margin = d.mean + WITHIN
    if d.n < 2 or not (math.isfinite(d.sd) and margin > 0):
        return None
    from scipy import stats

    z = float(stats.norm.ppf(0.975) + stats.norm.ppf(power))
    return max(d.n, math.ceil((z * d.sd / margin) ** 2))


def _name(c: Cell) -> str:
    return "no communication" if c.kind == "reference" and c.name == NONE else f"{c.name} {c.label}"


def answers(p: Plan, seeds: int, quick: bool) -> str:
    """The answers table: per setting, whether communication changes placement (genie minus no
    communication, connected fraction in points and time to placement), the fewest bits within 1
    point of the genie, and DQLSI (genie) against ES and IS (Mozaffari), each paired by seed."""
    head = (
        "| setting | communication changes connected at placement? (genie - none, points) "
        "| and time to placement? (genie - none, s) | fewest bits/agent/step within 1 point of the genie "
        "| DQLSI - ES, connected (points) | DQLSI - IS (Mozaffari), connected (points) |\n|" + "---|" * 6 + "\n"
    )
    lines = []
    for key, cells in p.cells.items():
        genie, none = ref(cells, GENIE), ref(cells, NONE)
        if not (genie.data and none.data):
            lines.append(f"| {setting_of(key).title} | not run | | | | |")
            continue
        comm = _effect(paired(none.data, genie.data, CON), 100, "pt", 1)
        comm_t = _effect(paired(none.data, genie.data, TIM), 1, "s", 1)
        base = []
        for name in BASELINES:
            b = next((c for c in cells if c.kind == "baseline" and c.name == name), None)
            base.append(_effect(paired(b.data, genie.data, CON), 100, "pt", 1) if b and b.data else "not run here")
        lines.append(f"| {setting_of(key).title} | {comm} | {comm_t} | {fewest_bits(cells)} | {base[0]} | {base[1]} |")
    note = (
        f"Paired by seed over {seeds} seed{'s' if seeds != 1 else ''}; +- is the 95 % Student-t half-width of "
        'the paired difference; **yes** where it excludes 0. "Smallest resolvable" is the minimum detectable '
        "effect of that paired t test at 80 % power, (t_0.975 + t_0.80) x sd / sqrt(n), from the "
        'difference\'s own SD. "Within 1 point" is shown when the paired interval of (point - genie) '
        "stays above -0.01. No communication: every copy lost (bits counted as 0: nothing arrives)."
    )
    top = f"**QUICK RUN ({seeds} seeds): the study's shape, not its answers.**\n\n" if quick else ""
    return top + head + "\n".join(lines) + "\n\n" + note + "\n" + channel_table(p)


def channel_table(p: Plan) -> str:
    """The channel's series (the delay out of step and in lock step, the shared medium at N = 4,
    16, 64) against the genie, paired by seed: connected at placement and time to placement, the
    mean age of the scores the observations held, and the frames collided and deferred."""
    head = (
        "\n**The channel against the genie** (delay; N with contention on the shared medium):\n\n"
        "| setting | point | connected at placement, point - genie (points) | time to placement, point - genie (s) "
        "| score age s | collided/frame | deferred/frame |\n|" + "---|" * 7 + "\n"
    )
    lines = []
    for key, cells in p.cells.items():
        genie = ref(cells, GENIE)
        for c in cells:
            if c.kind != "series" or c.bits_axis or not (c.data and genie.data):
                continue
            age = t_interval(c.data["score_age_mean_s"]) if "score_age_mean_s" in c.data else (math.nan, math.nan, 0)
            con, tim = paired(genie.data, c.data, CON), paired(genie.data, c.data, TIM)
            lines.append(
                f"| {setting_of(key).title} | {c.name} {c.label} | {_effect(con, 100, 'pt', 1)} "
                f"| {_effect(tim, 1, 's', 1)} | {_fmt(age[0], age[1], 3)} "
                f"| {_frames(c.data['collided_per_frame'])} | {_frames(c.data['deferred_per_frame'])} |"
            )
    return head + "\n".join(lines) + "\n" if lines else ""


def _pool(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Two cells' data over disjoint seeds, as one (the columns both have; none if either has
    not run)."""
    return {k: np.concatenate([a[k], b[k]]) for k in a.keys() & b.keys()} if a and b else {}


def confirm_table(study: Plan, again: Plan) -> str:
    """Each confirmed comparison on the study's seeds and on the fresh ones, in the connected
    fraction (points) and the time to placement (s); confirmed where the fresh seeds resolve it
    with the study's sign."""
    head = (
        f"| setting | comparison | quantity | the study (seeds 0-{SEEDS - 1}) "
        f"| the confirmation (seeds {CONFIRM_SEEDS[0]}-{CONFIRM_SEEDS[-1]}) | confirmed? "
        f"| both, pooled ({SEEDS + len(CONFIRM_SEEDS)} seeds) | within 1 point of the genie, pooled? |\n|"
        + "---|" * 8
        + "\n"
    )
    lines = []
    for key, cells in again.cells.items():
        pairs = [(ref(cells, NONE), ref(cells, GENIE), "genie - none")]
        pairs += [(ref(cells, GENIE), c, f"{c.name} {c.label} - genie") for c in cells if c.kind == "series"]
        for a, b, what in pairs:
            sa = next(c for c in study.cells[key] if c.overrides == a.overrides)
            sb = next(c for c in study.cells[key] if c.overrides == b.overrides)
            for col, scale, unit in ((CON, 100, "pt"), (TIM, 1, "s")):
                d0, d1 = paired(sa.data, sb.data, col), paired(a.data, b.data, col)
                if not d0.resolved:
                    verdict = "(not resolved in the study)"
                elif d1.n == 0:
                    verdict = "not run"
                else:
                    verdict = "**yes**" if d1.resolved and d1.mean * d0.mean > 0 else "no"
                both = paired(_pool(sa.data, a.data), _pool(sb.data, b.data), col)
                within = ""
                if col == CON and b.kind == "series":
                    within = "**shown**" if both.n > 1 and both.lower >= -WITHIN else "not shown"
                lines.append(
                    f"| {setting_of(key).title} | {what} | {'connected' if col == CON else 'time'} "
                    f"| {d0.text(1, scale)} {unit} | {d1.text(1, scale)} {unit} | {verdict} "
                    f"| {both.text(1, scale)} {unit} | {within} |"
                )
    return head + "\n".join(lines) + "\n"


# --- figures ---------------------------------------------------------------------------------

COLOURS = {"every_k": "tab:blue", "on_change": "tab:orange", "quantised": "tab:green", "learned": "tab:purple"}


def pareto_figure(path: Path, p: Plan, col: str, ylabel: str, seeds: int, quick: bool) -> None:
    """Bits per agent per step against ``col``, one line per messaging policy (with its 95 %
    intervals), one panel per setting; the genie and no communication as horizontal lines."""
    keys = [k for k, cells in p.cells.items() if ref(cells, GENIE).data]
    if not keys:
        return
    ncols = min(3, len(keys))
    nrows = math.ceil(len(keys) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 3.4 * nrows), layout="constrained", squeeze=False)
    for ax, key in zip(axes.flat, keys, strict=False):
        cells = p.cells[key]
        genie, none = ref(cells, GENIE), ref(cells, NONE)
        for c, style, label in ((genie, "-", "genie (perfect, instant)"), (none, "--", "no communication")):
            m, h, _ = t_interval(c.data[col]) if c.data else (math.nan, math.nan, 0)
            colour = "black" if c is genie else "tab:red"
            ax.axhline(m, color=colour, ls=style, lw=1, label=label)
            if math.isfinite(h):
                ax.axhspan(m - h, m + h, color=colour, alpha=0.08, lw=0)
        g_bits = bits(genie)
        ax.plot([g_bits], [t_interval(genie.data[col])[0]], "k*", ms=9)
        means = [t_interval(c.data[col])[:2] for c in cells if c.data and c.kind != "baseline"]
        for series in SERIES:
            pts = [c for c in cells if c.kind == "series" and c.name == series.name and c.bits_axis and c.data]
            if not pts:
                continue
            if series.with_genie:
                pts = [genie, *pts]
            pts = sorted(pts, key=bits)
            x = [bits(c) for c in pts]
            mh = [t_interval(c.data[col])[:2] for c in pts]
            colour = COLOURS.get(series.name)
            ax.errorbar(x, [m for m, _ in mh], yerr=[0 if not math.isfinite(h) else h for _, h in mh], fmt="o-",
                        color=colour, ms=4, capsize=2, label=series.name)  # fmt: skip
        # The axis spans the intervals; a quick run's (one degree of freedom) may reach far
        # beyond the means, or beyond what the quantity can be: it spans the means only.
        means = [(m, 0.0 if quick or not math.isfinite(h) else h) for m, h in means if math.isfinite(m)]
        if means:
            lo, hi = min(m - h for m, h in means), max(m + h for m, h in means)
            pad = max(0.05 * (hi - lo), 0.01 * abs(hi) or 0.01)
            top = 1.0 if col == CON else math.inf
            ax.set_ylim(max(lo - pad, 0.0), min(hi + pad, top))
        ax.set_xscale("log")
        ax.xaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel("bits per agent per step (sent)")
        ax.set_ylabel(ylabel)
        ax.set_title(setting_of(key).title, fontsize=9)
        ax.grid(alpha=0.3, which="both")
    for ax in list(axes.flat)[len(keys) :]:
        ax.axis("off")
    # One legend for every panel, below them (inside a panel it hid the points).
    entries = {}
    for ax in axes.flat:
        for h, label in zip(*ax.get_legend_handles_labels(), strict=True):
            entries.setdefault(label, h)
    fig.legend(entries.values(), entries.keys(), loc="outside lower center", ncols=len(entries), fontsize=8)
    n = f"{seeds} seed{'s' if seeds != 1 else ''}"
    kind = f"QUICK RUN, {n}: shape only" if quick else n
    fig.suptitle(f"Bits against {ylabel.split(' (')[0]} (mean and 95 % CI; {kind})", fontsize=10)
    fig.savefig(path, dpi=90)
    plt.close(fig)
