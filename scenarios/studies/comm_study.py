"""Where communication matters: the study of the paper's open questions (docs/STUDY-COMM.md).

    python scenarios/studies/comm_study.py [--out runs/comm_study] [--workers 2]
        [--scheduler tcp://HOST:8786] [--quick] [--settings a,b] [--set KEY=VALUE ...]
        [--figures DIR] [--doc docs/STUDY-COMM.md] [--no-run] [--plan] [--confirm]

The study is the definition below: **settings** (a shipped scenario each, under
``scenarios/studies/``), the two **references** run at every setting (no communication at all,
and the paper's genie: perfect, instant broadcasts), the **series** of points read against them
(a messaging policy at several bit budgets, the delay with agents out of step, ...), and the
**baselines** (ES and IS (Mozaffari)) at the settings of the first question. A new knob is a new
point of a series, or a new series; a new setting is one line. Every point must validate at every
setting it runs at, before anything runs.

Each setting is one sweep (``OUT/<setting>/sweep.toml``, written by this script and readable by
``uavbs-des sweep``) run on the sweep engine (uavbs_des/experiments/sweep.py): every run is
written at once, so a killed study started again resumes, and ``--scheduler`` runs it on a Dask
cluster unchanged. Every point of a setting runs the same seeds, and a seed places the same
devices at every point of its setting, so every comparison is **paired by seed**.

Then it writes, from the sweeps' ``results.csv``:

* ``OUT/cells.csv`` and ``OUT/cells.md``: per cell (setting x point) the connected fraction at
  placement, the time and the energy per agent to placement (mean and 95 % Student-t interval),
  the paired differences from the genie and from no communication, bits per agent per step,
  and the frames collided and deferred (per frame sent; 0 on the ideal link, "n/a" where no frame was sent);
* ``OUT/answers.md``: the answers table (docs/STUDY-COMM.md's top), see :func:`answers`;
* ``FIGURES/comm_study_pareto_connected.png`` and ``..._time.png``: bits per agent per step
  against the connected fraction and the time to placement, one line per messaging policy, one
  panel per setting, the two references as horizontal lines.

``--quick`` runs the 4-UAV settings' cells and the 16-UAV setting's references on
``QUICK_SEEDS`` seeds (the first of the full study's, so a full study started in the same folder
reuses them) and marks every output as a quick run: it shows the study's shape, never its
answers. ``--doc`` writes the answers and the cells (or, with ``--quick``,
the quick run's answers) between the markers of docs/STUDY-COMM.md; ``--confirm`` runs
``CONFIRM``'s points on fresh seeds and writes their comparison (OUT/confirm.md, and the
``confirm`` markers).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from uavbs_des.experiments.sweep import load_sweep, run_sweep  # noqa: E402
from uavbs_des.io.results import csv_text, write_atomic  # noqa: E402
from uavbs_des.models.config import ScenarioError, load_scenario, parse_overrides  # noqa: E402
from uavbs_des.models.statistics import mde, t_interval  # noqa: E402

HERE = Path(__file__).resolve().parent

# --- the study -------------------------------------------------------------------------------

#: Seeds of the full study (0..15): the issue's minimum, paired by seed.
SEEDS = 16
#: Seeds of --quick (0, 1): the fewest that give a paired interval (df = 1, so a wide one): the
#: shape, never the answers.
QUICK_SEEDS = 2
#: What --quick leaves out, to stay within 5 minutes on 2 cores: the scale settings' series (a
#: run costs about 3.4 CPU-s at 16 UAVs and 34 at 64, against 1.5-2.2 at 4 UAVs, in the full
#: study); the 16-UAV references stay, so that the quick run still reads communication at scale.
#: docs/STUDY-COMM.md, "Cost".
QUICK_ONLY_REFERENCES = ("n16",)
QUICK_LEAVES_OUT = ("n64",)
#: Applied to every run: the paper's training, restated so that the study says what it trains
#: (100 learning episodes, then 5 greedy evaluation episodes whose means are reported).
COMMON = {"learning.episodes": 100, "learning.eval_episodes": 5}
#: "Within 1 point of the genie": the connected fraction at placement, 0.01.
WITHIN = 0.01
#: The confirmation (--confirm): what the full study found, run again on fresh seeds (16..31,
#: none of the study's), so that a "yes" picked among about a hundred comparisons is tested where
#: it was not picked. Declared on 2026-12-24 from the study's first full run, before these seeds
#: ran: at the hot spots, the two policy points furthest above the genie (every_k 2 and 8); at 16
#: UAVs, communication's effect on placement (genie - none, the study's headline) and the two
#: points whose means are within 1 point of the genie but whose 16 seeds could not show it
#: (quantised 8, about 29 seeds needed; on_change 1, about 39), read on the 32 seeds pooled.
#: The references run too, so that each point is read against its own seeds' genie.
CONFIRM_SEEDS = tuple(range(SEEDS, 2 * SEEDS))
CONFIRM = {"hotspots": ("every_k/2", "every_k/8"), "n16": ("quantised/8", "on_change/1")}


@dataclass(frozen=True)
class Setting:
    """One setting: a shipped scenario, the question it serves, whether the baselines run there.

    Attributes:
        key: Short name (the output folder).
        title: What it is, for tables and panels.
        scenario: The scenario file, relative to this folder.
        question: ``paper``, ``distribution``, ``mobility``, ``timing``, ``scale`` or ``medium``.
        baselines: Run ES and IS (Mozaffari) here (the first question's settings).
        series: What runs here of the series whose ``settings`` admit it: ``"name"`` (every point
            of that series) or ``"name/label"`` (that point); None: all of them.
    """

    key: str
    title: str
    scenario: str
    question: str
    baselines: bool = False
    series: tuple[str, ...] | None = None


#: At the settings of the first question (distributions, mobility), one policy's line of bit
#: budgets; the others (10 cells x 16 seeds x 4 settings) go to the settings of the second
#: question (the paper's, out of step, 16 UAVs). Planned from costs measured on a loaded machine
#: (25 min on 2 cores); on an idle one they would add about 10 min (docs/STUDY-COMM.md, "Cost").
FIRST_QUESTION = ("every_k",)

SETTINGS = (
    Setting("paper", "4 UAVs, dynamic even, RW (the paper's)", "../paper/dynamic_even_rw.toml", "paper", True),
    Setting("hotspots", "static hot spots", "hotspots.toml", "distribution", True, FIRST_QUESTION),
    Setting("uneven_loads", "uneven loads, RW", "uneven_loads.toml", "distribution", True, FIRST_QUESTION),
    Setting("random_waypoint", "random waypoint", "random_waypoint.toml", "mobility", True, FIRST_QUESTION),
    Setting("gauss_markov", "Gauss-Markov", "gauss_markov.toml", "mobility", True, FIRST_QUESTION),
    Setting("out_of_step", "agents out of step", "out_of_step.toml", "timing"),
    # DQLSI beyond four UAVs (docs/SCALE.md): the paper's density over 4 and 16 km^2, the grid
    # start and the settings under which it was shown to place, a broadcast range of a few
    # cells (600 m: the 4 grid neighbours at 500 m; 1000 m: about 12), each value's reason in the
    # file. The scale study's files themselves, so that both studies read the same setting.
    Setting("n16", "16 UAVs, 4 km^2, range 600 m", "../scale/n16.toml", "scale"),
    # 64 UAVs cost about 34 CPU-s a run, 20 times a 4-UAV run: the references run there, and N with
    # contention on the slowest radio (802.15.4, the most airtime per frame), not the policies' bit
    # budgets (docs/STUDY-COMM.md, "Cost").
    Setting(
        "n64", "64 UAVs, 16 km^2, range 1000 m", "../scale/n64.toml", "scale", series=("shared medium/802.15.4 CSMA",)
    ),  # fmt: skip
)

#: The references, run at every setting. The genie is the setting as shipped: the paper's
#: perfect, instant broadcast every decision. No communication: every copy is lost (the
#: neighbour distances are still sensed, as in the paper: sensing is not communication).
GENIE, NONE = "genie", "none"
REFERENCES = {GENIE: {}, NONE: {"broadcast.loss_probability": 1.0}}

#: The baselines of the first question, at the settings that ask it.
BASELINES = {"ES": {"method": "es"}, "IS (Mozaffari)": {"method": "is_mozaffari"}}

#: A shared medium at real UAV radios' rates and headers (issue 21: broadcast.link_model =
#: "shared"), so that N and E cost airtime and collisions:
#: * IEEE Std 802.11-2016, Clause 17 (OFDM PHY): broadcasts go at the 6 Mbit/s basic rate; a
#:   frame carries a 24-byte MAC header and a 4-byte FCS (224 bits), the 16 us preamble and 4 us
#:   SIGNAL field (20 us: 120 bit times at 6 Mbit/s) and 22 SERVICE and tail bits: 366 bits over
#:   E; carrier sense with a 9 us slot and CWmin + 1 = 16 (issue 21's defaults).
#: * IEEE Std 802.15.4-2006 (2.4 GHz O-QPSK PHY): 250 kbit/s; a 4-byte preamble, 1-byte SFD
#:   and 1-byte PHR (48 bits), a broadcast data frame's 9-byte MAC header with short addresses
#:   and PAN ID compression and a 2-byte FCS (88 bits): 136 bits over E; CSMA-CA with a 320 us
#:   unit backoff period (20 symbols of 16 us), macMinBE = 3 (a first window of 8) and
#:   macMaxCSMABackoffs = 4.
WIFI = {"broadcast.link_model": "shared", "broadcast.link_rate_bps": 6e6, "broadcast.header_bits": 366}
ZIGBEE = {"broadcast.link_model": "shared", "broadcast.link_rate_bps": 250e3, "broadcast.header_bits": 136}
MEDIUM = (
    {**WIFI, "broadcast.mac": "np_csma"},
    {**WIFI, "broadcast.mac": "aloha"},
    {
        **ZIGBEE,
        "broadcast.mac": "np_csma",
        "broadcast.backoff_slot_s": 320e-6,
        "broadcast.cw_min": 8,
        "broadcast.retry_limit": 4,
    },  # fmt: skip
)

EVERY_K = {"broadcast.policy": "every_k"}


@dataclass(frozen=True)
class Series:
    """A line of points read against the references.

    Attributes:
        name: The policy (or the channel parameter) the line varies.
        points: Overrides of each point.
        label: Key whose value labels a point.
        policy: A messaging policy: a line of the Pareto figures, a candidate for the fewest bits.
        with_genie: The genie is the series' first point (``every_k`` at k = 1 is ``always``).
        settings: The settings it runs at (None: all).
        labels: A label per point, instead of the value of ``label``.
    """

    name: str
    points: tuple[dict[str, Any], ...]
    label: str
    policy: bool = True
    with_genie: bool = False
    settings: tuple[str, ...] | None = None
    labels: tuple[str, ...] | None = None

    def label_of(self, i: int) -> str:
        if self.labels is not None:
            return self.labels[i]
        v = self.points[i][self.label]
        return f"{v:g}" if isinstance(v, float | int) and not isinstance(v, bool) else str(v)


SERIES = (
    # every_k: a broadcast every k-th decision, (N - 1) x E / k bits per agent per step (with
    # issue 21, broadcast.period_steps belongs to the policy every_k, which the point then names).
    Series(
        "every_k",
        tuple({**EVERY_K, "broadcast.period_steps": k} for k in (2, 4, 8, 16)),
        "broadcast.period_steps",
        with_genie=True,
    ),
    # Delay with agents out of step: below one decision period (1 s) and beyond; lock-step agents
    # (the paper setting) read it in whole decisions, for comparison.
    Series(
        "delay",
        tuple({"broadcast.delay_s": d} for d in (0.25, 0.5, 1.0, 2.0, 4.0)),
        "broadcast.delay_s",
        policy=False,
        settings=("paper", "out_of_step"),
    ),
    # N with contention: the shared medium at 4, 16 and 64 UAVs (issue 22's settings).
    Series(
        "shared medium",
        MEDIUM,
        "broadcast.mac",
        policy=False,
        settings=("paper", "n16", "n64"),
        labels=("802.11 CSMA", "802.11 ALOHA", "802.15.4 CSMA"),
    ),
    # Issue 21's messaging policies, each at several bit budgets.
    Series(
        "on_change",
        tuple({"broadcast.policy": "on_change", "broadcast.change_threshold": t} for t in (1, 5, 20)),
        "broadcast.change_threshold",
    ),
    Series(
        "quantised",
        tuple({"broadcast.policy": "quantised", "broadcast.score_bits": b} for b in (1, 2, 4, 8)),
        "broadcast.score_bits",
    ),
    Series(
        "learned",
        tuple({"broadcast.policy": "learned", "learning.bit_cost": c} for c in (1e-4, 1e-3, 1e-2)),
        "learning.bit_cost",
    ),
)


# --- the cells -------------------------------------------------------------------------------


@dataclass
class Cell:
    """One point of one setting's sweep."""

    setting: str
    kind: str  # "reference", "series", "baseline"
    name: str  # genie / none, the series' name, or the baseline's
    label: str  # the point's value, for tables
    overrides: dict[str, Any]
    bits_axis: bool = False  # a messaging policy's point
    data: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass
class Plan:
    """What runs: the cells of each setting, in the order of its sweep's points."""

    cells: dict[str, list[Cell]]


def plan(only: set[str] | None = None, quick: bool = False) -> Plan:
    """The cells of every setting (or of those in ``only``); with ``quick``, the quick run's.

    Raises:
        ScenarioError: A setting's scenario is missing, or a point does not validate there.
    """
    cells: dict[str, list[Cell]] = {}
    for s in SETTINGS:
        if (only is not None and s.key not in only) or (quick and s.key in QUICK_LEAVES_OUT):
            continue
        path = HERE / s.scenario
        if not path.is_file():
            raise ScenarioError(str(path), None, "the setting's scenario is missing")
        out = [Cell(s.key, "reference", name, name, dict(over)) for name, over in REFERENCES.items()]
        for series in () if quick and s.key in QUICK_ONLY_REFERENCES else SERIES:
            if series.settings is not None and s.key not in series.settings:
                continue
            for i, over in enumerate(series.points):
                if s.series is not None and not {series.name, f"{series.name}/{series.label_of(i)}"} & set(s.series):
                    continue
                try:
                    load_scenario(path).with_overrides(over, "<point>")
                except ScenarioError as e:
                    raise ScenarioError(str(path), None, f"series {series.name}: {e}") from None
                out.append(Cell(s.key, "series", series.name, series.label_of(i), dict(over), series.policy))
        if s.baselines:
            out += [Cell(s.key, "baseline", name, name, dict(over)) for name, over in BASELINES.items()]
        cells[s.key] = out
    return Plan(cells)


def confirm_plan() -> Plan:
    """The confirmation's cells: at each setting of ``CONFIRM``, the references and the points named."""
    full = plan(set(CONFIRM))
    return Plan({
        key: [c for c in full.cells[key] if c.kind == "reference" or f"{c.name}/{c.label}" in labels]
        for key, labels in CONFIRM.items()
    })  # fmt: skip


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "inf" if v == math.inf else repr(v)
    if isinstance(v, int | str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"no TOML for {v!r}")


def sweep_text(
    setting: Setting,
    cells: list[Cell],
    seeds: int | tuple[int, ...],
    extra: dict[str, Any],
    quick: bool,
    folder: Path,
) -> str:
    """The sweep file of one setting, to be written in ``folder`` (points in the order of
    ``cells``; ``seeds``: a count n for 0..n-1, or the seeds). Its scenario path is relative to
    ``folder`` (a sweep reads it so): a checkout moved with its runs folder still resumes."""
    scenario = Path(os.path.relpath((HERE / setting.scenario).resolve(), Path(folder).resolve())).as_posix()
    lines = [
        f"# Written by scenarios/studies/comm_study.py{' --quick' if quick else ''}: the setting {setting.key}",
        f"# ({setting.title}). Runs with: uavbs-des sweep THIS_FILE --out THIS_FOLDER [--scheduler ...]",
        f'name = "comm_study_{setting.key}"',
        f"scenario = {json.dumps(scenario)}",
        f"seeds = {seeds if isinstance(seeds, int) else list(seeds)}",
        "points = [",
    ]
    for c in cells:
        body = ", ".join(f"{json.dumps(k)} = {_toml_value(v)}" for k, v in c.overrides.items())
        lines.append(f"    {{ {body} }},  # {c.kind} {c.name} {c.label}")
    lines += ["]", "", "[set]"]
    lines += [f"{json.dumps(k)} = {_toml_value(v)}" for k, v in {**COMMON, **extra}.items()]
    return "\n".join(lines) + "\n"


def setting_of(key: str) -> Setting:
    return next(s for s in SETTINGS if s.key == key)


# --- statistics ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Diff:
    """A paired difference (b - a) over the seeds both have: mean, 95 % half-width, sd, n."""

    mean: float
    half: float
    sd: float
    n: int

    @property
    def resolved(self) -> bool:
        return math.isfinite(self.half) and abs(self.mean) > self.half

    @property
    def lower(self) -> float:
        return self.mean - self.half

    def mde(self) -> float:
        return mde(self.sd, self.n)

    def text(self, digits: int = 3, scale: float = 1.0) -> str:
        if self.n == 0 or not math.isfinite(self.mean):
            return "n/a"
        h = "?" if not math.isfinite(self.half) else f"{self.half * scale:.{digits}f}"
        return f"{self.mean * scale:+.{digits}f} +- {h}"


def paired(a: dict[str, np.ndarray], b: dict[str, np.ndarray], col: str) -> Diff:
    """``b - a`` in ``col``, paired by seed, over the seeds where both are finite (none where
    either cell has not run)."""
    if not (a and b):
        return Diff(math.nan, math.nan, math.nan, 0)
    common, ia, ib = np.intersect1d(a["seed"], b["seed"], return_indices=True)
    d = b[col][ib] - a[col][ia]
    d = d[np.isfinite(d)]
    if len(d) == 0:
        return Diff(math.nan, math.nan, math.nan, 0)
    m, h, n = t_interval(d)
    return Diff(m, h, float(d.std(ddof=1)) if n > 1 else math.nan, n)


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


def _pool(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Two cells' data over disjoint seeds, as one (the columns both have; none if either has
    not run)."""
    return {k: np.concatenate([a[k], b[k]]) for k in a.keys() & b.keys()} if a and b else {}


def confirm(out: Path, extra: dict[str, Any], workers: int | None, scheduler: str | None, run: bool,
            doc: Path | None) -> int:  # fmt: skip
    """--confirm: run the confirmation's sweeps into OUT/confirm/<setting> (unless ``run`` is
    False), then compare them with the study's runs in OUT; writes OUT/confirm.md (and the
    ``confirm`` block of ``doc``)."""
    again = confirm_plan()
    if run:
        for key, cells in again.cells.items():
            folder = out / "confirm" / key
            folder.mkdir(parents=True, exist_ok=True)
            write_atomic(folder / "sweep.toml", sweep_text(setting_of(key), cells, CONFIRM_SEEDS, extra, False, folder))
            try:
                rep = run_sweep(load_sweep(folder / "sweep.toml"), folder, workers=workers, scheduler=scheduler)
            except ScenarioError as e:
                print(f"error: {e}", file=sys.stderr)
                return 2
            print(rep.line(), flush=True)
            if not rep.complete:
                return 1
    study = plan(set(CONFIRM))
    load_cells(out, study)
    load_cells(out / "confirm", again)
    text = confirm_table(study, again)
    write_atomic(out / "confirm.md", text)
    if doc is not None:
        write_block(doc, "confirm", text)
    print(text)
    return 0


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


# --- the report ------------------------------------------------------------------------------

BEGIN, END = "<!-- {}:begin (written by scenarios/studies/comm_study.py) -->", "<!-- {}:end -->"


def write_block(doc: Path, block: str, text: str) -> None:
    """Replace the text between the ``block`` markers of ``doc`` (atomically)."""
    s = doc.read_text(encoding="utf-8")
    a, b = BEGIN.format(block), END.format(block)
    if a not in s or b not in s:
        raise ScenarioError(str(doc), None, f"no {a} ... {b} markers to write between")
    i, j = s.index(a) + len(a), s.index(b)
    write_atomic(doc, s[:i] + "\n" + text + s[j:])


def report(out: Path, p: Plan, seeds: int, quick: bool, figures: Path, doc: Path | None) -> str:
    load_cells(out, p)
    rows = cell_rows(p)
    write_atomic(out / "cells.csv", cells_csv(rows))
    cells_md = cells_markdown(rows)
    write_atomic(out / "cells.md", cells_md)
    ans = answers(p, seeds, quick)
    write_atomic(out / "answers.md", ans)
    figures.mkdir(parents=True, exist_ok=True)
    pareto_figure(figures / "comm_study_pareto_connected.png", p, CON, "connected at placement (fraction)", seeds,
                  quick)  # fmt: skip
    pareto_figure(figures / "comm_study_pareto_time.png", p, TIM, "time to placement (s)", seeds, quick)
    if doc is not None:
        if quick:  # its cells (intervals of one degree of freedom) stay in OUT/cells.md
            write_block(doc, "quick", ans)
        else:
            write_block(doc, "answers", ans)
            write_block(doc, "cells", cells_md)
    return ans


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", help="output folder (default runs/comm_study, or runs/comm_study_quick with --quick)")
    ap.add_argument("--workers", type=int, help="local processes (default: every CPU)")
    ap.add_argument("--scheduler", help="Dask scheduler address: run the sweeps on that cluster")
    ap.add_argument("--quick", action="store_true", help=f"{QUICK_SEEDS} seeds, fewer scale cells: shape, not answers")
    ap.add_argument("--seeds", type=int, help=f"seeds 0..N-1 (default: {SEEDS}, or {QUICK_SEEDS} with --quick)")
    ap.add_argument("--settings", help="comma-separated setting keys (default: every active one)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override for every run")
    ap.add_argument("--figures", help="folder of the figures (default OUT/figures)")
    ap.add_argument("--doc", help="also write the tables between the markers of this file (docs/STUDY-COMM.md)")
    ap.add_argument("--no-run", action="store_true", help="only report, from the runs already in OUT")
    ap.add_argument("--plan", action="store_true", help="print the cells, run nothing")
    ap.add_argument("--confirm", action="store_true",
                    help=f"run CONFIRM's points on the fresh seeds {CONFIRM_SEEDS[0]}..{CONFIRM_SEEDS[-1]} "
                    "and compare them with the study in OUT")  # fmt: skip
    args = ap.parse_args(argv)
    try:
        only = set(args.settings.split(",")) if args.settings else None
        if only is not None:
            unknown = sorted(only - {s.key for s in SETTINGS})
            if unknown:
                raise ScenarioError("--settings", None, f"unknown setting {unknown[0]!r}: one of "
                                    + ", ".join(s.key for s in SETTINGS))  # fmt: skip
        seeds = args.seeds or (QUICK_SEEDS if args.quick else SEEDS)
        if seeds < 1:
            raise ScenarioError("--seeds", None, "must be >= 1")
        extra = parse_overrides(args.set)
        p = plan(only, args.quick)
        for key in p.cells:  # a bad --set fails here, before anything is written
            load_scenario(HERE / setting_of(key).scenario).with_overrides({**COMMON, **extra}, "--set")
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out = Path(args.out or ("runs/comm_study_quick" if args.quick else "runs/comm_study"))
    n_runs = sum(len(c) for c in p.cells.values()) * seeds
    if args.plan:
        for key, cells in p.cells.items():
            print(f"{key}: " + ", ".join(f"{c.name} {c.label}" if c.kind == "series" else c.name for c in cells))
        print(f"{sum(len(c) for c in p.cells.values())} cells x {seeds} seeds = {n_runs} runs")
        return 0
    if args.confirm:
        return confirm(out, extra, args.workers, args.scheduler, not args.no_run, Path(args.doc) if args.doc else None)
    ok = True
    if not args.no_run:
        t0 = time.perf_counter()
        for key, cells in p.cells.items():
            folder = out / key
            folder.mkdir(parents=True, exist_ok=True)
            write_atomic(folder / "sweep.toml", sweep_text(setting_of(key), cells, seeds, extra, args.quick, folder))
            try:
                sweep = load_sweep(folder / "sweep.toml")
                rep = run_sweep(sweep, folder, workers=args.workers, scheduler=args.scheduler)
            except ScenarioError as e:
                print(f"error: {e}", file=sys.stderr)
                return 2
            ok = ok and rep.complete
            print(rep.line(), flush=True)
        print(f"study: {n_runs} runs in {time.perf_counter() - t0:.0f} s", flush=True)
    try:
        text = report(out, p, seeds, args.quick, Path(args.figures) if args.figures else out / "figures",
                      Path(args.doc) if args.doc else None)  # fmt: skip
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(text)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
