"""Where communication matters: the study of the paper's open questions (docs/STUDY-COMM.md).

    python scenarios/studies/comm_study.py [--out runs/comm_study] [--workers 2]
        [--scheduler tcp://HOST:8786] [--quick] [--settings a,b] [--set KEY=VALUE ...]
        [--figures DIR] [--doc docs/STUDY-COMM.md] [--no-run] [--plan] [--confirm]

The study is the definition in comm_plan.py: **settings** (a shipped scenario each, under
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
import sys
import time
from pathlib import Path
from typing import Any

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")

from uavbs_des.experiments.sweep import load_sweep, run_sweep  # noqa: E402
from uavbs_des.io.results import write_atomic  # noqa: E402
from uavbs_des.models.config import ScenarioError, load_scenario, parse_overrides  # noqa: E402
from uavbs_des.models.statistics import t_interval  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))  # its siblings comm_plan.py, comm_report.py
from comm_plan import (  # noqa: E402  (the study's definition)
    COMMON,
    CONFIRM,
    CONFIRM_SEEDS,
    QUICK_SEEDS,
    SEEDS,
    SERIES,
    SETTINGS,
    Cell,
    Plan,
    Series,
    confirm_plan,
    paired,
    plan,
    setting_of,
    sweep_text,
)
from comm_report import (  # noqa: E402  (its tables and figures)
    CON,
    TIM,
    answers,
    bits,
    cell_rows,
    cells_csv,
    cells_markdown,
    confirm_table,
    fewest_bits,
    load_cells,
    pareto_figure,
)

__all__ = [  # what the tests and the docs read through this script
    "CON",
    "CONFIRM",
    "CONFIRM_SEEDS",
    "SEEDS",
    "SERIES",
    "TIM",
    "Cell",
    "Plan",
    "ScenarioError",
    "Series",
    "bits",
    "confirm_plan",
    "confirm_table",
    "fewest_bits",
    "load_sweep",
    "paired",
    "plan",
    "setting_of",
    "sweep_text",
    "t_interval",
]

HERE = Path(__file__).resolve().parent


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
