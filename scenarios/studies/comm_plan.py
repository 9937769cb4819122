"""The communication study's definition (scenarios/studies/comm_study.py runs it): its settings,
references, series and baselines, the cells they make, the sweeps that run them, and the paired
differences read between cells."""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import numpy as np  # noqa: E402

from uavbs_des.models.config import ScenarioError, load_scenario  # noqa: E402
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
